"""Issue 30's bench: design for the robot's envelope, profile and payload range, then run it.

For each arm: ``design ARM --T T --realism lab <envelope> --payload 0:MAX`` (or a given
controller file), then ``run ARM --backend sim --controller-file F --realism lab --torque-rate
1000 --duration 10`` at three payloads (``--realism-set payload=P``: 0, half and all of the
range) from the scenario's start and with ``--relative``, each through the command line as a
user types it. Every run is checked on the acceptance's terms:

- no safety stop (the run loop's watchdog: torque, rate, joint and velocity limits, error bound);
- settled into the file's band before its T_verified (and stayed to the end);
- RMS ‖e‖ after T <= 1e-2 rad;
- |Δτ|/dt <= 1000 N m/s per joint on every sample of the torque sent (``timing.npz``);
- chattering after T (the sent torque's total variation per second, summed over joints)
  within the file's budget.

    python scripts/bench_acceptance.py panda                     # design, then 6 runs
    python scripts/bench_acceptance.py kinova xarm7 --controller-file DIR --rt-priority 80

It prints a Markdown table of the runs and exits 1 when a check fails.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fixedtime_robot.sim.results import SimulationResult

#: per arm: the design's envelope options and the payload range's top [kg]
ARMS = {
    "panda": (["--envelope", "franka"], 3.0),
    "kinova": (["--envelope", "urdf", "--torque-rate", "1000"], 1.0),
    "xarm7": (["--envelope", "urdf", "--torque-rate", "1000"], 1.0),
}
RATE = 1000.0  # [N m/s]
RMS_MAX = 1e-2  # [rad]


def cli(*argv: str) -> subprocess.CompletedProcess:
    """The command line, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "fixedtime_robot", *argv, "--no-progress"],
                          capture_output=True, text=True)


def design(arm: str, T: float, out: Path) -> tuple[float, str]:
    """Design ``arm``'s file into ``out``; (wall seconds, the summary line)."""
    options, top = ARMS[arm]
    t0 = time.time()
    done = cli("design", arm, "--T", f"{T:g}", "--realism", "lab", *options, "--payload",
               f"0:{top:g}", "--out", str(out))
    if done.returncode != 0:
        raise SystemExit(f"{arm}: design refused (exit {done.returncode}): "
                         f"{done.stderr.strip().splitlines()[-1]}")
    return time.time() - t0, done.stdout.strip().splitlines()[0]


def check_run(arm: str, cf: dict, payload: float, relative: bool, out: Path,
              duration: float, rt_priority: int | None = None) -> dict:
    """One run of the file on the sim backend, and its figures against the acceptance."""
    argv = ["run", arm, "--backend", "sim", "--controller-file", str(cf["path"]), "--realism",
            "lab", "--torque-rate", f"{RATE:g}", "--duration", f"{duration:g}",
            "--realism-set", f"payload={payload:g}", "--out", str(out),
            *(["--rt-priority", str(rt_priority)] if rt_priority else [])]
    done = cli(*argv, *(["--relative"] if relative else []))
    d = cf["design"]
    r, timing = SimulationResult.load(out), np.load(out / "timing.npz")
    t, e = r.t, np.linalg.norm(r.e, axis=1)
    T, band, dt = float(d["target_T"]), float(d["band"]), float(cf["dt"])
    outside = np.flatnonzero(e > band)
    settled = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < t.size else (
        0.0 if not outside.size else float("nan"))
    sent = timing["tau_sent"]
    sent = sent[np.isfinite(sent).all(axis=1)]
    rate = np.abs(np.diff(sent, axis=0)) / dt  # (N-1, n) [N m/s]
    after = t[1:sent.shape[0]] >= T
    span = max(t[-1] - T, dt)
    chattering = float(rate[after].sum() * dt / span) if after.any() else float("nan")
    rms = float(np.sqrt(np.mean(e[t >= T] ** 2))) if (t >= T).any() else float("nan")
    reason = r.meta["safety"]["reason"]
    checks = {"no stop": reason == "completed",
              "settled by T_verified": settled <= float(d["T_verified"]) + 5 * dt,
              "RMS": rms <= RMS_MAX, "rate": float(rate.max()) <= RATE + 1e-6,
              "chattering": chattering <= float(d["chattering_budget"])}
    return {"payload": payload, "start": "relative" if relative else "scenario",
            "exit": done.returncode, "stop": reason, "settled": settled, "rms": rms,
            "rate": float(rate.max()), "chattering": chattering, "checks": checks,
            "command": "fixedtime-robot " + " ".join(argv) + (" --relative" if relative else "")}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("arms", nargs="*", default=["panda"], choices=sorted(ARMS))
    p.add_argument("--T", type=float, default=3.0, help="the design's target [s]")
    p.add_argument("--controller-file", type=Path, default=None,
                   help="a directory of ARM.json files to run instead of designing")
    p.add_argument("--duration", type=float, default=10.0, help="each run [s]")
    p.add_argument("--rt-priority", type=int, default=None,
                   help="run each loop under SCHED_FIFO at this priority (`run --rt-priority`): "
                        "on a shared VM a scheduling gap past the 20 ms deadline otherwise "
                        "stops a run whatever the law does")
    args = p.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench-"))
    failed = 0
    for arm in args.arms:
        path = (args.controller_file or work) / f"{arm}.json"
        if args.controller_file is None:
            wall, line = design(arm, args.T, path)
            print(f"{arm}: designed in {wall:.0f} s: {line}", flush=True)
        cf = {**json.loads(path.read_text()), "path": path}
        d = cf["design"]
        print(f"\n{arm}: T = {d['target_T']:g} s, T_verified = {d['T_verified']:.3f} s, band "
              f"{d['band']:.4f} rad, chattering budget {d['chattering_budget']:g} N m/s, "
              f"ε = {d['epsilon']:.3g} over {d['verified_initial_conditions']} initial errors\n")
        print("| payload [kg] | start | stop | settled [s] | RMS ‖e‖ after T [rad] | "
              "largest step sent [N m/s] | chattering after T [N m/s] | checks |")
        print("|---|---|---|---|---|---|---|---|")
        top = ARMS[arm][1]
        for payload in (0.0, top / 2, top):
            for relative in (False, True):
                r = check_run(arm, cf, payload, relative, work / f"{arm}-{payload:g}-{relative}",
                              args.duration, args.rt_priority)
                bad = [k for k, ok in r["checks"].items() if not ok]
                failed += bool(bad)
                print(f"| {payload:g} | {r['start']} | {r['stop']} | {r['settled']:.3f} | "
                      f"{r['rms']:.2e} | {r['rate']:.0f} | {r['chattering']:.3g} | "
                      f"{'all met' if not bad else 'FAILED: ' + ', '.join(bad)} |", flush=True)
    print(f"\n{'all runs met every check' if not failed else f'{failed} run(s) failed a check'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
