r"""Gains from a target time: the least-effort gains whose Theorem-1 bound meets a target T.

``fixedtime-robot design ROBOT --T 3 --out controller.json`` builds the arm's default run
(nominal model, bounds) through :func:`~fixedtime_robot.sim.build.build_run`, then searches the
gains :math:`k, K_0` (or :math:`\kappa_0`), :math:`K_1, K_2` of a fixed-time law (scalar on
every joint) on a logarithmic grid, with the exponents :math:`r \in \{1.2, 1.3, 1.5, 2\}`
and :math:`\beta \in \{1.2, 1.5, 2\}` beside the scenario's (:math:`\alpha, \delta` stay the
scenario's; ``search_exponents=False`` keeps all of them), and keeps, among those that satisfy

1. **the target**: Theorem 1's :math:`T_s + T_e \le T` (:mod:`~fixedtime_robot.controllers.theory`);
2. **the surface under the hold**: the sliding dynamics :math:`\dot e = -K_1 S_\alpha(e)
   - K_2 \operatorname{Sig}^\beta(e)` have slope at most
   :math:`K_1\delta^{\alpha-1} + \beta K_2 E^{\beta-1}` over :math:`|e_i| \le E` (the largest
   initial error), and :math:`dt \cdot` slope :math:`\le \kappa_h`;
3. **the reaching term under the hold**: the reaching torque gives
   :math:`\dot s = -a\,g\operatorname{Sig}^r(s) + \dots` with :math:`|s_i| \le s_0 = K_1
   S_\alpha(E) + K_2 E^\beta` from rest at :math:`|e_i| \le E`; one held step shrinks
   :math:`|s|` while :math:`dt\, a\, g\, s_0^{r-1} < 2` (the secant of
   :math:`\operatorname{Sig}^r`, not its slope: the slope is 0 at the equilibrium), so
   :math:`dt\,a\,g\,s_0^{r-1} \le \kappa_r` (default 1.8). For the paper's law with
   :math:`K_0 = g_0 M_0`, :math:`a = m_2 \cdot 2/(m_1+m_2)` (exact:
   :math:`\lambda(D^{1/2}M^{-1}D^{1/2}) \le m_2`); for the passivity form with
   :math:`K_0 = \kappa_0\operatorname{diag}\hat M`, :math:`a` bounds
   :math:`\lambda_{\max}(M^{-1}\operatorname{diag}\hat M)` sampled near the reference
   (:func:`reaching_amplification`);
4. **the switching term under the hold**: the sampling-aware layer ``phi="auto"``
   (:class:`~fixedtime_robot.controllers.layer.BoundaryLayer`) keeps
   :math:`dt\,(u/\varphi)\,m \le \kappa` at every sample, so the file always uses it;
5. optionally **the torque limits**: the effort estimate below within the smallest limit,

the one with the least **effort estimate**: the gain-dependent torque at the largest initial
error, from rest (:math:`\dot e = 0`, so the surface's feed-forward term is 0),

- paper's law: :math:`K_{0,\max} s_0^r + \sqrt{d_{\max}}\,(k + b_0 + c K_{0,\max} s_0^r)/(1-c)`;
- passivity form: :math:`\kappa_0 M_d s_0^r + \sqrt{\bar M}\,(k + \beta_g + \beta_d)`

[N m] (:math:`\tau_0`, the model feed-forward, does not depend on the gains and is left out).
A target below the smallest T the constraints allow raises :class:`InfeasibleTargetError`,
which names that T and, when one exists, the largest covered error at which the target is
feasible (a bisection on log E, rounded down to 2 digits).

**Verification.** The limits are per-term linearisations, so the chosen gains are then
simulated under the hold without saturation (:func:`verify_gains`: each joint alone at
:math:`\pm E`, and 4 random initial errors on each of the spheres :math:`E, E/10, E/100,
E/1000`); every trajectory must settle to the law's :math:`\delta` before T. If one does
not, the search is repeated with both hold limits shrunk by 0.7, up to 5 times, and then
fails (:class:`InfeasibleTargetError`). The controller file records the outcome
(``design.verification``, ``design.attempts``).

**Why Panda at T = 2 s diverged, and why it is refused now** (measured): the earlier reaching
limit used :math:`\mu_2 = 0.84` for :math:`a`. Near the generic reference Panda's
:math:`q_2 \approx 0` aligns the axes of joints 1 and 3, and
:math:`\lambda_{\max}(M^{-1}\operatorname{diag}\hat M)` is 60-68 (eigenvector: joints 1 and 3
in antiphase), so the gains chosen for T = 2 s (:math:`\kappa_0 = 31.6`) had
:math:`dt\,a\,\kappa_0 s_0^{r-1}` of 5-10: the reaching term, not the switching term or the
surface: from 40 initial errors on each of the spheres 0.1 and 1 rad, 29 and 22 diverged
within 10 ms; with :math:`\kappa_0 \le 10` none did, with k = 10 instead of 316 or a layer
3 times thicker 25/22 and 28/22 still did). With :math:`a` sampled, the smallest T the hold
allows on Panda at 1 rad is 4.95 s with the scenario's exponents and 3.11 s with the
exponent search, so ``design panda --T 2`` fails, names 3.11 s, and says that 2 s is
feasible with ``--max-initial-error 0.12`` (that design verifies, and a 10^3-error campaign
up to 0.12 rad settles by 0.07 s: ``docs/design.md``). Gains with a Theorem-1 T <= 2 s at
1 rad need a figure :math:`dt\,a\,\kappa_0 s_0^{r-1}` above 2 (a held step then grows
:math:`|s|`); those tried (r = 1.1-1.3,
:math:`\beta = 2`, :math:`\kappa_0` = 22-45) diverged in simulation.
The grid spans :math:`k, K_1, K_2 \in [10^{-2}, 10^3]` and :math:`g_0, \kappa_0 \in [10^{-3},
10^4]`, 8 points a decade; the smallest T is the smallest over that grid. A design takes
1-4 s on a quiet machine, up to ~6 s under load (the bound estimate, 12-13 exponent pairs on
the grid, one verification batch; the bisection of a refusal about 2 s more).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.controller_file import ControllerFile, model_fingerprint, urdf_fingerprint
from ..controllers.registry import make_controller_from_bounds
from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..sim.batch import initial_conditions, simulate_batch
from ..sim.build import build_run
from ..sim.spec import RunSpec
from .common import InfeasibleTargetError, round_up

__all__ = ["Design", "design_fixed_time", "reaching_amplification", "verify_gains"]

_K = np.logspace(-2, 3, 41)      # k
_G = np.logspace(-3, 4, 57)      # g0 (paper's law: K0 = g0 M0) or kappa0
_K12 = np.logspace(-2, 3, 41)    # K1, K2
#: the exponents searched besides the scenario's: r of Sig^r(s), beta of Sig^beta(e)
_R = (1.2, 1.3, 1.5, 2.0)
_BETA = (1.2, 1.5, 2.0)
_ATTEMPTS = 5                    # screenings, each with the hold limits shrunk by _SHRINK
_SHRINK = 0.7


@dataclass
class Design:
    """What :func:`design` chose.

    Attributes:
        law: registry name.
        gains: the chosen gains (constructor keywords).
        Ts: Theorem 1's reaching time [s].
        Te: Theorem 1's sliding time [s].
        T: Ts + Te [s], <= the target.
        target: the target T [s].
        effort: the effort estimate [N m] (module docstring).
        binding: the constraints within 10% of their limit, e.g. ``["target T",
            "reaching term under the hold"]``.
        usage: each constraint's value over its limit (1 = binding).
        smallest_T: the smallest T the constraints allow [s].
        controller_file: the file to save.
        verification: :func:`verify_gains`' outcome for these gains (None when not verified).
    """

    law: str
    gains: dict[str, Any]
    Ts: float
    Te: float
    T: float
    target: float
    effort: float
    binding: list[str]
    usage: dict[str, float]
    smallest_T: float
    controller_file: ControllerFile = field(repr=False)
    verification: dict[str, Any] | None = None

    def summary(self) -> str:
        """Several lines for the terminal."""
        g = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in self.gains.items() if k not in ("K0",))
        if "K0" in self.gains:
            g += f", K0={np.round(self.gains['K0'], 4).tolist()}"
        use = ", ".join(f"{k} {v:.2f}" for k, v in self.usage.items())
        return "\n".join([
            f"design for {self.controller_file.robot} / {self.law}: target T = "
            f"{self.target:g} s (smallest feasible T = {self.smallest_T:.4g} s)",
            f"gains: {g}",
            f"Theorem 1: Ts = {self.Ts:.4g} s, Te = {self.Te:.4g} s, T = {self.T:.4g} s",
            f"effort estimate (gain-dependent torque at the largest initial error, from rest): "
            f"{self.effort:.4g} N m",
            f"binding: {', '.join(self.binding) or 'none'}; usage (value/limit): {use}",
            self._verified(),
        ])

    def _verified(self) -> str:
        v = self.verification
        if v is None:
            return "not verified in simulation (verify=False)"
        E = self.controller_file.design["max_initial_error"]
        return (f"verified under the hold, without saturation: {v['initial_conditions']} "
                f"initial errors up to {E:g} rad, 0 diverged, all settled by "
                f"{v['max_settling']:.3g} s < {self.target:g} s")


def _surface(E: float, alpha: float, beta: float, delta: float) -> tuple[Any, Any, Any, Any]:
    """Over the (K1, K2) grid: Te terms' factors, the surface slope factors and s0."""
    K1, K2 = np.meshgrid(_K12, _K12, indexing="ij")
    s_a = max(E, delta) ** alpha if E >= delta else delta ** (alpha - 1) * E
    s0 = K1 * s_a + K2 * E ** beta
    slope = K1 * delta ** (alpha - 1) + beta * K2 * max(E, delta) ** (beta - 1)
    return K1, K2, s0, slope


