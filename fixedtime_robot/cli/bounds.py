"""``fixedtime-robot bounds ROBOT``: estimate the bounds by sampling, print them with Theorem 1's
T, and write them as JSON.

The run is built by :func:`~fixedtime_robot.sim.build.build_run` with ``bounds="auto"`` (the
same scenario, nominal model, gains and estimation as ``simulate ROBOT --bounds auto``), so both
report the same T; ``--uncertainty-set A`` instead makes the URDF the nominal model and the
bounds hold for every plant within [1-A, 1+A] of it.
"""

from __future__ import annotations

import argparse
import json
import warnings
from typing import Any

from ..bounds.convergence import shortfalls
from ..exceptions import InvalidGainError
from ..files.outputs import atomic_write_text, check_output_file
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "bounds", "THEOREM1_GAINS"]

#: the gains each law's Theorem 1 depends on (``bounds --gain``)
THEOREM1_GAINS = {
    "fixed-tsmc": ("k", "r", "K0", "K1", "K2", "alpha", "beta"),
    "fixed-tsmc-passivity": ("kappa0", "k", "r", "K1", "K2", "alpha", "beta", "delta"),
    "fixed-tsmc-metric": ("kappa0", "k", "r", "K1", "K2", "alpha", "beta", "delta", "m_ref"),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``bounds``: the model group, a law and Theorem 1's gains, and the estimator's options."""
    p = sub.add_parser("bounds", help="estimate m1, m2, c, b0, b2 (and the baselines' b's)")
    common.add_model(p)
    common.add_payload(p)
    p.add_argument("--law", choices=tuple(THEOREM1_GAINS), help=common.HELP["--law"].format(
        laws=", ".join(THEOREM1_GAINS)) + "; its bounds (the passivity form's add beta_M, "
        "beta_C, beta_g, beta_d, mu1, mu2, M_bar, M_d, nu) and Theorem 1")
    common.refuse_renamed(p, "--controller", "--law")
    p.add_argument("--gain", action="append", metavar="NAME=VALUE",
                   help="gains for Theorem 1 (k, r, K0 or kappa0, K1, K2, alpha, beta)")
    p.add_argument("--disturbance-bound", type=common.TORQUE, metavar="DM",
                   help="d_M >= ||d(t)|| [N m] (default: the scenario's disturbance)")
    p.add_argument("--margin", type=common.MARGIN, default=0.05,
                   help="safety margin on the b's")
    p.add_argument("--holdout", type=_holdout, default="auto", metavar="N|auto",
                   help="fresh samples that check the estimate (default auto: 3 x the bound "
                   "samples, which shows at 95%% confidence that fewer than 1 in N "
                   "configurations exceed the bounds; 0: none)")
    p.add_argument("--preconditioner", choices=("scalar", "diagonal"),
                   help="scalar M0 (the paper's) or an optimised diagonal D, for the paper's law "
                   "(default: the scenario's, as in simulate: scalar on the paper's runs, "
                   "diagonal on generic; the passivity form uses no D, so its JSON has D = 1)")
    p.add_argument("--json", metavar="OUT", help="where to write the JSON (default "
                   "results/bounds-ROBOT.json)")
    p.set_defaults(call=lambda a: bounds(
        common.run_spec(a), json_out=a.json, margin=a.margin,
        holdout=a.holdout, preconditioner=a.preconditioner,
        disturbance_bound=a.disturbance_bound))


#: ``--holdout``: an integer >= 0, or ``auto``
_holdout = common.auto_or(common._number(int, lambda x: 0 <= x <= common.MAX_SAMPLES,
                                         f"an integer >= 0 and <= {common.MAX_SAMPLES}, or auto"))


def bounds(spec: RunSpec, *, json_out: str | None = None,
           margin: float = 0.05, holdout: int | str = "auto",
           preconditioner: str | None = None, disturbance_bound: float | None = None) -> int:
    """Estimate the bounds of the spec's run, print them and Theorem 1's T, write the JSON.

    Ends with a warning (one line per part) when the estimate is not converged yet: hold-out
    violations or a running maximum still rising
    (:func:`~fixedtime_robot.bounds.convergence.shortfalls`), with the count, the worst excess
    and the ``--bound-samples`` that would resolve it.

    Args:
        spec: the run (its law one of :data:`THEOREM1_GAINS`; its gains Theorem 1's).
        json_out: the JSON's path (default ``results/bounds-ROBOT.json``).
        margin: safety margin on the b's.
        holdout: fresh samples that check the estimate, or ``"auto"``
            (:func:`~fixedtime_robot.bounds.sampling.holdout_size`).
        preconditioner: ``"scalar"``, ``"diagonal"`` or None (the scenario's).
        disturbance_bound: :math:`d_M` [N m], or None (the scenario's).

    Returns:
        0.
    """
    from ..controllers.controller_file import model_fingerprint
    from ..sim.build import build_run

    if spec.controller_file is not None:
        return _from_controller_file(spec, json_out)
    law_name = spec.law_name  # the arm's default law, as simulate and campaign take it
    user = dict(spec.gains or {})
    known = THEOREM1_GAINS[law_name]
    unknown = sorted(set(user) - set(known))
    if unknown:
        raise InvalidGainError(f"bounds --gain: unknown gain(s) {unknown}; Theorem 1 for "
                               f"{law_name} takes {', '.join(known)}")
    if any(v is None or v == "auto" for v in user.values()):
        raise InvalidGainError(f"bounds --gain: Theorem 1's gains must be numbers, got {user}")
    if json_out:
        check_output_file(json_out, "--json")
    robot = spec.load_robot()
    out = check_output_file(json_out or f"results/bounds-{robot.name}.json", "--json")
    opts: dict[str, Any] = {"margin": margin, "holdout": holdout}
    if preconditioner is not None:
        opts["D"] = "auto" if preconditioner == "diagonal" else None
    if disturbance_bound is not None:
        opts["disturbance_bound"] = disturbance_bound
    spec = spec.replace(robot=robot, law=law_name)
    run = build_run(spec, bounds="auto", bound_options=opts)
    b = run.bounds
    what = (f"masses within +-{spec.uncertainty_set:g} of the URDF's"
            if spec.uncertainty_set is not None else
            f"nominal {({k: v for k, v in run.meta['nominal'].items() if k != 'payload'})}")
    if b.payload is not None:
        what += f"; every payload of {b.payload.describe()}"
    law = run.controller
    print(f"bounds for {robot.name} ({b.mode}, {what}; scenario {run.meta['scenario']})")
    print(b.table())
    T = law.convergence_time()
    gains = {k: law.params[k] for k in known if k in law.params}
    shown = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in gains.items())
    print(f"Theorem 1 for {law_name} ({shown}): "
          f"Ts = {T.Ts:.4g} s, Te = {T.Te:.4g} s, T = {T.T:.4g} s")
    if run.meta["scenario"] != "generic" and spec.uncertainty_set is None \
            and spec.payload is None:  # the paper's bounds hold for no payload
        given = build_run(spec.replace(scenario=run.meta["scenario"]))
        if given.bounds.mode == "given":
            print(f"(simulate and campaign use {run.meta['scenario']}'s given bounds unless "
                  f"--bounds auto: with the scenario's given bounds Theorem 1 gives "
                  f"T = {given.controller.convergence_time().T:.4g} s)")
    # the nominal model the bounds are for: build_run refuses them for another one
    b.nominal_sha256 = model_fingerprint(run.nominal)
    doc = b.to_dict()
    doc["theorem1"] = {"law": law_name, "gains": gains, **T._asdict()}
    atomic_write_text(out, json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    for short in shortfalls(b, law_name):  # last: what the reader must not miss
        warnings.warn(short.describe(), stacklevel=2)
    return 0


def _from_controller_file(spec: RunSpec, json_out: str | None) -> int:
    """``bounds --controller-file``: the file's bounds and T, through build_run's one path (the
    options the file fixes are refused by :func:`~fixedtime_robot.cli.common.run_spec`)."""
    from ..sim.build import build_run

    if json_out:
        check_output_file(json_out, "--json")
    run = build_run(spec)
    out = check_output_file(json_out or f"results/bounds-{run.robot.name}.json", "--json")
    b, law = run.bounds, run.controller
    print(f"bounds for {run.robot.name} from the controller file ({b.mode}, nominal "
          f"{run.meta['nominal']})")
    print(b.table())
    doc = b.to_dict()
    if hasattr(law, "convergence_time"):
        T = law.convergence_time()
        print(f"Theorem 1 for {law.name} (the controller file's gains): "
              f"Ts = {T.Ts:.4g} s, Te = {T.Te:.4g} s, T = {T.T:.4g} s")
        doc["theorem1"] = {"law": law.name, "gains": law.params, **T._asdict()}
    else:  # a baseline's file: no Theorem 1
        print(f"{law.name} has no Theorem 1; `design` recorded its own bound in the "
              "controller file (design.predicted_T)")
    atomic_write_text(out, json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    return 0
