"""``fixedtime-robot design ROBOT --T SECONDS --out FILE``: gains from a target time, written as a
controller file (:func:`~fixedtime_robot.design.target.design`)."""

from __future__ import annotations

import argparse

from ..files.outputs import check_output_file
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "design"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``design``: the model group, the law, the target and the hold's margins."""
    p = sub.add_parser("design", help="gains from a target time T: write a controller file")
    common.add_model(p)
    common.add_law(p, gains=False)
    p.add_argument("--T", type=common.POS_FLOAT, required=True, metavar="SECONDS",
                   help="target of Theorem 1's bound T = Ts + Te [s]")
    p.add_argument("--out", required=True, metavar="FILE.json", help="the controller file")
    p.add_argument("--max-initial-error", type=common.POS_FLOAT, default=1.0, metavar="RAD",
                   help="largest initial error per joint the held loop must stay stable for "
                   "(default 1 rad)")
    p.add_argument("--margin-hold", type=common.POS_FLOAT, default=0.5, metavar="KAPPA",
                   help="stability margin: dt x slope <= KAPPA for the surface and the "
                   "reaching term (< 2; default 0.5)")
    p.add_argument("--no-torque-limits", action="store_true",
                   help="verify without the URDF's torque limits (Theorem 1's setting); by "
                   "default the design is verified with them on, as on the bench")
    common.refuse_renamed(p, "--respect-torque-limits", "nothing: the torque limits are "
                          "respected by default (the design is verified with them on); "
                          "--no-torque-limits lifts them")
    common.add_realism(p)
    p.add_argument("--verify-samples", type=common.POS_INT, default=200, metavar="N",
                   help="independent initial errors of the verification (default 200: a "
                   "failure probability <= 0.035 at confidence 0.999 when none fails)")
    p.set_defaults(call=lambda a: design(
        common.run_spec(a), a.T, out=a.out, max_initial_error=a.max_initial_error,
        margin_hold=a.margin_hold, torque_limits=not a.no_torque_limits,
        verify_samples=a.verify_samples))


def design(spec: RunSpec, T: float, *, out: str, max_initial_error: float = 1.0,
           margin_hold: float = 0.5, torque_limits: bool = True,
           verify_samples: int = 200) -> int:
    """Design the spec's law for the target ``T`` and write the controller file.

    Args:
        spec: the run (its law: the one to tune; its dt: the control period).
        T: the target [s].
        out: the controller file's path.
        max_initial_error: the largest initial error per joint [rad].
        margin_hold: the surface's hold margin :math:`\\kappa_h`.
        torque_limits: verify with the URDF's torque limits on (else Theorem 1's setting).
        verify_samples: independent initial errors of the verification.

    Returns:
        0.
    """
    from ..design.target import design as design_run

    path = check_output_file(out, "--out")
    d = design_run(spec, T, max_initial_error=max_initial_error, kappa_h=margin_hold,
                   torque_limits=torque_limits, verify_samples=verify_samples)
    print(d.summary())
    d.controller_file.save(path)
    print(f"wrote {path}")
    return 0
