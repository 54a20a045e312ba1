"""Sensitivity of run X to sensing and plant realism: each law's RMS error and chattering, batched.

Around the ``lab`` profile, with the paper's Table 1 gains, one parameter at a time: encoder
resolution (2^10 to 2^20 counts), delay (0 to 3 samples), velocity-filter cutoff, friction level
and payload. Every parameter value is one trajectory of one batch per law
(:func:`~fixedtime_robot.sim.batch.simulate_batch` with one Realism per trajectory); the payload,
which changes the plant's model, is one batch per value. Writes docs/figures/realism_sweeps.png
and the numbers as docs/figures/realism_sweeps.json.

    python scripts/realism_sweeps.py [--out docs/figures] [--workers 2] [--duration 10]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

LAWS = ("fixed-tsmc", "tsmc", "ftsmc")
LAB_FRICTION = (0.5, 1.0)  # viscous [N m s/rad], Coulomb [N m] of the lab profile

#: sweep -> (axis label, values, Realism fields per value)
SWEEPS: dict[str, tuple[str, list[Any]]] = {
    "encoder": ("encoder counts per revolution", [2**b for b in (10, 12, 14, 16, 18, 20)]),
    "delay": ("computation delay [samples]", [0, 1, 2, 3]),
    "cutoff": ("velocity filter cutoff [Hz] (inf: raw difference)",
               [10.0, 25.0, 50.0, 100.0, 200.0, 400.0, float("inf")]),
    "friction": ("friction, times lab's (0.5 N m s/rad, 1 N m)", [0.0, 0.5, 1.0, 2.0, 4.0]),
    "payload": ("payload at the tool [kg]", [0.0, 0.5, 1.0, 2.0, 4.0]),
}


def _fields(sweep: str, value: Any) -> dict[str, Any]:
    if sweep == "encoder":
        return {"encoder_counts": float(value)}
    if sweep == "delay":
        return {"delay": int(value)}
    if sweep == "cutoff":
        return {"velocity_cutoff": None if not np.isfinite(value) else float(value)}
    if sweep == "friction":
        return {"viscous": LAB_FRICTION[0] * value, "coulomb": LAB_FRICTION[1] * value}
    return {"payload": float(value)}


def run_sweep(task: tuple[str, str, float]) -> dict[str, Any]:
    """One law, one sweep: RMS after 2 s, max after 5 s and chattering per value."""
    from fixedtime_robot.sim.batch import simulate_batch
    from fixedtime_robot.sim.build import build_run
    from fixedtime_robot.sim.realism import PROFILES

    law, sweep, duration = task
    values = SWEEPS[sweep][1]
    lab = PROFILES["lab"]
    rows = [dataclasses.replace(lab, **_fields(sweep, v)) for v in values]
    run = build_run("su2020_2dof", "paper-X", law, duration=duration)
    groups = [list(range(len(rows)))] if sweep != "payload" else [[i] for i in range(len(rows))]
    out: dict[str, list[float]] = {"rms": [], "max5": [], "chattering": [], "diverged": []}
    t = np.arange(int(round(duration / run.dt)) + 1) * run.dt
    q_d = run.reference(t).q
    for group in groups:
        res = simulate_batch(run.robot, run.controller, run.reference, duration=duration,
                             q0=np.broadcast_to(run.q0, (len(group), run.robot.n)),
                             tau_max=run.tau_max, record=True, realism=[rows[i] for i in group])
        err = np.linalg.norm(res.q - q_d[:, None, :], axis=2)  # the true error
        out["rms"] += np.sqrt(np.nanmean(err[t >= 2.0] ** 2, axis=0)).tolist()
        out["max5"] += np.nanmax(err[t >= 5.0], axis=0).tolist()
        out["chattering"] += (np.nansum(np.abs(np.diff(res.tau, axis=0)), axis=(0, 2))
                              / duration).tolist()
        out["diverged"] += res.diverged.astype(float).tolist()
    return {"law": law, "sweep": sweep, "values": [float(v) for v in values], **out}


def sweep_point(law: str, sweep: str, value: float, duration: float = 10.0) -> tuple[float, float]:
    """One cell of a sweep, on the single simulator: (RMS after 2 s, chattering).

    The same run as the cell of :func:`run_sweep` (the batch equals the single simulator to
    1e-9 under the deterministic lab profile), without a batch's set-up: what the stale check
    of docs/realism.md regenerates.
    """
    from fixedtime_robot.sim.build import build_run
    from fixedtime_robot.sim.realism import PROFILES

    realism = dataclasses.replace(PROFILES["lab"], **_fields(sweep, value))
    res = build_run("su2020_2dof", "paper-X", law, duration=duration).simulate(realism=realism)
    err = res.error_norm  # the true error
    return (float(np.sqrt(np.nanmean(err[res.t >= 2.0] ** 2))),
            float(np.nansum(np.abs(np.diff(res.tau, axis=0))) / duration))


def plot(data: list[dict[str, Any]], path: Path) -> Path:
    """Two rows (RMS error, chattering) by one column per sweep."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweeps = list(SWEEPS)
    fig, ax = plt.subplots(2, len(sweeps), figsize=(3.6 * len(sweeps), 6.2), squeeze=False)
    for j, sweep in enumerate(sweeps):
        for d in (d for d in data if d["sweep"] == sweep):
            x = np.array(d["values"])
            if sweep == "encoder":
                x = np.log2(x)
            if sweep == "cutoff":
                x = np.where(np.isfinite(x), x, 800.0)
            ax[0, j].semilogy(x, d["rms"], "o-", label=d["law"])
            ax[1, j].semilogy(x, d["chattering"], "o-", label=d["law"])
        for i in range(2):
            if sweep == "cutoff":
                ax[i, j].set_xscale("log")
            ax[i, j].grid(True, which="both", alpha=0.3)
        ax[1, j].set_xlabel(("log2 " if sweep == "encoder" else "") + SWEEPS[sweep][0]
                            + (" (800 = raw)" if sweep == "cutoff" else ""), fontsize=8)
    ax[0, 0].set_ylabel("RMS ||e|| after 2 s [rad]")
    ax[1, 0].set_ylabel("chattering [N m/s]")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("Run X around the lab profile, Table 1 gains (true error)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/figures", help="directory for the PNG and JSON")
    p.add_argument("--workers", type=int, default=2, help="local processes")
    p.add_argument("--duration", type=float, default=10.0, help="run X horizon [s] (>= 5)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    tasks = [(law, sweep, args.duration) for sweep in SWEEPS for law in LAWS]
    if args.workers <= 1:
        data = [run_sweep(t) for t in tasks]
    else:
        with cf.ProcessPoolExecutor(max_workers=args.workers) as pool:
            data = list(pool.map(run_sweep, tasks))
    wall = time.perf_counter() - started
    (out / "realism_sweeps.json").write_text(json.dumps(
        {"base": "lab", "gains": "Table 1 (paper-X)", "duration": args.duration,
         "wall_time_s": round(wall, 1), "workers": args.workers, "sweeps": data},
        indent=1) + "\n")
    plot(data, out / "realism_sweeps.png")
    print(f"{len(tasks)} batches in {wall:.0f} s on {args.workers} workers; wrote "
          f"{out / 'realism_sweeps.png'} and {out / 'realism_sweeps.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
