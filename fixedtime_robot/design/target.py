"""Gains from a target time T, for any law ``design`` tunes: the dispatch.

The fixed-time laws get the least-effort gains whose Theorem-1 bound meets T
(:mod:`.fixed_time`); the baselines, which have no Theorem 1, the bound of their own structure
(:mod:`.baselines`); the metric form's TSMC and FTSMC siblings, which have none either, the
first candidate their verification passes (:mod:`.siblings`: T_verified only). All design
the run a :class:`~fixedtime_robot.sim.spec.RunSpec` describes, and write a controller file.

>>> d = design("panda", 5.0)                                # doctest: +SKIP
>>> d.controller_file.save("controller.json")               # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import InfeasibleReferenceError, InvalidArgumentError
from ..sim.build import Run, build_run
from ..sim.feasibility import Feasibility, check_run
from ..sim.realism import resolve_realism
from ..sim.spec import RunSpec
from .baselines import BaselineDesign, design_baseline
from .common import BASELINE_LAWS, SIBLING_LAWS, InfeasibleTargetError, check_law
from .fixed_time import Design, design_fixed_time
from .profile import (
    compensation_of,
    profile_disturbance,
    profile_record,
    reference_speeds,
    sensing_band,
    velocity_filter_of_run,
)
from .siblings import SiblingDesign, design_sibling

__all__ = ["design"]


def design(robot: RunSpec | Any, T: float, *, max_initial_error: float = 1.0,
           kappa_h: float = 0.5, kappa_r: float = 1.8, torque_limits: bool = True,
           verify: bool = True, verify_samples: int = 200, search_exponents: bool = True,
           envelope: Any = None, chattering: float | None = None, observer: bool = True,
           **fields: Any) -> Design | BaselineDesign | SiblingDesign:
    r"""The gains of the spec's law for the target ``T``, for the ideal plant or, with the
    spec's ``realism``, for that profile (:mod:`.profile`).

    For a profile, the bounds are estimated with :math:`d_M` raised by the profile's
    :func:`~.profile.profile_disturbance`, the law runs with the profile's nominal friction
    (adapted online within the box the bound covers) and a layer fitted to its sensing, and
    (fixed-time laws) the verification runs under the profile into its reachable band. With
    ``observer`` (the default) a disturbance observer beside the law takes the profile's
    disturbance, the payload and the friction instead (:func:`~.profile.observer_for`): the
    law's bounds are the bare nominal model's, no nominal friction is added but on the
    friction-dominated joints, which take it at the law's :math:`\dot q_r` in the observer's
    stead (:func:`~.profile.bench_additions`), the payload range is drawn by the verification,
    and the band is measured. It is added where the law cannot
    carry the profile alone: a payload or a payload range, or friction inside a torque-rate
    limit (kinova under ``lab`` without either tracks better without it: 2.5e-3 against
    1.3e-2 rad RMS). The controller file records the profile, the band, the observer or the
    compensation, and the disturbance, and a run from it uses that profile unless told
    otherwise.

    Before any design, the reference the run will follow (the spec's ``reference``, else the
    scenario's) is checked against the robot's envelope on the nominal model, with the
    profile's friction and payload (:func:`~fixedtime_robot.sim.feasibility.check_run`); the
    controller file records the reference (``design["reference"]``) and the check
    (``design["feasibility"]``).

    See :func:`_design` for the arguments.

    Raises:
        InfeasibleReferenceError: the reference needs more torque, velocity or range than the
            robot has (the message is :meth:`~fixedtime_robot.sim.feasibility.Feasibility.line`).
    """
    spec = RunSpec.of(robot, "design", **fields)
    realism = resolve_realism(spec.realism)
    how = dict(max_initial_error=max_initial_error, kappa_h=kappa_h, kappa_r=kappa_r,
               torque_limits=torque_limits, verify=verify, verify_samples=verify_samples,
               search_exponents=search_exponents, envelope=envelope, chattering=chattering,
               observer=observer)
    base = build_run(spec.replace(realism=None))  # the reference, d(t)'s bound, the limits
    feasibility = _feasible(base, realism)
    if realism is None:
        return _record(_design(spec.replace(realism=None), T, **how), spec, feasibility)
    compensation = compensation_of(realism, reference_speeds(base.reference, base.duration))
    pd = profile_disturbance(realism, base.robot.model, base.reference, base.duration,
                             base.tau_max, adaptation_range=compensation["adaptation"]["range"]
                             if compensation else None)
    # with a disturbance observer the law's robust term covers what the observer leaves, for
    # which there is no bound (T_verified only): where the law cannot carry the profile alone,
    # a payload (or a payload range), or friction inside a torque-rate limit
    drawn = _payload_of(spec)
    loaded = max(pd.payload) > 0 or drawn is not None
    rated = envelope is not None and torque_limits and envelope.torque_rate is not None
    observed = bool(observer and spec.law_name not in BASELINE_LAWS
                    and (loaded or (rated and max(pd.friction) > 0)))
    how["observer"] = observed
    opts = {**(spec.bound_options or {}),
            "disturbance_bound": float(base.meta["disturbance_bound"])
            + (0.0 if observed else pd.total)}
    profiled = spec.replace(realism=realism, bound_options=opts)
    if observed:  # the law's bounds are the nominal model's; the payload range is verified
        how["payload"] = drawn
        profiled = profiled.replace(payload=None)
    try:
        d = _design(profiled, T, **how)
    except InfeasibleTargetError:
        # the law's own velocity filter slows the loop: a light joint's friction may then
        # keep it out of the band; without the filter the layer fits the raw noise instead
        if spec.law_name in BASELINE_LAWS:
            raise
        d = _design(profiled, T, velocity_filter=False, **how)
    cf = d.controller_file
    if "realism" not in cf.design:  # a baseline: no verification, the same record
        cf.design.update(profile_record(realism, compensation,
                                        sensing_band(realism, None),
                                        velocity_filter_of_run(realism, base)))
    cf.design["profile_disturbance"] = pd.to_dict()
    return _record(d, spec, feasibility)


def _feasible(base: Run, realism: Any) -> Feasibility:
    """The feasibility of the run's reference (with ``realism``'s friction and payload), or
    InfeasibleReferenceError in its one line."""
    f = check_run(base, realism=realism)
    if not f.ok:
        raise InfeasibleReferenceError(f"{f.line()}; no gains can track it: slow the "
                                       "reference down, keep it where gravity needs less, or "
                                       "lighten the payload")
    return f


def _record(d: Design | BaselineDesign | SiblingDesign, spec: RunSpec,
            feasibility: Feasibility) -> Design | BaselineDesign | SiblingDesign:
    """Record in the controller file the reference designed for and its feasibility."""
    ref = spec.reference
    cf = d.controller_file
    cf.design["reference"] = ("scenario" if ref is None else
                              str(ref) if not hasattr(ref, "to_dict") else ref.to_dict())
    cf.design["feasibility"] = feasibility.to_dict()
    return d


def _design(robot: RunSpec | Any, T: float, *, max_initial_error: float = 1.0,
            kappa_h: float = 0.5, kappa_r: float = 1.8, torque_limits: bool = True,
            verify: bool = True, verify_samples: int = 200, search_exponents: bool = True,
            velocity_filter: bool = True, envelope: Any = None,
            chattering: float | None = None, observer: bool = True,
            payload: Any = "spec", **fields: Any) -> Design | BaselineDesign | SiblingDesign:
    """The gains of the spec's law (default: the arm's default law) for the target ``T``.

    Args:
        robot: a :class:`~fixedtime_robot.sim.spec.RunSpec`, or the arm (bundled name, URDF
            path, a loaded robot).
        T: target time [s], > 0.
        max_initial_error: the largest initial error [rad] per joint the gains must keep
            stable under the hold.
        kappa_h: the surface's hold margin (fixed-time laws; :func:`.design_fixed_time`).
        kappa_r: the reaching term's hold limit (fixed-time laws).
        torque_limits: verify with the URDF's torque limits on (the bench; default), else
            without them (Theorem 1's setting) (fixed-time laws).
        verify: simulate the chosen gains (fixed-time laws).
        verify_samples: independent initial errors of the verification (fixed-time laws).
        search_exponents: also search the exponents r and beta (fixed-time laws).
        envelope: the robot's :class:`~fixedtime_robot.sim.envelope.Envelope` the
            verification runs inside (fixed-time laws; None: the URDF's torque limits only).
        chattering: the verification's chattering budget [N m/s] (fixed-time laws).
        observer: under a profile, a disturbance observer beside the law, its band measured
            (fixed-time laws and the metric form's siblings; False: none).
        payload: ``(low, high, frame)`` [kg], the payload range the verification draws
            over, or ``"spec"`` for the spec's (the range its bounds hold over).
        **fields: :class:`~fixedtime_robot.sim.spec.RunSpec` fields (``law``, ``dt``,
            ``mass_scale``, ``bound_samples``, ...), replacing a given spec's.

    Returns:
        The :class:`~.fixed_time.Design` or :class:`~.baselines.BaselineDesign` (its
        ``controller_file`` is ready to save).

    Raises:
        InvalidArgumentError: a bad target, error range, margin or law.
        InfeasibleTargetError: no gains meet ``T``; the message names the smallest feasible T.
    """
    spec = RunSpec.of(robot, "design", **fields)
    if not (np.isfinite(T) and T > 0):
        raise InvalidArgumentError(f"--T must be a finite time > 0 s, got {T}")
    if not (np.isfinite(max_initial_error) and max_initial_error > 0):
        raise InvalidArgumentError(f"--max-initial-error must be > 0 rad, got "
                                   f"{max_initial_error}")
    law = spec.law_name
    drawn = _payload_of(spec) if payload == "spec" else payload
    if law in SIBLING_LAWS:  # no Theorem 1: designed by the default law's verification
        if not verify:
            raise InvalidArgumentError(f"{law} has no Theorem 1: its design is its "
                                       "verification; drop --no-verify")
        return design_sibling(spec.replace(law=law), T, max_initial_error=max_initial_error,
                              torque_limits=torque_limits, verify_samples=verify_samples,
                              velocity_filter=velocity_filter, envelope=envelope,
                              chattering=chattering, payload=drawn, observer=observer)
    check_law(law)
    if law in BASELINE_LAWS:  # no Theorem 1: each baseline's own bound
        return design_baseline(spec.replace(law=law), T, max_initial_error=max_initial_error)
    return design_fixed_time(spec.replace(law=law), T, max_initial_error=max_initial_error,
                             kappa_h=kappa_h, kappa_r=kappa_r, torque_limits=torque_limits,
                             verify=verify, verify_samples=verify_samples,
                             search_exponents=search_exponents,
                             velocity_filter=velocity_filter, envelope=envelope,
                             chattering=chattering, payload=drawn, observer=observer)


def _payload_of(spec: RunSpec) -> Any:
    """The spec's payload range as ``(low, high, frame)`` [kg], or None."""
    p = getattr(spec, "payload", None)
    if p is None or p.high <= 0:
        return None
    return (p.low, p.high, p.frame)
