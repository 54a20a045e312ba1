"""``fixedtime-robot info ROBOT``: joints, limits, masses, rotor inertia, c and Theorem 1's T."""

from __future__ import annotations

import argparse

import numpy as np

from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "info"]

#: the laws whose Theorem-1 T ``info`` prints
LAWS = ("fixed-tsmc", "fixed-tsmc-passivity", "fixed-tsmc-metric")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``info``: the model group (the arm, the nominal model, the bounds' samples)."""
    p = sub.add_parser("info", help="joints, limits, masses, rotor inertia and c of a robot")
    common.add_model(p)
    p.set_defaults(call=lambda a: info(common.run_spec(a)))


def info(spec: RunSpec) -> int:
    """Joints, limits, masses, rotor inertia, c (scalar and diagonal) and Theorem 1's T of both
    fixed-time laws on the default scenario.

    Args:
        spec: the run (its arm, nominal model, scenario and bound samples).

    Returns:
        0.
    """
    from ..sim.bounds_cache import cached_spread
    from ..sim.build import build_run

    robot = spec.load_robot()
    m = robot.model
    lo, hi = robot.position_limits
    print(f"{robot.name}: {robot.n} DOF from {robot.urdf_path} ({robot.source})")
    if robot.locked_joints:
        print(f"locked joints: {', '.join(robot.locked_joints)}" + (
            f" (by default, like the bundled {robot.default_lock}'s; --lock none: no default "
            "lock)"
            if robot.default_lock else ""))
    for g in robot.mimic_groups:
        print(f"mimic group, locked whole at the leader's neutral position: {g.describe()}")
    if robot.balance_inertia:
        print(f"inertias repaired (--balance-inertia): {len(robot.inertia_repairs)} links")
        for r in robot.inertia_repairs:
            print(f"  {r.line()}")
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
    sp = cached_spread(robot, samples=spec.bound_samples, seed=spec.seed)
    print(f"lambda(M^-1) in [{sp.m1:.6g}, {sp.m2:.6g}] over {sp.samples} samples")
    print(f"c (scalar M0):   {sp.c_scalar:.6g}   switching gain 1/(1-c) = "
          f"{1 / (1 - sp.c_scalar):.4g}")
    print(f"c (diagonal D):  {sp.c_diagonal:.6g}   switching gain 1/(1-c) = "
          f"{1 / (1 - sp.c_diagonal):.4g}")
    D = np.array(sp.D)
    print(f"D = {np.round(D, 5).tolist()}")
    spec = spec.replace(robot=robot, scenario=spec.scenario_name, bound_laws=LAWS)
    print(f"Theorem 1 on the default scenario ({spec.scenario}, its gains and bounds, "
          f"{spec.bound_samples} bound samples):")
    for law in LAWS:
        run = build_run(spec, law=law)
        spec = spec.replace(bounds=run.bounds)  # estimated once, for both laws
        T = run.controller.convergence_time()
        extra = (f"c = {run.controller.c:.6g} (1/(1-c) = {1 / (1 - run.controller.c):.4g}), "
                 if law == "fixed-tsmc" else "")
        print(f"  {law:<22} {extra}T = Ts + Te = {T.Ts:.4g} + {T.Te:.4g} = {T.T:.4g} s")
    return 0
