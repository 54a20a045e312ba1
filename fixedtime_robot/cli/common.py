"""What the commands share: argument types, value parsers, and the option groups that build a run.

Every command that builds a run (``info``, ``bounds``, ``design``, ``simulate``, ``compare``,
``campaign``) declares its options through the groups here, so an option has one spelling, one
help text and one meaning everywhere; :func:`run_spec` turns the parsed group into the
:class:`~fixedtime_robot.sim.spec.RunSpec` the command runs. Renamed options are refused in one
line that names the new spelling (:func:`refuse_renamed`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from ..exceptions import InvalidArgumentError, InvalidGainError
from ..sim.simulator import check_work
from ..sim.spec import MAX_SUBSTEPS, RunSpec
from ..validation import (  # noqa: F401 - the numeric types, used as common.X by the commands
    BOUND,
    CHUNK,
    DT,
    DURATION,
    ERROR,
    FLOAT,
    FPS,
    HOLD,
    INITIAL_CONDITIONS,
    KAPPA,
    MARGIN,
    MASS_SCALE,
    MAX_ARMATURE,
    MAX_ERROR_SCALE,
    MAX_SAMPLES,
    MAX_SECONDS,
    NAME,
    NONNEG_FLOAT,
    NONNEG_INT,
    POS_FLOAT,
    POS_INT,
    PRIORITY,
    RATE,
    SAMPLES,
    SEED,
    SETTLE_BY,
    TIME,
    TORQUE,
    VERIFY_SAMPLES,
    _number,
    auto_or,
    error_scales,
    floats,
    parse_float,
    ranged,
    rates,
)

__all__ = ["PROG", "POS_INT", "NONNEG_INT", "POS_FLOAT", "NONNEG_FLOAT", "BOUND", "NAME", "FPS",
           "floats", "parse_value", "parse_gains", "parse_armature", "names", "law_names", "locks",
           "add_robot", "add_nominal", "add_model", "add_run", "add_law", "add_laws", "add_bounds",
           "add_motion", "add_duration", "add_realism", "add_html", "add_progress",
           "add_settle_by", "SETTLE_BY", "settle_by_failure", "refuse_renamed",
           "run_spec", "realism", "add_payload", "payload", "PAYLOAD",
           "HELP"]


#: the command's name, as it prints itself
PROG = "fixedtime-robot"
#: ``--substeps``: RK4 steps of the plant per control period
SUBSTEPS = _number(int, lambda x: 1 <= x <= MAX_SUBSTEPS, f"an integer in [1, {MAX_SUBSTEPS}]")


def _payload_range(text: str) -> Any:
    """``--payload``: ``MAX`` or ``MIN:MAX`` [kg], a one-line usage error otherwise."""
    from ..model.payload import PayloadRange

    try:
        return PayloadRange.parse(text)
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--payload ")) from None


_payload_range.__name__ = "MAX or MIN:MAX [kg]"
#: ``--payload``: a :class:`~fixedtime_robot.model.payload.PayloadRange` at the tool frame
PAYLOAD = _payload_range


def parse_value(text: str) -> Any:
    """``none``/``null`` -> None, ``auto``, one number, a comma list of numbers, else the text."""
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low == "auto":
        return "auto"
    parts = [p for p in text.split(",") if p.strip()]
    try:
        nums = [parse_float(p) for p in parts]
    except ValueError:
        return text
    return nums[0] if len(nums) == 1 and "," not in text else nums


def parse_gains(items: Sequence[str] | None) -> dict[str, Any]:
    """``--gain NAME=VALUE`` items as a dict (``tuning=given|arm`` kept as text).

    Raises:
        InvalidArgumentError: an item without ``=``.
        InvalidGainError: a value that is not a number, a list, auto or none.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        if "=" not in item:
            raise InvalidArgumentError(f"--gain expects NAME=VALUE (e.g. K0=5,4), got {item!r}")
        key, value = item.split("=", 1)
        parsed = parse_value(value)
        if key.strip() == "tuning" and parsed in ("given", "arm"):  # the baselines' from_bounds
            out["tuning"] = parsed
            continue
        if isinstance(parsed, str) and parsed != "auto":
            raise InvalidGainError(f"--gain {key.strip()}: expected a number, a comma list "
                                   f"(e.g. 5,4), auto or none, got {value!r}")
        out[key.strip()] = parsed
    return out


