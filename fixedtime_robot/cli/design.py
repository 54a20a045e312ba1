"""``fixedtime-robot design ROBOT --T SECONDS --out FILE``: gains from a target time, written as a
controller file (:func:`~fixedtime_robot.design.target.design`)."""

from __future__ import annotations

import argparse
from typing import Any

from ..files.outputs import check_output_file
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "design"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``design``: the model group, the law, the target and the hold's margins."""
    p = sub.add_parser("design", help="gains from a target time T: write a controller file")
    common.add_model(p)
    common.add_law(p, gains=False)
    p.add_argument("--T", type=common.TIME, required=True, metavar="SECONDS",
                   help="target of Theorem 1's bound T = Ts + Te [s]")
    p.add_argument("--out", required=True, metavar="FILE.json", help="the controller file")
    p.add_argument("--max-initial-error", type=common.ERROR, default=None, metavar="RAD",
                   help="the set verified: the per-joint box |e_i(0)| <= RAD at rest relative "
                   "to the reference, clipped to the joint limits less the envelope's margin "
                   "(its corners, each joint alone at +-RAD, and --verify-samples uniform "
                   "draws; default 1 rad, and with --envelope or --torque-rate 0.2 rad: the "
                   "farthest `run` starts from the reference, its --start-tolerance)")
    p.add_argument("--margin-hold", type=common.KAPPA, default=0.5, metavar="KAPPA",
                   help="stability margin: dt x slope <= KAPPA for the surface and the "
                   "reaching term (< 2; default 0.5)")
    p.add_argument("--no-torque-limits", action="store_true",
                   help="verify without the URDF's torque limits (Theorem 1's setting); by "
                   "default the design is verified with them on, as on the bench")
    common.refuse_renamed(p, "--respect-torque-limits", "nothing: the torque limits are "
                          "respected by default (the design is verified with them on); "
                          "--no-torque-limits lifts them")
    common.add_realism(p)
    common.add_payload(p)
    p.add_argument("--envelope", default=None, metavar="NAME",
                   help="the robot's envelope the verification runs inside, with the run "
                   "loop's watchdog and limiter (torque and torque-rate limits, joint and "
                   "velocity limits less the watchdog's margins, the error bound): urdf (the "
                   "URDF's limits, no rate limit) or franka (the FCI's torque limits and 1000 "
                   "N m/s); default: none, the URDF's torque limits alone without the "
                   "watchdog")
    p.add_argument("--torque-rate", type=common.rates, default=None, metavar="NM_PER_S",
                   help="torque-rate limit [N m/s] replacing the envelope's: one value, or "
                   "one per joint as a comma list; the metric form's allocation then stays "
                   "inside it")
    p.add_argument("--chattering", type=common.RATE, default=1e4, metavar="NM_PER_S",
                   help="chattering budget: each verified trajectory's torque total variation "
                   "per second after T, summed over joints [N m/s] (default 1e4)")
    p.add_argument("--no-observer", action="store_true",
                   help="under --realism, no disturbance observer beside the law (by default "
                   "one estimates the payload, friction and model error from the measured "
                   "motion and the command subtracts it; its band is then measured on the "
                   "verification's corners)")
    # the reference the user will run (default the scenario's), checked against the envelope
    common._add(p, "--reference", metavar="FILE.csv")
    common._add(p, "--frame", type=common.NAME)
    common._add(p, "--retime", action="store_true")
    p.add_argument("--verify-samples", type=common.VERIFY_SAMPLES, default=200, metavar="N",
                   help="independent uniform draws of the verification (default 200: a "
                   "failure probability <= ln(K/0.001)/200 at confidence 0.999 when none of "
                   "them fails, for the K candidates verified on them: 0.035 for one)")
    p.set_defaults(call=lambda a: design(
        common.run_spec(a), a.T, out=a.out, max_initial_error=_covered(a),
        margin_hold=a.margin_hold, torque_limits=not a.no_torque_limits,
        verify_samples=a.verify_samples, envelope=_envelope(a), chattering=a.chattering,
        observer=not a.no_observer))


def _covered(a: argparse.Namespace) -> float:
    """``--max-initial-error``, else its default: the run loop's start tolerance inside an
    envelope (a run starts no farther from the reference), 1 rad otherwise."""
    from ..hardware.safety import SafetyLimits

    if a.max_initial_error is not None:
        return float(a.max_initial_error)
    inside = a.envelope is not None or a.torque_rate is not None
    return float(SafetyLimits().start_tolerance) if inside else 1.0


def _envelope(a: argparse.Namespace) -> Any:
    """The :class:`~fixedtime_robot.sim.envelope.Envelope` of ``--envelope`` and
    ``--torque-rate``, or None when neither is given."""
    from ..sim.envelope import envelope_of

    if a.envelope is None and a.torque_rate is None:
        return None  # the URDF's torque limits alone, as before envelopes
    return envelope_of(a.envelope, a.torque_rate)


def design(spec: RunSpec, T: float, *, out: str, max_initial_error: float = 1.0,
           margin_hold: float = 0.5, torque_limits: bool = True,
           verify_samples: int = 200, envelope: Any = None,
           chattering: float | None = None, observer: bool = True) -> int:
    """Design the spec's law for the target ``T`` and write the controller file.

    Args:
        spec: the run (its law: the one to tune; its dt: the control period).
        T: the target [s].
        out: the controller file's path.
        max_initial_error: the largest initial error per joint [rad].
        margin_hold: the surface's hold margin :math:`\\kappa_h`.
        torque_limits: verify with the URDF's torque limits on (else Theorem 1's setting).
        verify_samples: independent initial errors of the verification.
        envelope: the robot's envelope of the verification (None: the URDF's torque limits).
        chattering: the chattering budget [N m/s] of the verification.
        observer: under a profile, a disturbance observer beside the law.

    Returns:
        0.

    Raises:
        InfeasibleReferenceError: the reference needs more than the robot's envelope allows
            (exit 2, in one line, before any design).
    """
    from ..design.target import design as design_run

    path = check_output_file(out, "--out")
    d = design_run(spec, T, max_initial_error=max_initial_error, kappa_h=margin_hold,
                   torque_limits=torque_limits, verify_samples=verify_samples,
                   envelope=envelope, chattering=chattering, observer=observer)
    print(d.summary())
    feasibility = d.controller_file.design.get("feasibility")
    if feasibility:
        print(feasibility["line"])
    d.controller_file.save(path)
    print(f"wrote {path}")
    return 0
