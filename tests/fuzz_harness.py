"""The fuzz suite's side of its worker (tests/test_fuzz.py, tests/fuzz_worker.py): one
interpreter that runs cases until it dies, restarted on demand, and the digests that show a
case changed no input file."""

from __future__ import annotations

import hashlib
import json
import os
import selectors
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WORKER = Path(__file__).with_name("fuzz_worker.py")
CASE_TIMEOUT = 30.0  # [s] a case slower than this is a hang


class Worker:
    """One interpreter that runs cases until it dies; restarted on demand."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None
        self.log = tempfile.TemporaryFile()
        self.restarts = 0  # crashes and hangs: the next case starts a new worker
        self.cases = 0
        self.files = 0  # cases that carry an input file
        self.kinds: dict[str, int] = {}

    def _start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, str(WORKER)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, text=True,
                                     bufsize=1)
        assert json.loads(self._read(60.0) or "{}").get("ready"), "fuzz worker did not start"

    def _read(self, timeout: float) -> str | None:
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        ready = sel.select(timeout)
        sel.close()
        return self.proc.stdout.readline() if ready else None

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def _send(self, case: dict) -> None:
        if self.proc is not None and self.proc.poll() is not None:
            self.proc = None
        if self.proc is None:
            self._start()
        self.cases += 1
        self.kinds[case["kind"]] = self.kinds.get(case["kind"], 0) + 1
        self.files += case.get("sort") == "file"
        self.proc.stdin.write(json.dumps(case) + "\n")
        self.proc.stdin.flush()

    def _reply(self, line: str | None) -> dict:
        if line is None:
            self.stop()
            self.restarts += 1
            return {"outcome": "hang"}
        if not line:
            code = self.proc.wait()
            self.proc = None
            self.restarts += 1
            return {"outcome": "crash", "traceback": f"worker died with exit code {code}"}
        return json.loads(line)

    def run(self, case: dict) -> dict:
        self._send(case)
        return self._reply(self._read(CASE_TIMEOUT))

    def run_signalled(self, case: dict, plan: list[tuple[float, int]]) -> dict:
        """Run ``case`` (a ``run`` command line), and once its backend has started send the
        worker each signal of ``plan`` after its delay [s] (from the one before)."""
        self._send({**case, "started": True})
        line = self._read(CASE_TIMEOUT)
        if not line or not json.loads(line).get("started"):
            return {**self._reply(line), "never_started": True}
        for delay, sig in plan:
            time.sleep(delay)
            os.kill(self.proc.pid, sig)
        return self._reply(self._read(CASE_TIMEOUT))


def digests(*paths: Path) -> dict[str, str]:
    """The SHA-256 of every regular file under ``paths`` (symlinks not followed), by path."""
    out = {}
    for top in paths:
        walk = [top] if not top.is_dir() or top.is_symlink() else sorted(top.rglob("*"))
        for p in walk:
            if p.is_file() and not p.is_symlink():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def one_line_reply(reply: dict, codes: tuple[int, ...]) -> list[str]:
    """Assert the reply is an exit with one of ``codes``, no traceback, every stderr line the
    package's, and exactly one error line with code 2; returns the stderr lines."""
    assert reply["outcome"] == "exit" and reply["code"] in codes, reply
    assert "Traceback" not in reply["stderr"] + reply.get("stdout", ""), reply
    err = [ln for ln in reply["stderr"].splitlines() if ln.strip()]
    assert all(ln.startswith("fixedtime-robot: ") for ln in err), reply
    if reply["code"] == 2:
        assert sum(ln.startswith("fixedtime-robot: error: ") for ln in err) == 1, reply
    return err
