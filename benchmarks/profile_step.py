"""Where a closed-loop step's time goes: Pinocchio, numpy arithmetic, wrappers and bookkeeping.

Run: ``python benchmarks/profile_step.py [--rounds 15] [--cprofile]``. Panda (rotor inertia
0.1 kg m^2), ``generic`` scenario, Fixed TSMC (``phi="auto"``), dt = 1 ms, one RK4 substep.

The split is by subtraction of pieces timed side by side in one process (interleaved rounds,
medians, µs per sample), each piece run at the states of a recorded closed-loop run:

- **Pinocchio**: 1 ``rnea`` (the nominal C0 q_dot + g0) + 4 ``aba``, bare, on their own data;
- **numpy arithmetic**: ``compute_torque`` with the nominal model's ``nle`` replaced by a lookup
  of precomputed values (the law's own ufuncs, reductions and small helpers, diagnostics
  included), plus ``rk4_hold`` driven by bare ``aba`` minus the 4 bare ``aba``;
- **wrappers**: ``Dynamics.nle`` minus bare ``rnea``, and ``rk4_hold`` through
  ``Dynamics.forward_dynamics`` minus ``rk4_hold`` through bare ``aba`` (``np.ndim``,
  ``configuration``, ``zeros_like``, the extra ``.copy()``);
- **simulator bookkeeping**: the loop's own time minus the law and the RK4 step (a
  ``Reference`` per step, saturation, recording five arrays, the finiteness checks).

``--cprofile`` also prints cProfile's top functions by own time (cProfile inflates small calls,
so use it for the list, not the sizes).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.simulator import rk4_hold
from fixedtime_robot.trajectories import Reference


class _LookupNominal:
    """Stands in for the nominal Dynamics: nle(q, v) returns the next precomputed value."""

    def __init__(self, values: list[np.ndarray]) -> None:
        self.values, self.i = values, 0

    def nle(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        out = self.values[self.i]
        self.i += 1
        return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=15)
    p.add_argument("--duration", type=float, default=0.5)
    p.add_argument("--cprofile", action="store_true")
    args = p.parse_args()

    robot = load_robot("panda", armature=0.1)
    run = build_run(robot, "generic", "fixed-tsmc", duration=args.duration)
    res = run.simulate()
    N = res.t.size
    ctrl = run.controller
    states = list(zip(res.t, res.q, res.v, res.tau))
    refs = [Reference(res.q_des[k], res.v_des[k], res.a_des[k]) for k in range(N)]
    plant, nominal = Dynamics(robot.model), Dynamics(run.nominal)
    m, d = robot.model, robot.model.createData()
    nm, nd = run.nominal, run.nominal.createData()
    zero = np.zeros(robot.n)
    nle_values = [nominal.nle(q, v) for _, q, v, _ in states]
    lookup = _LookupNominal(nle_values)

    def per_sample(body: Callable[[], None]) -> Callable[[], float]:
        def timed() -> float:
            t0 = time.perf_counter()
            body()
            return (time.perf_counter() - t0) / N * 1e6
        return timed

    def step() -> float:
        return run.simulate().meta["wall_time"] / N * 1e6

    def law() -> None:
        ctrl.reset()
        for (t, q, v, _), ref in zip(states, refs):
            ctrl.compute_torque(t, q, v, ref)

    def law_lookup() -> None:
        real, ctrl.nominal, lookup.i = ctrl.nominal, lookup, 0
        try:
            law()
        finally:
            ctrl.nominal = real

    def nle_dyn() -> None:
        for _, q, v, _ in states:
            nominal.nle(q, v)

    def rnea_bare() -> None:
        for _, q, v, _ in states:
            pin.rnea(nm, nd, q, v, zero)

    def aba_bare() -> None:
        for _, q, v, tau in states:
            for _ in range(4):
                pin.aba(m, d, q, v, tau)

    def rk4_dyn() -> None:
        for _, q, v, tau in states:
            rk4_hold(plant.forward_dynamics, q, v, tau, run.dt, 1)

    bare_fwd = lambda q, v, tau: pin.aba(m, d, q, v, tau)  # noqa: E731

    def rk4_bare() -> None:
        for _, q, v, tau in states:
            rk4_hold(bare_fwd, q, v, tau, run.dt, 1)

    loops = {"step": step, **{f.__name__: per_sample(f) for f in (
        law, law_lookup, nle_dyn, rnea_bare, aba_bare, rk4_dyn, rk4_bare)}}
    for f in loops.values():
        f()
    samples: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(args.rounds):
        for k, f in loops.items():
            samples[k].append(f())
    t = {k: statistics.median(v) for k, v in samples.items()}

    split = {
        "Pinocchio (1 rnea + 4 aba, bare)": t["rnea_bare"] + t["aba_bare"],
        "numpy arithmetic: the law": t["law_lookup"],
        "numpy arithmetic: RK4 stages": t["rk4_bare"] - t["aba_bare"],
        "wrappers: Dynamics.nle": t["nle_dyn"] - t["rnea_bare"],
        "wrappers: Dynamics.forward_dynamics": t["rk4_dyn"] - t["rk4_bare"],
        "simulator bookkeeping": t["step"] - t["law"] - t["rk4_dyn"],
    }
    print(f"panda, fixed-tsmc (generic, phi auto), {N} samples, median of {args.rounds} "
          "interleaved rounds, us per sample")
    for k in loops:
        print(f"  piece {k:<14} {t[k]:8.2f}")
    print(f"\n  {'share of the step':<40} {'us':>7} {'%':>6}")
    for k, us in split.items():
        print(f"  {k:<40} {us:7.2f} {100 * us / t['step']:6.1f}")
    print(f"  {'sum (the step: ' + format(t['step'], '.2f') + ')':<40} "
          f"{sum(split.values()):7.2f}")

    if args.cprofile:
        pr = cProfile.Profile()
        pr.enable()
        run.simulate()
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(15)
        print("\n" + s.getvalue())


if __name__ == "__main__":
    main()