def parse_armature(text: str | None) -> float | list[float] | None:
    """``--armature``: one value, or a comma list per joint."""
    if text is None:
        return None
    values = floats(text, "--armature")
    if not all(0 <= x <= MAX_ARMATURE for x in values):
        raise InvalidArgumentError(f"--armature expects rotor inertias >= 0 and <= "
                                   f"{MAX_ARMATURE:g} [kg m^2], got {text!r}")
    return values[0] if len(values) == 1 and "," not in text else values


def names(text: str | None) -> list[str] | None:
    """A comma list of names (``--laws``), or None."""
    return None if text is None else [c.strip() for c in text.split(",") if c.strip()]


def law_names() -> str:
    """The registered laws, for the help texts (read from the registry)."""
    from ..controllers.registry import CONTROLLERS

    return ", ".join(CONTROLLERS)


#: The help text of every shared option: one meaning per option name, in every command.
HELP: dict[str, str] = {
    "robot": "bundled name (see `robots`), any example-robot-data name, or a URDF path",
    "--armature": "rotor inertia [kg m^2]: one value or a comma list per joint (replaces the "
                  "URDF's drake:rotor_inertia)",
    "--lock": "lock a joint at its neutral position (repeatable; default: the bundled arm's, "
              "or its family's: so101 like so100; `--lock none`: none). A mimic joint's group "
              "is locked whole (leader and followers, at multiplier x leader + offset)",
    "--balance-inertia": "repair link inertias no rigid body has (a small negative principal "
                         "moment, a broken triangle inequality, a massless moving leaf) by "
                         "the nearest physical ones, said per link (a controller file "
                         "remembers it)",
    "--package-dir": "directory for package:// mesh URIs (repeatable)",
    "--mass-scale": "the URDF is the true plant; the nominal model's masses and inertias are "
                    "this factor x its own (default: the scenario's, 0.8)",
    "--mass-uncertainty": "the URDF is the true plant; the nominal model's masses are drawn in "
                          "[1-A, 1+A] of it (with --seed)",
    "--uncertainty-set": "robust bounds: the URDF is the nominal model, and the bounds hold for "
                         "any true plant with masses within [1-A, 1+A] of it",
    "--seed": "seed of every random draw: the nominal masses (--mass-uncertainty), the bound "
              "samples and, in campaign, the initial conditions",
    "--scenario": "paper-A..E, paper-X or generic (default: paper-A on su2020_2dof, generic "
                  "elsewhere; a controller file's own)",
    "--dt": "control period [s] (zero-order hold; default: a controller file's, else 1e-3)",
    "--bound-samples": "configurations sampled to estimate the bounds (default 4096)",
    "--bounds": "paper, auto (estimate by sampling) or a bounds JSON (default: the paper's on "
                "its runs, estimated elsewhere)",
    "--controller-file": "a controller file written by `design`: law, gains, bounds and "
                         "nominal model (checked against this arm's fingerprints)",
    "--law": "the law (default: a controller file's, else fixed-tsmc on the paper's arm and "
             "fixed-tsmc-metric elsewhere); one of {laws}",
    "--laws": "comma list of laws (default: the arm's default law and the baselines); from "
              "{laws}",
    "--phi": "boundary layer of the law: none, a width, or auto",
    "--q0": "initial positions [rad], comma list (default: the reference's start + 0.1 rad)",
    "--reference": "reference from a CSV: a header row (t, one column per joint, optionally "
                   "v_<joint>, a_<joint>), then times and positions; sparse waypoints are "
                   "joined by a quintic spline at rest at both ends. Or poses of the tool "
                   "frame, told apart by the header t,x,y,z[,qx,qy,qz,qw] or "
                   "t,x,y,z,roll,pitch,yaw [s, m, rad]: turned into a joint reference by IK "
                   "(pink with the [ik] extra, else CLIK; preferred posture --q0)",
    "--frame": "the frame whose poses --reference gives (default: the tool frame, the end of "
               "the chain)",
    "--retime": "poses timed faster than the URDF's velocity limits allow: stretch their times "
                "(with a warning that gives the new ones) instead of refusing them",
    "--disturbance": "d(t) replacing the scenario's: none, paper (d1), constant:V, sine:A,W "
                     "[N m, rad/s], or a CSV of t, d_1..d_n",
    "--duration": "how long each run lasts [s]",
    "--substeps": f"RK4 steps of the plant per control period (default 1, at most "
                  f"{MAX_SUBSTEPS})",
    "--max-error": "stop a run, as diverged, when ||e|| exceeds this [rad] (inf: never; "
                   "default 1e3)",
    "--realism": "sensing, delay, actuators and friction between plant and law: ideal "
                 "(default; with --controller-file, the profile it was designed for), lab, "
                 "industrial, or a JSON/TOML file (docs/realism.md); in design: the profile "
                 "to design and verify for",
    "--realism-set": "set one realism parameter, e.g. encoder_counts=40000 or delay=2 "
                     "(repeatable; on top of --realism, or of the controller file's profile)",
    "--html": "also write a self-contained playback HTML file (default path: playback.html "
              "in the result directory)",
    "--settle-by": "exit 1 (after saving) unless the run settled into its band by this time: "
                   "auto (the time it states: a controller file's T_cert or T_verified, or "
                   "Theorem 1's T; without one, the end of the run) or seconds (default: a "
                   "run that did not settle still exits 0, and its verdict says so)",
    "--payload": "a payload range [kg] at the tool frame (or --payload-frame) that the bounds "
                 "and the design's verification cover; one number is 0:MAX",
    "--payload-frame": "the frame carrying --payload (default: the tool frame, the end of the "
                       "chain)",
    "--no-progress": "no progress bars (on stderr: shown when it is a terminal, and by "
                     "campaign always)",
}