def _screen(T: float, Ts: Any, Te: Any, s0: Any, surf: Any, effort: Callable[[Any], Any],
            reach_gain: Any, r: float, dt: float, kappa_h: float, kappa_r: float,
            tau_lim: float | None) -> tuple[tuple[float, tuple[int, int, int, int]] | None,
                                            float]:
    """The least-effort grid point meeting ``T`` under the limits, and the smallest T allowed.

    Args:
        T: the target [s].
        Ts: Theorem 1's reaching time on the (k, g) grid [s].
        Te: Theorem 1's sliding time on the (K1, K2) grid [s].
        s0: the largest |s_i| from rest on the (K1, K2) grid.
        surf: the surface slope on the (K1, K2) grid [1/s].
        effort: the effort estimate on the (k, g) grid at one s0 [N m].
        reach_gain: the reaching term's acceleration gain a g on the (k, g) grid.
        r: the reaching exponent.
        dt: control period [s].
        kappa_h: limit of dt x surface slope.
        kappa_r: limit of the reaching term's figure dt a g s0^(r-1).
        tau_lim: the torque limit the effort must respect, or None.

    Returns:
        ``(effort, (i, j, a, c))`` of the chosen point (None when none meets T), and the
        smallest T over the points within the limits (inf when there is none).
    """
    best: tuple[float, tuple[int, int, int, int]] | None = None
    smallest = np.inf
    for i in range(s0.shape[0]):
        for j in range(s0.shape[1]):
            if dt * surf[i, j] > kappa_h:
                continue
            ok = dt * reach_gain * s0[i, j] ** (r - 1) <= kappa_r
            eff = effort(s0[i, j])
            if tau_lim is not None:
                ok &= eff <= tau_lim
            if not ok.any():
                continue
            T_ij = Ts + Te[i, j]
            smallest = min(smallest, float(T_ij[ok].min()))
            meet = ok & (T_ij <= T)
            if meet.any():
                e_m = np.where(meet, eff, np.inf)
                a, c = np.unravel_index(int(np.argmin(e_m)), e_m.shape)
                if best is None or e_m[a, c] < best[0]:
                    best = (float(e_m[a, c]), (i, j, int(a), int(c)))
    return best, smallest


