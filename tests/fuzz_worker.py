"""Fuzz worker: runs many cases in one interpreter, one JSON line in and one out per case.

Started by tests/test_fuzz.py. A case is ``{"kind": "urdf", "text": ...}`` (load it with
load_robot) or ``{"kind": "cli", "argv": [...]}`` (run the command line in-process; with
``"file": [name, latin-1 text]`` the bytes are written to a fresh file first and ``@@F`` in
``argv`` names it; ``"env"`` sets environment variables for the case only; ``"audit": true``
lists in the reply every path the case opened (an audit hook); ``"started": true`` writes the
line ``{"started": true}`` as soon as the sim backend's loop has recorded a sample, so that the
test can signal the loop at a moment of its own). The reply says how it ended: ``error`` (a
package error, with its message), ``model`` (loaded, with ``valid`` and ``why``), ``exit``
(the CLI's code, stdout and stderr) or ``crash`` (another exception, with its traceback). A
segfault or a hang ends the process; the test restarts it.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import sys
import tempfile
import traceback

import numpy as np


def model_problems(model) -> str:
    """Why a loaded model is not physical ("" if it is)."""
    import pinocchio as pin

    for j in range(1, model.njoints):
        I = model.inertias[j]
        if not (np.isfinite(I.mass) and I.mass >= 0):
            return f"body {j}: mass {I.mass}"
        if not np.all(np.isfinite(I.lever)):
            return f"body {j}: centre of mass {I.lever}"
        J = np.asarray(I.inertia)
        if not np.all(np.isfinite(J)):
            return f"body {j}: inertia {J.tolist()}"
        lam = np.linalg.eigvalsh(J)
        tol = 1e-8 * max(1.0, float(np.abs(lam).max()))
        if lam[0] < -tol or lam[0] + lam[1] < lam[2] - tol:
            return f"body {j}: principal moments {lam.tolist()}"
    M = pin.crba(model, model.createData(), pin.neutral(model))
    M = np.triu(M) + np.triu(M, 1).T
    if not np.all(np.isfinite(M)):
        return "M(q0) not finite"
    lam = np.linalg.eigvalsh(M)
    if lam[0] <= 0:
        return f"M(q0) not positive definite: {lam.tolist()}"
    return ""


def run_urdf(text: str, tmp: str) -> dict:
    from fixedtime_robot.exceptions import FixedTimeRobotError
    from fixedtime_robot.model.robots import load_robot

    path = os.path.join(tmp, "case.urdf")
    with open(path, "w", encoding="utf-8", errors="surrogateescape") as fh:
        fh.write(text)
    try:
        robot = load_robot(path)
    except FixedTimeRobotError as exc:
        return {"outcome": "error", "message": str(exc), "type": type(exc).__name__}
    except Exception:  # noqa: BLE001 - a crash is what the fuzz test looks for
        return {"outcome": "crash", "traceback": traceback.format_exc()}
    why = model_problems(robot.model)
    return {"outcome": "model", "valid": not why, "why": why, "n": robot.n}


#: the paths opened while a case with ``"audit"`` runs (None: not listening)
OPENED: list[str] | None = None


def _audit(event: str, args: tuple) -> None:
    if OPENED is not None and event == "open" and isinstance(args[0], (str, bytes)):
        OPENED.append(os.fsdecode(args[0]))


@contextlib.contextmanager
def case_env(env: dict[str, str] | None):
    """The case's environment variables, restored afterwards."""
    saved = {k: os.environ.get(k) for k in env or {}}
    os.environ.update(env or {})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def announce_start(proto) -> None:
    """Once the sim backend's loop has recorded its first sample (its second torque command
    returned), say so on the protocol pipe (only while a case asks for it). A signal before
    that moment is not fuzzed: see test_fuzz.py's test of the first sample."""
    from fixedtime_robot.hardware import plants

    real = plants.SimBackend.write_torque

    def write_torque(self, tau) -> None:
        real(self, tau)
        if WANT_START[0]:
            WANT_START[0] -= 1
            if not WANT_START[0]:
                proto.write(json.dumps({"started": True}) + "\n")

    plants.SimBackend.write_torque = write_torque


WANT_START = [0]  # torque commands to wait for before saying "started"
#: stop signals that came while no command ran (a second signal after the command ended)
LATE = [0]


def _late(signum: int, frame) -> None:
    LATE[0] += 1


def run_cli(argv: list[str], file: list[str] | None, tmp: str) -> dict:
    from fixedtime_robot.cli import main

    if file is not None:
        name, text = file
        path = os.path.join(tmp, "input-" + name)
        with open(path, "wb") as fh:
            fh.write(text.encode("latin-1"))
        argv = [path if a == "@@F" else a for a in argv]
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code
    except BaseException:  # noqa: BLE001 - a KeyboardInterrupt that escaped is a crash too
        return {"outcome": "crash", "traceback": traceback.format_exc(), "stderr": err.getvalue()}
    return {"outcome": "exit", "code": code, "stderr": err.getvalue(), "stdout": out.getvalue()}


def main() -> None:
    proto = os.fdopen(os.dup(1), "w", buffering=1)  # replies; fd 1 itself goes nowhere
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    import fixedtime_robot.cli  # noqa: F401 - warm up before the first case
    import fixedtime_robot.model.robots  # noqa: F401

    global OPENED
    sys.addaudithook(_audit)
    announce_start(proto)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(sig, _late)  # between commands a signal is counted, not fatal
    proto.write(json.dumps({"ready": True}) + "\n")
    with tempfile.TemporaryDirectory() as tmp:
        for line in sys.stdin:
            case = json.loads(line)
            if case["kind"] == "urdf":
                reply = run_urdf(case["text"], tmp)
            elif case["kind"] == "segfault":  # for the test of crash isolation itself
                os.kill(os.getpid(), signal.SIGSEGV)
            else:
                OPENED = [] if case.get("audit") else None
                WANT_START[0] = 2 if case.get("started") else 0
                with case_env(case.get("env")):
                    reply = run_cli(case["argv"], case.get("file"), tmp)
                if OPENED is not None:
                    reply["opened"], OPENED = OPENED, None
                reply["late"], LATE[0] = LATE[0], 0
            proto.write(json.dumps(reply) + "\n")


if __name__ == "__main__":
    main()