class _Renamed(argparse.Action):
    """An old spelling: refused at parse time, in one line naming the new one."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, new: str,
                 **kw: Any) -> None:
        super().__init__(option_strings, dest, nargs="?", help=argparse.SUPPRESS, **kw)
        self.new = new

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        parser.error(f"{option_string} was renamed: use {self.new}")


def refuse_renamed(p: argparse.ArgumentParser, old: str, new: str) -> None:
    """Refuse ``old`` in one line that names ``new`` (hidden from ``--help``)."""
    p.add_argument(old, action=_Renamed, new=new, dest=f"_renamed_{old.strip('-')}")


def _add(p: Any, flag: str, **kw: Any) -> None:
    p.add_argument(flag, help=HELP[flag].format(laws=law_names()), **kw)


def add_robot(p: argparse.ArgumentParser) -> None:
    """The arm: ``robot``, ``--armature``, ``--lock``, ``--balance-inertia``,
    ``--package-dir``."""
    p.add_argument("robot", help=HELP["robot"])
    _add(p, "--armature", metavar="J")
    _add(p, "--lock", action="append", metavar="JOINT")
    _add(p, "--balance-inertia", action="store_true", default=None)
    _add(p, "--package-dir", action="append", default=[], metavar="DIR")


def locks(given: Sequence[str] | None) -> list[str] | None:
    """``--lock`` items as the joints to lock: None (the default lock) when not given, none
    for ``--lock none``.

    Raises:
        InvalidArgumentError: ``none`` beside joint names.
    """
    if given is None or "none" not in given:
        return None if given is None else list(given)
    others = [j for j in given if j != "none"]
    if others:
        raise InvalidArgumentError(f"--lock none locks no joint; drop it or the joint names "
                                   f"{others}")
    return []


def add_nominal(p: argparse.ArgumentParser) -> None:
    """The nominal model the law knows: ``--mass-scale | --mass-uncertainty |
    --uncertainty-set``, ``--seed``."""
    g = p.add_mutually_exclusive_group()
    _add(g, "--mass-scale", type=MASS_SCALE)
    _add(g, "--mass-uncertainty", type=FLOAT, metavar="A")
    _add(g, "--uncertainty-set", type=FLOAT, metavar="A")
    _add(p, "--seed", type=SEED, default=0)


def add_model(p: argparse.ArgumentParser) -> None:
    """What every command that builds a run takes: the arm, the nominal model, the scenario,
    the control period, the bound samples and a controller file."""
    add_robot(p)
    add_nominal(p)
    _add(p, "--scenario", type=NAME)
    _add(p, "--dt", type=DT)
    _add(p, "--bound-samples", type=SAMPLES, default=4096, metavar="N")
    _add(p, "--controller-file", metavar="FILE.json")
    add_progress(p)
    refuse_renamed(p, "--samples", "--bound-samples for the bound samples (and, in campaign, "
                   "--initial-conditions for the initial conditions per scale)")


def add_run(p: argparse.ArgumentParser, *, several: bool = False) -> None:
    """Everything a simulated run takes: the model group, the law (or ``several`` laws), given
    bounds, the motion and the realism."""
    add_model(p)
    (add_laws if several else add_law)(p)
    add_bounds(p)
    add_motion(p)
    add_realism(p)


def add_law(p: argparse.ArgumentParser, *, gains: bool = True) -> None:
    """One law: ``--law`` (and ``--gain``, ``--phi``)."""
    _add(p, "--law", type=NAME)
    refuse_renamed(p, "--controller", "--law")
    if gains:
        _add_gains(p)


def add_laws(p: argparse.ArgumentParser) -> None:
    """Several laws: ``--laws``, ``--gain``, ``--phi``."""
    _add(p, "--laws", metavar="A,B,...")
    refuse_renamed(p, "--controllers", "--laws")
    _add_gains(p)


def _add_gains(p: argparse.ArgumentParser) -> None:
    from ..controllers.gain_docs import gain_help

    p.add_argument("--gain", action="append", metavar="NAME=VALUE", help=gain_help())
    _add(p, "--phi")


def add_bounds(p: argparse.ArgumentParser) -> None:
    """Given bounds: ``--bounds``."""
    _add(p, "--bounds")


def add_motion(p: argparse.ArgumentParser, *, q0: bool = True,
               duration: str = "(default: the scenario's, or the reference's end)") -> None:
    """The motion of a run: ``--q0``, ``--reference``, ``--frame``, ``--retime``,
    ``--disturbance``, ``--duration``, ``--substeps``, ``--max-error``."""
    if q0:
        _add(p, "--q0")
    _add(p, "--reference", metavar="FILE.csv")
    _add(p, "--frame", type=NAME)
    _add(p, "--retime", action="store_true")
    _add(p, "--disturbance", metavar="SPEC")
    add_duration(p, duration)
    _add(p, "--substeps", type=SUBSTEPS, default=1)
    _add(p, "--max-error", type=BOUND, default=1e3)


def add_duration(p: argparse.ArgumentParser, said: str, **kw: Any) -> None:
    """``--duration``, with the command's default said after the shared help."""
    p.add_argument("--duration", type=DURATION, help=f"{HELP['--duration']} {said}", **kw)