class _Grid:
    """Theorem 1's times, the hold figures and the effort over the gain grid, for one law,
    one covered error E and one pair of exponents (r, beta)."""

    def __init__(self, law: str, b: Any, n: int, E: float, alpha: float, beta: float,
                 r: float, delta: float) -> None:
        self.law, self.alpha, self.beta, self.r, self.delta = law, alpha, beta, r, delta
        K1, K2, self.s0, self.surf = _surface(E, alpha, beta, delta)
        self.Te = (2.0 ** ((1 - alpha) / 2) / ((1 - alpha) * K1)
                   + 2.0 ** ((1 - beta) / 2) * n ** ((beta - 1) / 2) / ((beta - 1) * K2))
        kk, gg = np.meshgrid(_K, _G, indexing="ij")  # (k, g)
        self.gg = gg
        if law == "fixed-tsmc":
            D = np.ones(n) if b.D is None else np.asarray(b.D, float)
            msum = b.m1 + b.m2
            self.K0_of_g = 2.0 / msum * D  # K0 = g M0
            self.Ts = (2.0 / (kk * np.sqrt(msum)) + 2.0 * n ** ((r - 1) / 2)
                       * D.max() ** ((r + 1) / 2) / ((r - 1) * gg * self.K0_of_g.min()
                                                     * msum ** ((r + 1) / 2)))

            def effort(s: Any) -> Any:
                reach = gg * self.K0_of_g.max() * s ** r
                return reach + np.sqrt(D.max()) * (kk + b.b0 + b.c * reach) / (1 - b.c)
        else:
            q = b.passivity
            b_coef = q.mu1 * (n * q.M_d) ** ((1 - r) / 2) * (2.0 / q.nu) ** ((r + 1) / 2)
            self.Ts = np.sqrt(2.0) / (kk * np.sqrt(q.mu1)) + 2.0 / ((r - 1) * gg * b_coef)

            def effort(s: Any) -> Any:
                return gg * q.M_d * s ** r + np.sqrt(q.M_bar) * (kk + q.beta_g + q.beta_d)
        self.effort = effort

    def gains(self, i: int, j: int, a: int, c: int) -> dict[str, Any]:
        """The constructor keywords of grid point (K1[i], K2[j], k[a], g[c])."""
        out: dict[str, Any] = {"k": float(_K[a]), "K1": float(_K12[i]), "K2": float(_K12[j]),
                               "alpha": self.alpha, "beta": self.beta, "r": self.r,
                               "delta": self.delta, "phi": "auto"}
        g = float(_G[c])
        if self.law == "fixed-tsmc":
            out["K0"] = (g * self.K0_of_g).tolist()
        else:
            out["kappa0"] = g
        return out


