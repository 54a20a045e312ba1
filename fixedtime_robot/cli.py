"""The ``fixedtime-robot`` command line.

Every subcommand returns an exit code (:data:`EXIT_CODES`): 0 on success, 1 when a run diverged
or left its error bound, 2 on bad input (a one-line message and no traceback), 130 when
interrupted (Ctrl-C or SIGTERM; what was computed is saved first). Output paths are checked
before any computation starts.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import FixedTimeRobotError, InvalidArgumentError, InvalidGainError
from .outputs import atomic_write_text, check_output_dir, check_output_file

__all__ = ["main", "EXIT_CODES"]

PROG = "fixedtime-robot"

#: What each exit code means; printed by ``--help``.
EXIT_CODES = {0: "success", 1: "the run diverged or left its error bound",
              2: "bad input (one-line message)", 130: "interrupted (Ctrl-C, SIGTERM); what was "
              "computed is saved"}
EPILOG = "exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
#: Theorem 1's gain names, for ``bounds --gain``.
#: the gains each law's Theorem 1 depends on (``bounds --gain``)
THEOREM1_GAINS = {
    "fixed-tsmc": ("k", "r", "K0", "K1", "K2", "alpha", "beta"),
    "fixed-tsmc-passivity": ("kappa0", "k", "r", "K1", "K2", "alpha", "beta", "delta"),
}


def _number(kind: type, test: Any, what: str) -> Any:
    """An argparse type: ``kind(text)`` that passes ``test``, else a one-line usage error."""
    def parse(text: str) -> Any:
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not test(x):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return x

    parse.__name__ = what
    return parse


POS_INT = _number(int, lambda x: x >= 1, "an integer >= 1")
NONNEG_INT = _number(int, lambda x: x >= 0, "an integer >= 0")
POS_FLOAT = _number(float, lambda x: math.isfinite(x) and x > 0, "a finite number > 0")
NONNEG_FLOAT = _number(float, lambda x: math.isfinite(x) and x >= 0, "a finite number >= 0")
BOUND = _number(float, lambda x: x > 0 and not math.isnan(x), "a number > 0 (inf for none)")
NAME = _number(str, lambda x: bool(x.strip()), "a name")
FPS = _number(float, lambda x: math.isfinite(x) and 0 < x <= 240, "frames/s in (0, 240]")


def _floats(text: str, what: str) -> list[float]:
    """A comma list of finite numbers, or InvalidArgumentError naming ``what``."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InvalidArgumentError(f"{what} expects a comma list of numbers, got {text!r}") \
            from None
    if not values or not all(math.isfinite(x) for x in values):
        raise InvalidArgumentError(f"{what} expects finite numbers, got {text!r}")
    return values