def add_realism(p: argparse.ArgumentParser) -> None:
    """``--realism`` and ``--realism-set``."""
    _add(p, "--realism", metavar="PROFILE|FILE")
    _add(p, "--realism-set", action="append", metavar="NAME=VALUE")


def add_payload(p: argparse.ArgumentParser) -> None:
    """``--payload MIN:MAX`` and ``--payload-frame NAME``."""
    _add(p, "--payload", type=PAYLOAD, metavar="MIN:MAX")
    _add(p, "--payload-frame", type=NAME, metavar="NAME")


def payload(args: argparse.Namespace) -> Any:
    """The :class:`~fixedtime_robot.model.payload.PayloadRange` of ``--payload`` at
    ``--payload-frame``, or None.

    Raises:
        InvalidArgumentError: ``--payload-frame`` without ``--payload``.
    """
    import dataclasses

    a = vars(args)
    given, frame = a.get("payload"), a.get("payload_frame")
    if given is None:
        if frame is not None:
            raise InvalidArgumentError(f"--payload-frame {frame} names the frame of a payload "
                                       "range; give --payload MIN:MAX [kg] too")
        return None
    return given if frame is None else dataclasses.replace(given, frame=frame)


def add_progress(p: argparse.ArgumentParser) -> None:
    """``--no-progress`` (every command that may run for seconds has it)."""
    _add(p, "--no-progress", action="store_true")


def add_settle_by(p: argparse.ArgumentParser) -> None:
    """``--settle-by auto|SECONDS``."""
    _add(p, "--settle-by", type=SETTLE_BY, metavar="auto|SECONDS")


def settle_by_failure(verdict: Any, settle_by: str | float | None) -> str | None:
    """The one line for stderr when a run did not settle by ``--settle-by``, else None.

    Args:
        verdict: the run's :class:`~fixedtime_robot.sim.verdict.Verdict`.
        settle_by: ``"auto"``, a time [s], or None (no check).
    """
    if settle_by is None or verdict is None:
        return None
    if settle_by == "auto":
        by = verdict.stated_time if verdict.stated_time is not None else verdict.end
        said = (verdict.stated() if verdict.stated_time is not None
                else f"the end of the run, {by:.4g} s")
    else:
        by, said = float(settle_by), f"{float(settle_by):g} s"
    if verdict.settled_by(by):
        return None
    return (f"{PROG}: not settled by {said} (--settle-by {settle_by}): "
            f"{verdict.line(reasons=False)}")