def _largest_covered(feasible: Callable[[float], bool], E: float) -> float | None:
    """The largest covered error in [E/1000, E] at which ``feasible`` holds (a bisection on
    log E, to 5%, rounded down to 2 digits), or None when it fails even at E/1000."""
    lo = E * 1e-3
    if not feasible(lo):
        return None
    hi = E
    while hi / lo > 1.05:
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    step = 10.0 ** (np.floor(np.log10(lo)) - 1)  # rounded down to 2 digits: still feasible
    return float(np.floor(lo / step + 1e-9) * step)


def reaching_amplification(run: Any, E: float, *, samples: int = 256, seed: int = 0,
                           margin: float = 1.1) -> float:
    r"""How much the passivity form's reaching term accelerates s: a sampled bound of
    :math:`\lambda_{\max}(M^{-1}(q)\operatorname{diag}\hat M(q))` near the reference.

    The reaching torque :math:`-\kappa_0\operatorname{diag}\hat M\,\operatorname{Sig}^r(s)`
    gives :math:`\dot s = -\kappa_0 M^{-1}\operatorname{diag}\hat M\,\operatorname{Sig}^r(s)
    + \dots`; the eigenvalues of :math:`M^{-1}\operatorname{diag}\hat M` are real, positive,
    and those of :math:`\mu_2` (:math:`M^{-1}\hat M`) only when :math:`\hat M` is diagonal. On
    arms with two joints whose axes align (Panda at :math:`q_2 \approx 0`: joints 1 and 3 in
    antiphase) it is 60-70 where :math:`\mu_2 = 0.84`.

    Args:
        run: the :class:`~fixedtime_robot.sim.build.Run` (true plant, nominal model, reference).
        E: the largest initial error [rad]: q = reference + E u (u on the unit sphere),
            clipped to the joint limits, and the reference itself.
        samples: configurations.
        seed: seed of the draw.
        margin: factor on the largest sampled value.

    Returns:
        The bound (>= 0).
    """
    plant, nom = Dynamics(run.robot.model), Dynamics(run.nominal)
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, run.duration, samples)
    q_ref = run.reference(t).q
    u = rng.normal(size=q_ref.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    lo, hi = run.robot.position_limits
    q = np.vstack([q_ref, np.clip(q_ref + E * rng.uniform(0, 1, (samples, 1)) * u, lo, hi)])
    M, Mh = plant.mass_matrix(q), nom.mass_matrix(q)
    d = np.sqrt(np.einsum("bii->bi", Mh))  # D^(1/2): D^(1/2) M^-1 D^(1/2) is symmetric
    S = d[:, :, None] * np.linalg.inv(M) * d[:, None, :]
    return margin * float(np.linalg.eigvalsh(S)[:, -1].max())


def verify_gains(run: Any, controller: Any, T: float, E: float, *, samples: int = 4,
                 seed: int = 0) -> dict[str, Any]:
    r"""Simulate the held loop (no saturation) from worst-case initial errors up to ``E``.

    The initial conditions are the reference's start plus ``E`` on each joint alone, both
    signs (the largest :math:`|s_i|` from rest), and ``samples`` random ones on the sphere
    :math:`\|e(0)\| = E\cdot 10^{-j}`, j = 0..3
    (:func:`~fixedtime_robot.sim.batch.initial_conditions`, seeds ``seed + j``), at rest
    relative to the reference. The run lasts
    ``T`` (it stops early once every trajectory has stayed settled for 0.25 s).

    Args:
        run: the :class:`~fixedtime_robot.sim.build.Run`.
        controller: the law with the gains to check.
        T: the target [s]: every trajectory must settle to the law's delta before it.
        E: the largest initial error [rad].
        samples: random initial conditions per decade.
        seed: their seed.

    Returns:
        ``passed``, ``initial_conditions``, ``diverged``, ``unsettled`` and ``max_settling``
        [s] (nan when none settled).
    """
    ref0 = run.reference(0.0)
    n = run.robot.n
    q0 = [ref0.q + E * np.vstack([np.eye(n), -np.eye(n)])]
    q0 += [initial_conditions(ref0.q, E * 10.0 ** -j, samples, seed + j) for j in range(4)]
    q = np.vstack(q0)
    res = simulate_batch(run.robot, controller, run.reference, duration=T, q0=q,
                         v0=np.broadcast_to(ref0.v, q.shape), dt=run.dt, tau_max=np.inf,
                         error_bound=10.0 * (E + 1.0), eps=(controller.delta,),
                         hold=min(0.25, T / 4))
    st = res.settling[:, 0]
    unsettled = int((np.isnan(st) & ~res.diverged).sum())
    worst = float(np.nanmax(st)) if np.isfinite(st).any() else float("nan")
    return {"passed": bool(not res.diverged.any() and not unsettled and worst < T),
            "initial_conditions": int(q.shape[0]), "diverged": int(res.diverged.sum()),
            "unsettled": unsettled, "max_settling": worst}


def design_fixed_time(spec: RunSpec, T: float, *, max_initial_error: float = 1.0,
                      kappa_h: float = 0.5, kappa_r: float = 1.8,
                      respect_torque_limits: bool = False, verify: bool = True,
                      verify_samples: int = 4, search_exponents: bool = True) -> Design:
    """The least-effort gains of the spec's fixed-time law whose Theorem-1 bound is <= ``T``
    (module docstring), for the run the spec builds (its arm, nominal model, bounds, scenario
    and control period ``spec.dt``).

    Args:
        spec: the run (its ``law`` one of :data:`~fixedtime_robot.design.common.FIXED_TIME_LAWS`).
        T: target time [s], > 0.
        max_initial_error: the largest initial error [rad] the gains must keep stable
            under the hold (per joint).
        kappa_h: the surface's stability margin: dt x slope <= kappa_h (< 2 is the held
            loop's limit).
        kappa_r: the reaching term's limit: dt a kappa0 s0^(r-1) <= kappa_r (< 2: one held
            step shrinks ``|s|``).
        respect_torque_limits: also require the effort estimate <= the smallest effort limit.
        verify: simulate the chosen gains from worst-case initial errors (:func:`verify_gains`)
            and, while they fail, screen again with the hold limits shrunk by 0.7 (up to 5
            times).
        verify_samples: random initial conditions per decade of the verification.
        search_exponents: also search r in (1.2, 1.3, 1.5, 2) and beta in (1.2, 1.5, 2); False
            keeps the scenario's.

    Returns:
        The :class:`Design` (its ``controller_file`` is ready to save).

    Raises:
        InvalidArgumentError: a bad margin.
        InfeasibleTargetError: no gains meet ``T`` (or none that met it passed the
            verification); the message names the smallest feasible T and, when there is one,
            the largest covered error at which ``T`` is feasible (also its attributes
            ``smallest_T`` and ``largest_error``).
    """
    for label, v in (("kappa_h", kappa_h), ("kappa_r", kappa_r)):
        if not 0 < v < 2:
            raise InvalidArgumentError(f"{label} must be in (0, 2), got {v}")
    law, dt, seed = spec.law_name, spec.dt, spec.seed
    run = build_run(spec.replace(law=law))
    b, p, n = run.bounds, run.controller.params, run.robot.n
    alpha, delta = p["alpha"], p["delta"]
    exponents = [(p["r"], p["beta"])] + ([(r_, b_) for r_ in _R for b_ in _BETA
                                          if (r_, b_) != (p["r"], p["beta"])]
                                         if search_exponents else [])
    E = float(max_initial_error)
    tau_lim = float(np.min(run.tau_max))
    lim = tau_lim if respect_torque_limits else None
    accel_of: dict[float, float] = {}

    def screen(E_: float, shrink: float) -> tuple[Any, float]:
        """The least-effort point over every exponent pair at covered error E_."""
        if E_ not in accel_of:
            accel_of[E_] = (2.0 * b.m2 / (b.m1 + b.m2) if law == "fixed-tsmc"
                            else reaching_amplification(run, E_, seed=seed))
        best, smallest = None, np.inf
        for r_, beta_ in exponents:
            g = _Grid(law, b, n, E_, alpha, beta_, r_, delta)
            found, sm = _screen(T, g.Ts, g.Te, g.s0, g.surf, g.effort, accel_of[E_] * g.gg,
                                r_, dt, kappa_h * shrink, kappa_r * shrink, lim)
            smallest = min(smallest, sm)
            if found is not None and (best is None or found[0] < best[0][0]):
                best = (found, g)
        return best, smallest

    attempts: list[dict[str, Any]] = []
    smallest0 = None
    for attempt in range(_ATTEMPTS if verify else 1):
        shrink = _SHRINK ** attempt
        best, smallest = screen(E, shrink)
        smallest0 = smallest if smallest0 is None else smallest0
        if best is None:
            break
        (eff_best, (i, j, a, c)), grid = best
        gains = grid.gains(i, j, a, c)
        ctrl = make_controller_from_bounds(law, Dynamics(run.nominal), b, dt=dt, **gains)
        if not verify:
            break
        check = verify_gains(run, ctrl, T, E, samples=verify_samples, seed=seed)
        attempts.append({"limit_scale": shrink, "gains": {k_: gains[k_] for k_ in
                                                          ("k", "K1", "K2", "kappa0", "K0",
                                                           "r", "beta") if k_ in gains},
                         **check})
        if check["passed"]:
            break
    else:
        best = None
    why = "the 1 ms hold" if dt == 1e-3 else f"the {dt:g} s hold"
    lim_text = " and the torque limits" if respect_torque_limits else ""
    if best is None and not attempts:
        covered = _largest_covered(lambda E_: screen(E_, 1.0)[0] is not None, E)
        alt = ("" if covered is None else
               f", or T = {T:g} s with --max-initial-error {covered:.2g}")
        if not np.isfinite(smallest0):
            raise InfeasibleTargetError(
                f"no gains of {law} satisfy {why}{lim_text} at any T for initial errors up to "
                f"{E:g} rad" + (f" (the smallest effort limit, {tau_lim:g} N m, is below the "
                                "effort estimate of every searched gain, whose switching part "
                                "covers the model error whatever the gains: drop "
                                "--respect-torque-limits)"
                                if respect_torque_limits else ""), smallest_T=smallest0)
        raise InfeasibleTargetError(
            f"no gains of {law} reach T <= {T:g} s within {why}{lim_text} for initial errors "
            f"up to {E:g} rad; the smallest feasible T is {round_up(smallest0)} s{alt}",
            smallest_T=smallest0, largest_error=covered)
    if best is None:
        last = attempts[-1]
        raise InfeasibleTargetError(
            f"no gains of {law} reaching T <= {T:g} s stayed stable under {why} in simulation "
            f"for initial errors up to {E:g} rad ({len(attempts)} least-effort candidates, "
            f"the last: {last['diverged']} diverged, {last['unsettled']} unsettled of "
            f"{last['initial_conditions']}); the smallest T the hold limits allow is "
            f"{round_up(smallest0)} s: try a larger T or a smaller --max-initial-error",
            smallest_T=smallest0)
    smallest = smallest0
    accel = accel_of[E]
    t1 = ctrl.convergence_time()
    shrink = attempts[-1]["limit_scale"] if attempts else 1.0
    usage = {"target T": t1.T / T,
             "surface under the hold": dt * float(grid.surf[i, j]) / (kappa_h * shrink),
             "reaching term under the hold": dt * accel * float(grid.gg[a, c])
             * float(grid.s0[i, j]) ** (grid.r - 1) / (kappa_r * shrink),
             "torque limits": eff_best / tau_lim}
    binding = [k_ for k_, v in usage.items() if v >= 0.9
               and (k_ != "torque limits" or respect_torque_limits)]
    robot_obj = run.robot
    desc = {key: v for key, v in run.meta["nominal"].items() if key != "controller_file"}
    cf = ControllerFile(
        law=law, gains=gains, bounds=b.to_dict(), nominal=desc, robot=robot_obj.name,
        scenario=run.meta["scenario"], armature=np.asarray(robot_obj.armature).tolist(),
        urdf_sha256=urdf_fingerprint(robot_obj.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=dt, theorem1=t1._asdict(),
        design={"target_T": T, "max_initial_error": E, "kappa_h": kappa_h,
                "kappa_r": kappa_r, "reaching_amplification": accel,
                "verification": attempts[-1] if attempts else None,
                "attempts": attempts,
                "effort_estimate": eff_best, "effort_limit_min": tau_lim,
                "binding": binding, "usage": usage, "smallest_T": smallest,
                "respect_torque_limits": respect_torque_limits,
                "bound_samples": spec.bound_samples},
        source=robot_obj.name if robot_obj.source != "path" else str(robot_obj.urdf_path),
        package_dirs=list(robot_obj.package_dirs))
    return Design(law, gains, t1.Ts, t1.Te, t1.T, T, eff_best, binding, usage, smallest, cf,
                  attempts[-1] if attempts else None)