def _show_warning(message: Warning | str, category: type[Warning], filename: str,
                  lineno: int, file: Any = None, line: str | None = None) -> None:
    """Warnings on one line of stderr, without the source line."""
    print(f"{PROG}: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _parse_value(text: str) -> Any:
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low == "auto":
        return "auto"
    parts = [p for p in text.split(",") if p.strip()]
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        return text
    return nums[0] if len(nums) == 1 and "," not in text else nums


def _parse_gains(items: Sequence[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or ():
        if "=" not in item:
            raise InvalidArgumentError(f"--gain expects NAME=VALUE (e.g. K0=5,4), got {item!r}")
        key, value = item.split("=", 1)
        parsed = _parse_value(value)
        if key.strip() == "tuning" and parsed in ("given", "arm"):  # the baselines' from_bounds
            out["tuning"] = parsed
            continue
        if isinstance(parsed, str) and parsed != "auto":
            raise InvalidGainError(f"--gain {key.strip()}: expected a number, a comma list "
                                   f"(e.g. 5,4), auto or none, got {value!r}")
        out[key.strip()] = parsed
    return out


def _armature(text: str | None) -> float | list[float] | None:
    if text is None:
        return None
    values = _floats(text, "--armature")
    return values[0] if len(values) == 1 and "," not in text else values


def _realism_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--realism", metavar="PROFILE|FILE",
                   help="sensing, delay, actuators and friction between plant and law: ideal "
                   "(default), lab, industrial, or a JSON/TOML file (docs/realism.md)")
    p.add_argument("--realism-set", action="append", metavar="NAME=VALUE",
                   help="set one realism parameter, e.g. encoder_counts=40000 or delay=2 "
                   "(repeatable; on top of --realism)")


def _realism(args: argparse.Namespace) -> Any:
    from .realism import resolve_realism

    sets = {}
    for item in args.realism_set or ():
        if "=" not in item:
            raise InvalidArgumentError(
                f"--realism-set expects NAME=VALUE (e.g. delay=1), got {item!r}")
        key, value = item.split("=", 1)
        sets[key.strip()] = _parse_value(value)
    return resolve_realism(args.realism, sets)


def _robot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("robot", help="bundled name (see `robots`) or path to a URDF")
    p.add_argument("--armature", metavar="J", help="rotor inertia [kg m^2]: one value or a "
                   "comma list per joint (replaces the URDF's drake:rotor_inertia)")
    p.add_argument("--lock", action="append", metavar="JOINT",
                   help="lock a joint at its neutral position (repeatable)")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                   help="directory for package:// mesh URIs (repeatable)")


def _load(args: argparse.Namespace) -> Any:
    from .robots import load_robot

    return load_robot(args.robot, package_dirs=args.package_dir, lock_joints=args.lock,
                      armature=_armature(args.armature))


# ------------------------------------------------------------------------------ commands
def cmd_robots(args: argparse.Namespace) -> int:
    """List the bundled robots with DOF, source and effort limits."""
    from .robots import list_robots, load_robot

    print(f"{'name':<28} {'DOF':>3}  {'source':<18} effort limits [N m]  description")
    for entry in list_robots():
        try:
            r = load_robot(entry.name)
            lim = ", ".join("none" if not np.isfinite(x) else f"{x:g}" for x in r.effort_limit)
            dof = str(r.n)
        except FixedTimeRobotError as exc:
            lim, dof = f"unavailable: {exc}", "?"
        locked = f" (locked: {', '.join(entry.lock_joints)})" if entry.lock_joints else ""
        print(f"{entry.name:<28} {dof:>3}  {entry.source:<18} [{lim}]  {entry.description}"
              f"{locked}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Joints, limits, masses, rotor inertia and c (scalar and diagonal)."""
    from .bounds import inertia_spread

    robot = _load(args)
    m = robot.model
    lo, hi = robot.position_limits
    print(f"{robot.name}: {robot.n} DOF from {robot.urdf_path} ({robot.source})")
    if robot.locked_joints:
        print(f"locked joints: {', '.join(robot.locked_joints)}")
    print(f"gravity: {robot.gravity.tolist()} m/s^2")
    print(f"rotor inertia (armature) source: {robot.armature_source}")
    print(f"{'joint':<24} {'type':<22} {'lower':>9} {'upper':>9} {'effort':>8} {'body mass':>10}"
          f" {'armature':>9}")
    for j in range(1, m.njoints):
        jm = m.joints[j]
        i = jm.idx_v
        eff = robot.effort_limit[i]
        print(f"{m.names[j]:<24} {jm.shortname():<22} {lo[i]:9.4g} {hi[i]:9.4g} "
              f"{'none' if not np.isfinite(eff) else f'{eff:g}':>8} {m.inertias[j].mass:10.4g} "
              f"{m.armature[i]:9.4g}")
    sp = inertia_spread(robot, samples=args.samples, seed=args.seed)
    print(f"lambda(M^-1) in [{sp.m1:.6g}, {sp.m2:.6g}] over {sp.samples} samples")
    print(f"c (scalar M0):   {sp.c_scalar:.6g}   switching gain 1/(1-c) = "
          f"{1 / (1 - sp.c_scalar):.4g}")
    print(f"c (diagonal D):  {sp.c_diagonal:.6g}   switching gain 1/(1-c) = "
          f"{1 / (1 - sp.c_diagonal):.4g}")
    D = np.array(sp.D)
    print(f"D = {np.round(D, 5).tolist()}")
    _print_law_times(robot, args.samples, args.seed)
    return 0


def _print_law_times(robot: Any, samples: int, seed: int) -> None:
    """c of the paper's law beside Theorem 1's T of each law, on the default scenario."""
    from .scenarios import build_run, default_scenario

    scenario = default_scenario(robot.name)
    laws = ("fixed-tsmc", "fixed-tsmc-passivity")
    bounds = None
    print(f"Theorem 1 on the default scenario ({scenario}, its gains and bounds, "
          f"{samples} bound samples):")
    for law in laws:
        run = build_run(robot, scenario, law, bounds=bounds, bound_samples=samples, seed=seed,
                        bound_laws=laws)
        bounds = run.bounds
        T = run.controller.convergence_time()
        extra = (f"c = {run.controller.c:.6g} (1/(1-c) = {1 / (1 - run.controller.c):.4g}), "
                 if law == "fixed-tsmc" else "")
        print(f"  {law:<22} {extra}T = Ts + Te = {T.Ts:.4g} + {T.Te:.4g} = {T.T:.4g} s")


def cmd_bounds(args: argparse.Namespace) -> int:
    """Estimate the bounds, print them with Theorem 1's T, and write JSON.

    The run is built by :func:`~fixedtime_robot.scenarios.build_run` with ``bounds="auto"``
    (the same scenario, nominal model, gains and estimation as ``simulate ROBOT --bounds
    auto``), so both report the same T; ``--uncertainty-set A`` instead makes the URDF the
    nominal model and the bounds hold for every plant within [1-A, 1+A] of it.
    """
    from .bounds import estimate_bounds
    from .controller_file import model_fingerprint
    from .scenarios import build_run, default_controllers

    if args.controller_file:
        return _bounds_from_controller_file(args)
    if args.law is None:  # the arm's default law, as simulate and campaign take it
        args.law = default_controllers(Path(args.robot).stem if args.robot.endswith(".urdf")
                                       else args.robot)[0]
    user = _parse_gains(args.gain)
    known = THEOREM1_GAINS[args.law]
    unknown = sorted(set(user) - set(known))
    if unknown:
        raise InvalidGainError(f"bounds --gain: unknown gain(s) {unknown}; Theorem 1 for "
                               f"{args.law} takes {', '.join(known)}")
    if any(v is None or v == "auto" for v in user.values()):
        raise InvalidGainError(f"bounds --gain: Theorem 1's gains must be numbers, got {user}")
    if args.json:
        check_output_file(args.json, "--json")
    robot = _load(args)
    out = check_output_file(args.json or f"results/bounds-{robot.name}.json", "--json")
    opts: dict[str, Any] = {"margin": args.margin, "holdout": args.holdout}
    if args.preconditioner is not None:
        opts["D"] = "auto" if args.preconditioner == "diagonal" else None
    if args.disturbance_bound is not None:
        opts["disturbance_bound"] = args.disturbance_bound
    kw: dict[str, Any] = dict(gains=user, seed=args.seed, bound_samples=args.samples)
    if args.uncertainty_set is not None:  # robust bounds: the URDF is the nominal model
        b = estimate_bounds(robot, None, uncertainty=args.uncertainty_set,
                            samples=args.samples, seed=args.seed, laws=(args.law,),
                            **{"D": None, **opts})
        run = build_run(robot, args.scenario, args.law, bounds=b, nominal=robot.model, **kw)
        what = f"masses within +-{args.uncertainty_set:g} of the URDF's"
    else:
        run = build_run(robot, args.scenario, args.law, bounds="auto", mass_scale=args.mass_scale,
                        uncertainty=args.mass_uncertainty, bound_options=opts, **kw)
        b = run.bounds
        what = f"nominal {run.meta['nominal']}"
    law = run.controller
    print(f"bounds for {robot.name} ({b.mode}, {what}; scenario {run.meta['scenario']})")
    print(b.table())
    T = law.convergence_time()
    gains = {k: law.params[k] for k in known if k in law.params}
    shown = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in gains.items())
    print(f"Theorem 1 for {args.law} ({shown}): "
          f"Ts = {T.Ts:.4g} s, Te = {T.Te:.4g} s, T = {T.T:.4g} s")
    if run.meta["scenario"] != "generic" and args.uncertainty_set is None:
        given = build_run(robot, run.meta["scenario"], args.law, mass_scale=args.mass_scale,
                          uncertainty=args.mass_uncertainty, **kw)
        if given.bounds.mode == "given":
            print(f"(simulate and campaign use {run.meta['scenario']}'s given bounds unless "
                  f"--bounds auto: with the scenario's given bounds Theorem 1 gives "
                  f"T = {given.controller.convergence_time().T:.4g} s)")
    # the nominal model the bounds are for: build_run refuses them for another one
    b.nominal_sha256 = model_fingerprint(run.nominal)
    doc = b.to_dict()
    doc["theorem1"] = {"law": args.law, "gains": gains, **T._asdict()}
    atomic_write_text(out, json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


def _bounds_from_controller_file(args: argparse.Namespace) -> int:
    """``bounds --controller-file``: the file's bounds and T, through build_run's one path."""
    from .scenarios import build_run

    given = [f for f, v in (("--uncertainty-set", args.uncertainty_set), ("--law", args.law),
                            ("--gain", args.gain)) if v is not None]
    if given:
        raise InvalidArgumentError(
            f"bounds --controller-file: the file fixes the law, its gains and the nominal model;"
            f" drop {', '.join(given)}")
    if args.json:
        check_output_file(args.json, "--json")
    # build_run refuses --mass-scale / --mass-uncertainty beside a file, as in every command
    run = build_run(_load(args), controller_file=args.controller_file,
                    mass_scale=args.mass_scale, uncertainty=args.mass_uncertainty)
    out = check_output_file(args.json or f"results/bounds-{run.robot.name}.json", "--json")
    b, law = run.bounds, run.controller
    print(f"bounds for {run.robot.name} from {args.controller_file} ({b.mode}, nominal "
          f"{run.meta['nominal']})")
    print(b.table())
    doc = b.to_dict()
    if not hasattr(law, "convergence_time"):  # a baseline's file: no Theorem 1
        print(f"{law.name} has no Theorem 1; `design` recorded its own bound in the "
              "controller file (design.predicted_T)")
        atomic_write_text(out, json.dumps(doc, indent=2) + "\n")
        print(f"wrote {out}")
        return 0
    T = law.convergence_time()
    print(f"Theorem 1 for {law.name} (the controller file's gains): "
          f"Ts = {T.Ts:.4g} s, Te = {T.Te:.4g} s, T = {T.T:.4g} s")
    doc["theorem1"] = {"law": law.name, "gains": law.params, **T._asdict()}
    atomic_write_text(out, json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    """Gains from a target time: write a controller file (fixedtime_robot.design)."""
    from .design import design

    out = check_output_file(args.out, "--out")
    d = design(_load(args), args.T, law=args.law, max_initial_error=args.max_initial_error,
               dt=args.dt, kappa_h=args.margin_hold,
               respect_torque_limits=args.respect_torque_limits, scenario=args.scenario,
               mass_scale=args.mass_scale, uncertainty=args.mass_uncertainty, seed=args.seed,
               armature=_armature(args.armature), lock_joints=args.lock,
               bound_samples=args.samples)
    print(d.summary())
    d.controller_file.save(out)
    print(f"wrote {out}")
    return 0


def _summary(result: Any) -> str:
    m = result.metrics
    lines = [f"{result.status}: {result.message}"]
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
    if "realism" in result.meta:
        from .realism import Realism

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
    if "theorem1" in result.meta:
        t1 = result.meta["theorem1"]
        lines.append(f"Theorem 1: T <= Ts + Te = {t1['Ts']:.3g} + {t1['Te']:.3g} = "
                     f"{t1['T']:.3g} s")
    return "\n".join(lines)


def _theorem1(run: Any) -> dict[str, float] | None:
    c = run.controller
    return c.convergence_time()._asdict() if hasattr(c, "convergence_time") else None


def _build(args: argparse.Namespace, controller: str | None) -> Any:
    from .scenarios import build_run

    gains = _parse_gains(args.gain)
    if args.phi is not None:
        gains.update(_parse_gains([f"phi={args.phi}"]))
    return build_run(
        args.robot, args.scenario, controller, gains=gains, bounds=args.bounds, dt=args.dt,
        substeps=args.substeps, duration=args.duration, mass_scale=args.mass_scale,
        uncertainty=args.mass_uncertainty, seed=args.seed, armature=_armature(args.armature),
        lock_joints=args.lock, q0=None if args.q0 is None else _floats(args.q0, "--q0"),
        realism=_realism(args),
        reference=args.reference, disturbance=args.disturbance,
        controller_file=args.controller_file,
    )


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one scenario, save result.npz/json and a PNG, print the metrics."""
    from .plotting import plot_result
    from .scenarios import default_scenario

    if args.controller_file and not args.scenario:
        from .controller_file import ControllerFile

        args.scenario = ControllerFile.load(args.controller_file).scenario
    scenario = args.scenario or default_scenario(Path(args.robot).stem
                                                 if args.robot.endswith(".urdf") else args.robot)
    args.scenario = scenario
    files = ("result.npz", "result.json", "result.png", "playback.html")
    if args.out:
        check_output_dir(args.out, "--out", files)
    run = _build(args, args.controller)  # may estimate bounds: the path was checked before
    out = Path(args.out or f"results/{run.robot.name}-{scenario}-{run.controller.name}")
    if not args.out:
        check_output_dir(out, "--out", files)
    t1 = _theorem1(run)
    if t1 is not None:
        run.meta["theorem1"] = t1
    result = run.simulate(error_bound=args.max_error)
    result.save(out)
    written = [out / "result.npz", out / "result.json"]
    if result.status == "interrupted":
        print(f"{PROG}: interrupted: {result.message}; saved the partial result in {out}",
              file=sys.stderr)
        return 130
    if not args.no_plot:
        written.append(plot_result(result, out / "result.png"))
    if args.html:
        from .visualization import write_html

        written.append(write_html(result, out / "playback.html"))
    print(f"{run.robot.name} / {scenario} / {run.controller.name} ({run.robot.n} DOF, "
          f"dt = {run.dt:g} s)")
    arm = run.robot.armature
    print(f"rotor inertia: {np.round(arm, 6).tolist()} kg m^2 ({run.robot.armature_source}); "
          f"nominal model: {run.meta['nominal']}")
    print(_summary(result))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0 if result.ok else 1


def cmd_compare(args: argparse.Namespace) -> int:
    """Several laws on one scenario: metrics table (md, csv) and overlaid figures."""
    from .comparison import compare

    controllers = None if args.controllers is None else [
        c.strip() for c in args.controllers.split(",") if c.strip()]
    gains = _parse_gains(args.gain)
    if args.phi is not None:
        gains.update(_parse_gains([f"phi={args.phi}"]))
    out = check_output_dir(args.out or f"results/compare-{Path(args.robot).stem}-"
                           f"{args.scenario or 'default'}", "--out")
    cmp_ = compare(args.robot, controllers, args.scenario, out=out, gains=gains,
                   bounds=args.bounds, dt=args.dt, substeps=args.substeps,
                   duration=args.duration, mass_scale=args.mass_scale,
                   uncertainty=args.mass_uncertainty, seed=args.seed,
                   armature=_armature(args.armature), lock_joints=args.lock,
                   q0=None if args.q0 is None else _floats(args.q0, "--q0"),
                   realism=_realism(args), error_bound=args.max_error,
                   reference=args.reference, disturbance=args.disturbance,
                   **({"controller_file": args.controller_file} if args.controller_file
                      else {}))
    if cmp_.interrupted:
        print(f"{PROG}: interrupted: saved the runs computed so far "
              f"({', '.join(cmp_.results)}) in {out}", file=sys.stderr)
        return 130
    print(f"{cmp_.robot} / {cmp_.scenario}")
    print(cmp_.table())
    print("wrote " + ", ".join(str(p) for p in cmp_.files))
    return 0 if all(r.ok for r in cmp_.results.values()) else 1


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Runs A-E and X with the paper's figures and a report of its claims."""
    from .reproduction import reproduce

    check_output_dir(args.out, "--out")
    rep = reproduce(args.out, progress=lambda label: print(label, flush=True),
                    realism=_realism(args))
    for c in rep.claims:
        print(f"[{'holds' if c.holds else 'FAILS'}] {c.text}: {c.measured}")
    print(f"wrote {len(rep.files)} files into {args.out} (report: {Path(args.out) / 'report.md'})")
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    """Play a saved result: live on 127.0.0.1, or as a self-contained HTML file."""
    from .results import SimulationResult
    from .visualization import serve, write_html

    if args.html:
        check_output_file(args.html, "--html")
    result = SimulationResult.load(args.result_dir)
    if args.controller_file:
        _check_result_file(result, args.controller_file)
    if args.html:
        path = write_html(result, args.html, fps=args.fps, meshes=args.meshes)
        size = path.stat().st_size / 1e6
        print(f"wrote {path} ({size:.2f} MB, {result.t[-1]:.3g} s at {args.fps:g} fps)")
        return 0

    def ready(url: str) -> None:
        print(f"playing {args.result_dir} at {url} (Ctrl-C to stop)", flush=True)

    serve(result, fps=args.fps, meshes=args.meshes, seconds=args.seconds, ready=ready)
    return 0


def _check_result_file(result: Any, path: str) -> None:
    """``play --controller-file``: the result must come from that file's nominal model."""
    from .controller_file import ControllerFile, FingerprintMismatchError

    cf = ControllerFile.load(path)
    got = (result.meta.get("nominal") or {}).get("controller_file")
    if got != cf.nominal_sha256:
        raise FingerprintMismatchError(
            f"this result was not made with {path} (its nominal model's fingerprint is "
            f"{(got or 'none')[:12]}..., the file's {cf.nominal_sha256[:12]}...)")
    print(f"{path}: {cf.law} on {cf.robot}, Theorem 1 T = {cf.theorem1.get('T', float('nan')):.4g}"
          " s")


def cmd_campaign(args: argparse.Namespace) -> int:
    """Settling time against initial error over many initial conditions, batched."""
    from .campaign import check_scheduler, run_campaign

    scales = _floats(args.error_scales, "--error-scales")
    check_output_dir(args.out, "--out")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    res = run_campaign(
        args.robot, controllers=None if args.controllers is None else [
            c.strip() for c in args.controllers.split(",") if c.strip()],
        error_scales=scales, samples=args.samples, scenario=args.scenario,
        saturation={"both": (False, True), "off": (False,), "on": (True,)}[args.saturation],
        duration=args.duration, hold=args.hold, dt=args.dt, chunk=args.chunk, seed=args.seed,
        workers=args.workers, scheduler=args.scheduler, gains=_parse_gains(args.gain),
        out=args.out, progress=not args.no_progress, realism=_realism(args),
        controller_file=args.controller_file)
    print((Path(args.out) / "campaign.md").read_text())
    if res.T is not None:
        print(f"Theorem 1: T = {res.T:.4g} s")
    print("wrote " + ", ".join(str(p) for p in res.files))
    if res.interrupted:
        print(f"{PROG}: interrupted: saved the {res.tasks_done} of {res.tasks_total} tasks "
              f"finished in {args.out}", file=sys.stderr)
        return 130
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors on one line (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{PROG}: error: {message} (see `{self.prog} --help`)\n")


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Fixed-time terminal sliding-mode "
                "control (Su, Zheng, Mercorelli 2020) for any URDF arm.", epilog=EPILOG)
    from . import __version__

    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("robots", help="list the bundled robots")
    s.set_defaults(func=cmd_robots)

    s = sub.add_parser("info", help="joints, limits, masses, rotor inertia and c of a robot")
    _robot_args(s)
    s.add_argument("--samples", type=POS_INT, default=4096,
                   help="bound samples (default 4096, as in every command)")
    s.add_argument("--seed", type=int, default=0,
                   help="seed of the nominal draw (--mass-uncertainty) and of the bound sampling")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("bounds", help="estimate m1, m2, c, b0, b2 (and the baselines' b's)")
    _robot_args(s)
    s.add_argument("--scenario", type=NAME, help="gains and nominal model as in simulate "
                   "(default: paper-A on su2020_2dof, generic elsewhere)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--mass-scale", type=POS_FLOAT,
                   help="the URDF is the true plant; nominal = this factor x its masses "
                   "(default 0.8, as in every command)")
    g.add_argument("--mass-uncertainty", type=float, metavar="A",
                   help="the URDF is the TRUE plant; the nominal model's masses are drawn in "
                   "[1-A, 1+A] of it (with --seed), as in every command")
    g.add_argument("--uncertainty-set", type=float, metavar="A",
                   help="robust bounds: the URDF is the NOMINAL model and the bounds hold for "
                   "any true plant with masses within [1-A, 1+A] of it")
    s.add_argument("--disturbance-bound", type=NONNEG_FLOAT, metavar="DM",
                   help="d_M >= ||d(t)|| [N m] (default: the scenario's disturbance)")
    s.add_argument("--samples", type=POS_INT, default=4096,
                   help="bound samples (default 4096, as in every command)")
    s.add_argument("--seed", type=int, default=0,
                   help="seed of the nominal draw (--mass-uncertainty) and of the bound sampling")
    s.add_argument("--margin", type=NONNEG_FLOAT, default=0.05, help="safety margin on the b's")
    s.add_argument("--holdout", type=NONNEG_INT, default=100_000, help="fresh samples to check")
    s.add_argument("--preconditioner", choices=("scalar", "diagonal"),
                   help="scalar M0 (the paper's) or an optimised diagonal D (default: the "
                   "scenario's, as in simulate: scalar on the paper's runs, diagonal on generic)")
    s.add_argument("--law", choices=("fixed-tsmc", "fixed-tsmc-passivity"),
                   help="whose bounds and Theorem 1: the paper's law (and the baselines), or "
                   "also the passivity form's beta_M, beta_C, beta_g, beta_d, mu1, mu2, M_bar, "
                   "M_d, nu (default: the arm's default law, as in simulate: fixed-tsmc on "
                   "the paper's arm, fixed-tsmc-passivity elsewhere)")
    s.add_argument("--gain", action="append", metavar="NAME=VALUE",
                   help="gains for Theorem 1 (k, r, K0 or kappa0, K1, K2, alpha, beta)")
    s.add_argument("--json", metavar="OUT", help="where to write the JSON")
    s.add_argument("--controller-file", metavar="FILE.json",
                   help="a controller file written by `design`: law, gains, bounds and nominal "
                   "model (checked against this arm's fingerprints)")
    s.set_defaults(func=cmd_bounds)

    s = sub.add_parser("design", help="gains from a target time T: write a controller file")
    _robot_args(s)
    s.add_argument("--T", type=POS_FLOAT, required=True, metavar="SECONDS",
                   help="target of Theorem 1's bound T = Ts + Te [s]")
    s.add_argument("--out", required=True, metavar="FILE.json", help="the controller file")
    s.add_argument("--law", choices=("fixed-tsmc", "fixed-tsmc-passivity", "tsmc", "ftsmc",
                                      "computed-torque", "computed-torque-integral"),
                   help="the law to tune (default: the arm's default law); the baselines get "
                   "the bound of their own structure (fixedtime_robot.baseline_design)")
    s.add_argument("--max-initial-error", type=POS_FLOAT, default=1.0, metavar="RAD",
                   help="largest initial error per joint the held loop must stay stable for "
                   "(default 1 rad)")
    s.add_argument("--dt", type=POS_FLOAT, default=1e-3, help="control period [s]")
    s.add_argument("--margin-hold", type=POS_FLOAT, default=0.5, metavar="KAPPA",
                   help="stability margin: dt x slope <= KAPPA for the surface and the "
                   "reaching term (< 2; default 0.5)")
    s.add_argument("--respect-torque-limits", action="store_true",
                   help="also keep the effort estimate within the smallest effort limit")
    s.add_argument("--scenario", type=NAME, help="reference and bounds (default per robot)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--mass-scale", type=POS_FLOAT, help="known plant: nominal = this factor x "
                   "the URDF's masses, the URDF is the truth (default 0.8)")
    g.add_argument("--mass-uncertainty", type=float, metavar="A",
                   help="nominal factors drawn in [1-A, 1+A] (with --seed), the URDF is the "
                   "truth; the same meaning as in simulate")
    s.add_argument("--samples", type=POS_INT, default=4096, help="bound samples")
    s.add_argument("--seed", type=int, default=0,
                   help="seed of the nominal draw (--mass-uncertainty) and of the bound sampling")
    s.set_defaults(func=cmd_design)

    from .gain_docs import gain_help

    gains_help = gain_help()

    def run_args(s: argparse.ArgumentParser) -> None:
        _robot_args(s)
        s.add_argument("--scenario", type=NAME, help="paper-A..E, paper-X or generic "
                       "(default: paper-A on su2020_2dof, generic elsewhere)")
        s.add_argument("--bounds", help="paper, auto (estimate by sampling) or a bounds JSON")
        s.add_argument("--gain", action="append", metavar="NAME=VALUE", help=gains_help)
        s.add_argument("--phi", help="boundary layer: none, a width, or auto")
        s.add_argument("--dt", type=POS_FLOAT, default=1e-3, help="control period [s]")
        s.add_argument("--substeps", type=POS_INT, default=1, help="RK4 steps per period")
        s.add_argument("--duration", type=POS_FLOAT, help="final time [s]")
        g = s.add_mutually_exclusive_group()
        g.add_argument("--mass-scale", type=POS_FLOAT, help="the URDF is the true plant; "
                       "nominal = this factor x its masses (default 0.8, as in bounds)")
        g.add_argument("--mass-uncertainty", type=float, metavar="A",
                       help="the URDF is the TRUE plant; the nominal model's masses are "
                       "drawn in [1-A, 1+A] of it (with --seed), as in every command")
        s.add_argument("--seed", type=int, default=0,
                       help="seed of the nominal draw (--mass-uncertainty) and of the bound "
                       "sampling")
        s.add_argument("--q0", help="initial positions, comma list")
        s.add_argument("--max-error", type=BOUND, default=1e3,
                       help="stop when ||e|| exceeds this [rad] (inf: never)")
        _realism_args(s)
        s.add_argument("--reference", metavar="FILE.csv",
                       help="reference from a CSV: a header row (t, one column per joint, "
                       "optionally v_<joint>, a_<joint>), then times and positions; sparse "
                       "waypoints are joined by a quintic spline at rest at both ends")
        s.add_argument("--disturbance", metavar="SPEC",
                       help="d(t) replacing the scenario's: none, paper (d1), constant:V, "
                       "sine:A,W [N m, rad/s], or a CSV of t, d_1..d_n")
        s.add_argument("--controller-file", metavar="FILE.json",
                   help="a controller file written by `design`: law, gains, bounds and nominal "
                   "model (checked against this arm's fingerprints)")

    s = sub.add_parser("simulate", help="run a scenario and save the result")
    run_args(s)
    s.add_argument("--controller", type=NAME,
                   help="fixed-tsmc-passivity (default on arms), fixed-tsmc "
                   "(default on the paper's arm), tsmc, ftsmc, computed-torque")
    s.add_argument("--out", help="result directory (default results/ROBOT-SCENARIO-CONTROLLER)")
    s.add_argument("--no-plot", action="store_true", help="skip the PNG")
    s.add_argument("--html", action="store_true", help="also write a meshcat playback HTML")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("compare", help="several controllers on one scenario, same plant")
    run_args(s)
    s.add_argument("--controllers", help="comma list of controllers (default: both Fixed TSMC "
                   "laws, tsmc, ftsmc)")
    s.add_argument("--out", help="output directory")
    s.set_defaults(func=cmd_compare)

    s = sub.add_parser("play", help="3D playback of a result in the browser (meshcat)")
    s.add_argument("result_dir", help="a directory written by simulate --out")
    s.add_argument("--html", metavar="OUT.html", help="write a self-contained HTML file "
                   "instead of serving live on 127.0.0.1")
    s.add_argument("--fps", type=FPS, default=30.0, help="animation frames per second")
    s.add_argument("--meshes", choices=("visual", "collision", "shapes"), default="visual",
                   help="robot geometry: the URDF's visual meshes with their colours, "
                   "simplified and cached (default), its collision meshes, or simple shapes")
    s.add_argument("--seconds", type=POS_FLOAT, help="stop serving after this long")
    s.add_argument("--controller-file", metavar="FILE.json",
                   help="a controller file written by `design`: law, gains, bounds and nominal "
                   "model (checked against this arm's fingerprints)")
    s.set_defaults(func=cmd_play)

    s = sub.add_parser("campaign", help="settling time against initial error (fixed time?)")
    s.add_argument("robot", help="bundled name or URDF path")
    s.add_argument("--controllers", help="comma list (default: the arm's default law, tsmc, "
                   "ftsmc)")
    s.add_argument("--error-scales", default="0.01,0.1,1,10,100",
                   help="||e(0)|| magnitudes [rad], comma list")
    s.add_argument("--samples", type=POS_INT, default=200, help="initial conditions per scale")
    s.add_argument("--scenario", type=NAME,
                   help="reference, gains and bounds (default per robot)")
    s.add_argument("--saturation", choices=("both", "off", "on"), default="both",
                   help="off = no torque limits (Theorem 1's setting)")
    s.add_argument("--duration", type=POS_FLOAT, default=40.0, help="longest horizon [s]")
    s.add_argument("--hold", type=NONNEG_FLOAT, default=2.0,
                   help="end a batch once all have stayed settled this long [s]")
    s.add_argument("--dt", type=POS_FLOAT, default=1e-3)
    s.add_argument("--chunk", type=POS_INT, default=2000, help="trajectories per batched task")
    s.add_argument("--seed", type=int, default=0,
                   help="seed of the initial conditions drawn at each error scale")
    s.add_argument("--workers", type=POS_INT, help="local processes (default: CPU count)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    s.add_argument("--gain", action="append", metavar="NAME=VALUE", help=gains_help)
    s.add_argument("--out", default="results/campaign", help="output directory")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--controller-file", metavar="FILE.json",
                   help="a controller file written by `design`: law, gains, bounds and nominal "
                   "model (checked against this arm's fingerprints)")
    _realism_args(s)
    s.set_defaults(func=cmd_campaign)

    s = sub.add_parser("reproduce", help="the paper's runs A-E and X, figures and report")
    s.add_argument("--out", default="results/reproduction", help="output directory")
    _realism_args(s)
    s.set_defaults(func=cmd_reproduce)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fixedtime-robot``.

    Args:
        argv: arguments (default ``sys.argv[1:]``).

    Returns:
        The exit code (:data:`EXIT_CODES`): 0 success, 1 a run that diverged or left its error
        bound, 2 bad input, 130 interrupted (SIGINT or SIGTERM).
    """
    parser = _build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():  # restored on return: the caller's warning state is kept
        warnings.showwarning = _show_warning
        warnings.filterwarnings("default", category=UserWarning, module="fixedtime_robot")
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    saved_term = _terminate_as_interrupt()
    try:
        return int(args.func(args))
    except FixedTimeRobotError as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{PROG}: error: out of memory; use a shorter duration, a larger dt or fewer "
              "samples", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into `head`: the reader left, nothing to report
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        if saved_term is not None:
            signal.signal(signal.SIGTERM, saved_term)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _terminate_as_interrupt() -> Any:
    """SIGTERM raises KeyboardInterrupt, so that it saves and stops like Ctrl-C (main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread
        return None


if __name__ == "__main__":
    sys.exit(main())
