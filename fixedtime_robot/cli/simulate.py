"""``fixedtime-robot simulate ROBOT``: one run, saved as result.npz + result.json, a PNG and
optionally a playback page, with its metrics printed."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..files.manifest import replace_result, touched
from ..files.outputs import check_output_dir, check_output_file
from ..sim.spec import RunSpec
from ..sim.verdict import REACHED_END
from . import common

__all__ = ["add_parser", "simulate", "summary", "warn_infeasible", "FILES"]

#: the files ``simulate`` writes in its result directory (the plot and the page: when asked)
FILES = ("result.npz", "result.json", "result.png", "playback.html")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``simulate``: the model group, the law, given bounds, the motion, the realism."""
    p = sub.add_parser("simulate", help="run a scenario and save the result")
    common.add_run(p)
    common.add_payload(p)
    p.add_argument("--out", help="result directory (default results/ROBOT-SCENARIO-LAW)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    common.add_html(p)
    common.add_settle_by(p)
    p.set_defaults(call=lambda a: simulate(common.run_spec(a), out=a.out, plot=not a.no_plot,
                                           html=a.html, max_error=a.max_error,
                                           settle_by=a.settle_by))


def simulate(spec: RunSpec, *, out: str | None = None, plot: bool = True,
             html: str | None = None, max_error: float = 1e3,
             settle_by: str | float | None = None) -> int:
    """Run the spec, save the result (and a PNG, a playback page), print the metrics and, last,
    the verdict's line.

    Args:
        spec: the run.
        out: the result directory (default ``results/ROBOT-SCENARIO-LAW``).
        plot: write ``result.png``.
        html: a playback page's path, ``""`` for ``playback.html`` in the result directory, or
            None for none.
        max_error: stop, as diverged, once ``||e||`` exceeds this [rad].
        settle_by: ``"auto"`` (the stated time, else the end of the run) or a time [s]: a run
            not settled into its band by then exits 1; None: no check.

    Returns:
        0 on success (settled, or not settled without ``settle_by``), 1 when the run diverged,
        left ``max_error`` or did not settle by ``settle_by``, 130 when interrupted.
    """
    from ..sim.build import build_run
    from ..viz.plotting import plot_result
    scenario = spec.scenario_name
    if out:
        check_output_dir(out, "--out", touched(out, FILES))
    if html:
        check_output_file(html, "--html")
    run = build_run(spec.replace(scenario=scenario))  # may estimate bounds: paths checked
    warn_infeasible(run)
    out_dir = Path(out or f"results/{run.robot.name}-{scenario}-{run.controller.name}")
    if not out:
        check_output_dir(out_dir, "--out", touched(out_dir, FILES))
    c = run.controller
    if hasattr(c, "convergence_time"):
        run.meta["theorem1"] = c.convergence_time()._asdict()
    result = run.simulate(error_bound=max_error)
    result.save(out_dir)
    written = [out_dir / "result.npz", out_dir / "result.json"]
    if result.status == "interrupted":
        replace_result(out_dir, written, "simulate", legacy=FILES)  # no other run's plot
        print(f"{common.PROG}: interrupted: {result.message}; saved the partial result in "
              f"{out_dir}",
              file=sys.stderr)
        return 130
    if plot:
        written.append(plot_result(result, out_dir / "result.png"))
    if html is not None:
        from ..viz.playback import write_html

        written.append(write_html(result, html or out_dir / "playback.html"))
    replace_result(out_dir, written, "simulate", legacy=FILES)  # the first run's plot goes
    print(f"{run.robot.name} / {scenario} / {run.controller.name} ({run.robot.n} DOF, "
          f"dt = {run.dt:g} s)")
    arm = run.robot.armature
    print(f"rotor inertia: {np.round(arm, 6).tolist()} kg m^2 ({run.robot.armature_source}); "
          f"nominal model: {run.meta['nominal']}")
    for given, form in run.meta.get("configuration_forms", {}).items():
        print(f"{given}: read as {form}")
    print(summary(result))
    envelope = envelope_note(spec)
    if envelope:
        print(envelope)
    print("wrote " + ", ".join(str(p) for p in written))
    failed = None if not result.ok else common.settle_by_failure(result.verdict, settle_by)
    if failed:
        sys.stdout.flush()
        print(failed, file=sys.stderr, flush=True)
    print(result.verdict.line(), flush=True)  # the last line: the verdict
    return 1 if failed or not result.ok else 0


def envelope_note(spec: RunSpec) -> str | None:
    """One line when the controller file was verified inside an envelope that ``simulate``
    does not apply (its watchdog and rate limiter are ``run``'s and the verification's), else
    None."""
    cf = spec.controller_file
    env = (getattr(cf, "design", None) or {}).get("envelope") if cf is not None else None
    if not env:
        return None
    rate = env.get("torque_rate")
    return (f"note: the controller file was verified inside the {env['name']} envelope"
            + (f" (torque rate <= {rate} N m/s)" if rate else "") + "; simulate applies its "
            "torque limits only: `run --backend sim` runs it with the watchdog and the "
            "limiter")


def warn_infeasible(run: Any, duration: float | None = None) -> None:
    """A one-line warning (``fixedtime-robot: warning: ...`` on stderr) when the run's
    reference needs more than the robot allows
    (:func:`~fixedtime_robot.sim.feasibility.check_run`); the run goes on."""
    from ..sim.feasibility import check_run

    f = check_run(run, duration=duration)
    if not f.ok:
        warnings.warn(f"infeasible reference: {f.line()}; the run goes on, but no law can "
                      "track it there", UserWarning, stacklevel=2)


def summary(result: Any) -> str:
    """Several lines for the terminal: how the run ended, settling, RMS, peaks, chattering,
    saturation, realism, the boundary layer's figure and Theorem 1's T (the verdict's line is
    the command's own last line)."""
    m = result.metrics
    said = result.message
    if result.status in REACHED_END:  # the verdict has a line of its own: the samples here
        said = f"ran {result.t.size} samples to t = {result.t[-1]:.4g} s"
    lines = [said if said.startswith(result.status) else f"{result.status}: {said}"]
    st = ", ".join(f"{k:g}: " + ("never" if np.isnan(v) else f"{v:.3f} s")
                   for k, v in m.settling.items())
    lines.append(f"time to stay in ||e|| <= eps   {st}")
    lines.append(f"after {m.transient:g} s: RMS ||e|| = {m.rms_after:.3g} rad, max = "
                 f"{m.max_after:.3g} rad; final ||e|| = {m.final_error:.3g} rad")
    peak = ", ".join(f"{p:.3g}" for p in m.peak_torque)
    ratio = ", ".join(f"{r:.0%}" if np.isfinite(lim) else "no limit"
                      for r, lim in zip(m.peak_torque_ratio, result.tau_max))
    lines.append(f"peak |tau| = [{peak}] N m ([{ratio}] of the limits)")
    lines.append(f"chattering = {m.chattering:.4g} N m/s; saturated samples = "
                 f"{m.saturated_fraction:.2%} ({m.saturated_after} after {m.transient:g} s)")
    if m.tool_position_rms is not None:
        angle = "" if m.tool_angle_rms is None else (
            f"; orientation RMS {np.degrees(m.tool_angle_rms):.3g} deg, max "
            f"{np.degrees(m.tool_angle_max):.3g} deg")
        lines.append(f"tool frame {m.tool_frame} after {m.transient:g} s: position RMS "
                     f"{1e3 * m.tool_position_rms:.3g} mm, max {1e3 * m.tool_position_max:.3g} "
                     f"mm{angle}")
    if "realism" in result.meta:
        from ..sim.realism import Realism

        r = result.meta["realism"]
        lines.append(f"realism {Realism.from_dict(r).describe()}; the law saw q_meas, v_meas, "
                     "the metrics above are on the true error")
    diag = result.meta.get("diagnostics") or {}
    if "max_layer_gain" in diag:
        lines.append(f"boundary layer: max dt (u/phi) m2 = {diag['max_layer_gain']:.3g}"
                     + (f", auto phi in [{diag['phi_min_used']:.3g}, {diag['phi_max_used']:.3g}]"
                        if "phi_min_used" in diag else "")
                     + ("" if diag.get("layer_gain_stable", True) else
                        " (past 2 at times: the held layer loop was unstable then; "
                        "phi=auto keeps it at 0.8)"))
    if "friction_estimate" in diag:
        fe = diag["friction_estimate"]
        lines.append("friction compensation adapted to: Coulomb "
                     + ", ".join(f"{x:.3g}" for x in fe["coulomb"]) + " N m; viscous "
                     + ", ".join(f"{x:.3g}" for x in fe["viscous"]) + " N m s/rad (at the end)")
    if "theorem1" in result.meta:
        t1 = result.meta["theorem1"]
        lines.append(f"Theorem 1: T <= Ts + Te = {t1['Ts']:.3g} + {t1['Te']:.3g} = "
                     f"{t1['T']:.3g} s")
        t_sat = getattr(m, "last_saturated", float("nan"))
        if np.isfinite(t_sat):  # the premise (no torque at a limit) holds from there
            lines.append(f"  its premise (no torque at a limit) held from t = {t_sat:.3g} s: "
                         f"T applies from there, by {t_sat + t1['T']:.3g} s")
    stated = result.meta.get("stated_time")
    if stated and stated.get("kind") == "T_verified":
        lines.append(f"the controller file states T_verified = {stated['T']:.3g} s "
                     f"({result.meta.get('design_summary') or 'its design verification'})")
    return "\n".join(lines)