def add_html(p: argparse.ArgumentParser) -> None:
    """``--html [OUT.html]``."""
    _add(p, "--html", nargs="?", const="", metavar="OUT.html")


def realism(args: argparse.Namespace) -> Any:
    """The :class:`~fixedtime_robot.sim.realism.Realism` of ``--realism`` and
    ``--realism-set``, ``"ideal"`` when that was said (a controller file's profile is then not
    used), or None when neither was given."""
    from ..sim.realism import resolve_realism

    sets = {}
    for item in getattr(args, "realism_set", None) or ():
        if "=" not in item:
            raise InvalidArgumentError(
                f"--realism-set expects NAME=VALUE (e.g. delay=1), got {item!r}")
        key, value = item.split("=", 1)
        sets[key.strip()] = parse_value(value)
    given = getattr(args, "realism", None)
    if not sets and given is not None and str(given) in ("ideal", "none"):
        return "ideal"  # said: not the controller file's profile either
    if sets and given is None and getattr(args, "controller_file", None):
        given = _designed_realism(args.controller_file)  # the sets go on the file's profile
    return resolve_realism(given, sets)


def _designed_realism(path: Any) -> Any:
    """A controller file's ``design.realism``, or None (none, or a file building reports)."""
    from ..controllers.controller_file import ControllerFile
    from ..exceptions import FixedTimeRobotError

    try:
        return (ControllerFile.load(path).design or {}).get("realism")
    except (FixedTimeRobotError, OSError):
        return None


def run_spec(args: argparse.Namespace) -> RunSpec:
    """The :class:`~fixedtime_robot.sim.spec.RunSpec` the parsed option groups describe.

    Raises:
        FixedTimeRobotError: bad values (gains, lists, a controller file).
    """
    a = vars(args)
    gains = parse_gains(a.get("gain"))
    if a.get("phi") is not None:
        gains.update(parse_gains([f"phi={a['phi']}"]))
    q0 = a.get("q0")
    spec = RunSpec(
        a["robot"], armature=parse_armature(a.get("armature")), lock_joints=locks(a.get("lock")),
        balance_inertia=a.get("balance_inertia"),
        package_dirs=tuple(a.get("package_dir") or ()), mass_scale=a.get("mass_scale"),
        uncertainty=a.get("mass_uncertainty"), uncertainty_set=a.get("uncertainty_set"),
        seed=a.get("seed", 0), scenario=a.get("scenario"), reference=a.get("reference"),
        frame=a.get("frame"), retime=a.get("retime", False),
        disturbance=a.get("disturbance"), q0=None if q0 is None else floats(q0, "--q0"),
        duration=a.get("duration"), law=a.get("law"), gains=gains or None,
        controller_file=a.get("controller_file"), bounds=a.get("bounds"),
        bound_samples=a.get("bound_samples", 4096), dt=a.get("dt"),
        substeps=a.get("substeps", 1), realism=realism(args), payload=payload(args))
    _refuse_beside_file(spec, a)
    if spec.duration is not None:  # before any work (the bounds, the reference's check)
        check_work(spec.duration, spec.dt, spec.substeps)
    return spec


def _refuse_beside_file(spec: RunSpec, a: dict[str, Any]) -> None:
    """A controller file fixes the law and its gains (and its dt, checked by the spec):
    ``--law`` (another than the file's), ``--gain`` and ``--phi`` beside it are refused in one
    line, never silently overriding the file; so are ``--bounds`` (the file's bounds are the
    ones its gains and stated times were made for)."""
    cf = spec.controller_file
    if cf is None:
        return
    if a.get("bounds") is not None:
        raise InvalidArgumentError(
            f"--controller-file {a['controller_file']} fixes the bounds (b0 = "
            f"{cf.bounds.get('b0', float('nan')):.4g}, {cf.bounds.get('mode', 'given')}) its "
            f"gains and stated times were made for; drop --bounds {a['bounds']} (or run "
            "`fixedtime-robot design` again on other bounds)")
    given = [flag for flag, key in (("--gain", "gain"), ("--phi", "phi"))
             if a.get(key) is not None]
    if a.get("law") not in (None, cf.law):
        given.insert(0, f"--law {a['law']}")
    if given:
        raise InvalidArgumentError(
            f"--controller-file {a['controller_file']} fixes the law ({cf.law}) and its gains; "
            f"drop {', '.join(given)} (or run `fixedtime-robot design` for another law)")
