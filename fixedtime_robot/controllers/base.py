r"""The controller interface and the logic every sliding-mode law shares.

A controller maps the measured state and the desired motion to a torque request:
``compute_torque(t, q, v, ref) -> tau`` with ``q, v`` of shape ``(n,)`` (one arm) or ``(B, n)``
(a batch of arms in lockstep). It never saturates: the simulator applies the torque limits.
After each call, :attr:`Controller.s` holds the sliding variable it used, same shape as ``q``.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..dynamics import Dynamics, shape_errors
from ..exceptions import InvalidGainError
from ..jit import Kernel, kernel, prange
from ..trajectories import Reference
from ..validation import in_range, positive_diagonal

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["Controller", "positive_diagonal", "in_range", "unit_direction", "BoundaryLayer",
           "LayerGainWarning"]

Array = NDArray[np.float64]


def unit_direction(s: Array, norm: Array, phi: float | Array) -> Array:
    r"""The switching direction :math:`s / (\|s\| + \varphi)`, defined everywhere.

    For the discontinuous law (``phi = 0``) it is 0 where :math:`s = 0` exactly: (24) leaves
    :math:`s/\|s\|` undefined there, and any unit vector would be as valid; 0 is the
    set-valued map's minimum-norm element.

    Args:
        s: the (weighted) sliding variable, ``(..., n)``.
        norm: its norm, ``(..., 1)``.
        phi: boundary-layer width >= 0, scalar or ``(..., 1)``.

    Returns:
        ``(..., n)``.
    """
    den = norm + phi
    return np.divide(s, den, out=np.zeros_like(s), where=den > 0)


@kernel
def layer_width(P: Array, u: float, m: float, state: Array) -> float:
    r"""The layer :math:`\varphi` for the switching gain ``u``; 0 for the discontinuous law.

    ``"auto"`` gives :math:`\varphi = \max(\varphi_{\min}, u\,m\,dt/\kappa)`. It also keeps
    the figures of :meth:`BoundaryLayer.diagnostics` in ``state``: the auto layer's range and
    the largest :math:`dt\,(u/\varphi)\,m`.

    Args:
        P: :meth:`BoundaryLayer.packed`, ``[mode, phi, phi_min, kappa, dt]``.
        u: the switching gain (>= 0).
        m: the law's amplification bound (:math:`m_2` or :math:`\mu_2`).
        state: ``[phi_min_used, phi_max_used, max_layer_gain]``, updated in place.

    Returns:
        :math:`\varphi` >= 0.
    """
    mode, dt = P[0], P[4]
    if mode == 0.0:
        return 0.0
    if mode == 2.0:
        phi = max(P[2], u * m * dt / P[3])
        state[0] = min(state[0], phi)
        state[1] = max(state[1], phi)
    else:
        phi = P[1]
    if dt == dt:  # dt given
        state[2] = max(state[2], dt * u / phi * m)
    return phi


_ZERO = np.zeros(0)


def zero_rows(shape: tuple[int, ...]) -> Array:
    """A shared read-only array of zeros of ``shape`` (C-contiguous), e.g. the zero
    acceleration of a batched RNEA, without a new allocation per call."""
    global _ZERO
    size = math.prod(shape)
    if _ZERO.size < size:
        _ZERO = np.zeros(max(size, 2 * _ZERO.size))
        _ZERO.flags.writeable = False
    return _ZERO[:size].reshape(shape)


@kernel
def merge_layer_state(state: Array, part: Array) -> None:
    """Fold the per-chunk figures ``part`` ``(C, 3)`` of a parallel rows kernel into ``state``
    (the min, max and max that :func:`layer_width` keeps)."""
    for c in range(part.shape[0]):
        state[0] = min(state[0], part[c, 0])
        state[1] = max(state[1], part[c, 1])
        state[2] = max(state[2], part[c, 2])


class LayerGainWarning(UserWarning):
    """The boundary layer is too thin for the control period: dt (u/phi) m2 > 2."""


class BoundaryLayer:
    r"""The switching term's boundary layer: none, a fixed width, or sampling-aware.

    Inside the layer the switching term acts as a linear gain :math:`u/\varphi` on s, which
    speeds s up by at most :math:`(u/\varphi)\,m` (``m`` is the law's amplification bound:
    :math:`m_2` for the paper's law, :math:`\mu_2` for the passivity form). Under a hold of
    period dt that loop is well damped while :math:`dt\,(u/\varphi)\,m \le \kappa < 1` and
    unstable past 2, so ``"auto"`` takes :math:`\varphi = \max(\varphi_{\min}, u\,m\,dt/\kappa)`
    at every sample (``docs/boundary_layer.md``).

    Args:
        phi: ``None`` (discontinuous), a width > 0, or ``"auto"``.
        dt: control period [s]; needed for ``"auto"`` and for the figure.
        kappa: target figure of the auto layer, in (0, 2).
        phi_min: floor of the auto layer, > 0.

    Raises:
        InvalidGainError: a bad ``phi``, ``"auto"`` without ``dt``, or kappa/phi_min out of range.
    """

    def __init__(self, phi: float | str | None, dt: float | None, kappa: float,
                 phi_min: float) -> None:
        self.dt = None if dt is None else in_range("dt (control period)", dt, 0.0, np.inf)
        self.kappa = in_range("kappa", kappa, 0.0, 2.0)
        self.phi_min = in_range("phi_min", phi_min, 0.0, np.inf)
        if isinstance(phi, str):
            if phi != "auto":
                raise InvalidGainError(f"phi must be None, a width > 0 or 'auto', got {phi!r}")
            if self.dt is None:
                raise InvalidGainError("phi='auto' needs the control period dt")
            self.phi: float | str | None = "auto"
        elif phi is None or float(phi) == 0.0:
            self.phi = None
        else:
            self.phi = in_range("phi", phi, 0.0, np.inf)
        self.reset()

    @property
    def mode(self) -> int:
        """0 discontinuous, 1 fixed width, 2 auto: the ``mode`` of :func:`layer_width`."""
        return 0 if self.phi is None else (2 if self.phi == "auto" else 1)

    def packed(self) -> Array:
        """``[mode, phi, phi_min, kappa, dt]`` for :func:`layer_width` (nan: no phi or dt)."""
        return np.array([self.mode, self.phi if isinstance(self.phi, float) else np.nan,
                         self.phi_min, self.kappa, np.nan if self.dt is None else self.dt])

    def warn_if_thin(self, u_min: float, m: float) -> None:
        """Warn when a fixed layer is past 2 even at the smallest switching gain ``u_min``."""
        if isinstance(self.phi, float) and self.dt is not None:
            figure = self.dt * u_min / self.phi * m
            if figure > 2.0:
                warnings.warn(
                    f"boundary layer phi = {self.phi:g} is too thin for dt = {self.dt:g} s: "
                    f"dt (u/phi) m2 >= {figure:.3g} > 2 even at the smallest u, so the sampled "
                    "loop chatters; use phi='auto' or phi >= "
                    f"{self.dt * u_min * m / self.kappa:.3g}",
                    LayerGainWarning, stacklevel=3,
                )

    def diagnostics(self) -> dict[str, Any]:
        """The largest figure dt (u/phi) m seen, and the auto layer's range."""
        out: dict[str, Any] = {}
        phi_lo, phi_hi, max_gain = (float(x) for x in self.state)
        if self.phi is not None and self.dt is not None:
            out["max_layer_gain"] = max_gain
            out["layer_gain_stable"] = max_gain < 2.0
        if self.phi == "auto" and np.isfinite(phi_lo):
            out["phi_min_used"], out["phi_max_used"] = phi_lo, phi_hi
        return out

    def reset(self) -> None:
        """Forget the figures of a previous run."""
        #: [min, max] of the auto layer's phi and the largest dt (u/phi) m, which the kernels
        #: update in place at every sample (:func:`layer_width`)
        self.state = np.array([np.inf, 0.0, 0.0])


class Controller(ABC):
    """Base of every control law.

    Subclasses set :attr:`name`, validate their gains in ``__init__`` (raising
    :class:`~fixedtime_robot.exceptions.InvalidGainError`), store them with
    :meth:`_record`, and implement :meth:`compute_torque`.

    Args:
        nominal: the nominal model the law knows (never the true plant).

    Attributes:
        name: registry name.
        nominal: the nominal :class:`~fixedtime_robot.dynamics.Dynamics`.
        n: number of joints.
        s: the sliding variable of the last call, ``(n,)`` or ``(B, n)``.
    """

    name: ClassVar[str] = "controller"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        impl = cls.__dict__.get("compute_torque")
        if impl is not None and not getattr(impl, "__isabstractmethod__", False):
            # wrong shapes: InvalidArgumentError instead of numpy's or Pinocchio's error
            cls.compute_torque = shape_errors(f"{cls.__name__}.compute_torque", 2)(impl)
            if "torque_into" not in cls.__dict__:  # a redefined law: the generic hot path
                cls.torque_into = Controller.torque_into

    def __init__(self, nominal: Dynamics) -> None:
        self.nominal = nominal
        self.n = nominal.n
        self.s: Array = np.zeros(self.n)
        self._params: dict[str, Any] = {}

    @abstractmethod
    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The torque request.

        Args:
            t: time [s].
            q: measured positions, ``(n,)`` or ``(B, n)``.
            v: measured velocities, same shape.
            ref: desired motion, arrays broadcastable to ``q``.

        Returns:
            Torque [N m], same shape as ``q``; not saturated.
        """

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    **gains: Any) -> Controller:
        """Build the law from a :class:`~fixedtime_robot.bounds.Bounds` object.

        Each law reads the quantities it needs; this default (laws without model bounds, e.g.
        computed torque) ignores the bounds and the control period.

        Args:
            nominal: the nominal model.
            bounds: the model bounds.
            dt: control period [s].
            **gains: the law's gains; they override what the bounds give.

        Returns:
            The controller.
        """
        return cls(nominal, **gains)

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        """The hot path of :func:`~fixedtime_robot.simulator.simulate`: :meth:`compute_torque`
        for one arm, written into ``tau_cmd`` and ``s`` ``(n,)``.

        The laws with a kernel override it to call the kernel straight on these rows (no
        :class:`Reference`, no validation: the simulator passes well-formed float rows).
        """
        tau_cmd[:] = self.compute_torque(t, q, v, Reference(rq, rv, ra))
        s[:] = self.s

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        """The batched hot path of :func:`~fixedtime_robot.batch.simulate_batch`:
        :meth:`compute_torque` on ``(B, n)`` rows, written into ``tau_cmd`` and ``s``.

        ``q, v, tau_cmd, s`` are C-contiguous; the reference rows may be read-only broadcast
        views. The laws with kernels override it (their batched :meth:`compute_torque` calls it
        too); ``threads`` is for their Pinocchio calls and parallel kernels. This default calls
        :meth:`compute_torque`.
        """
        tau_cmd[:] = self.compute_torque(t, q, v, Reference(rq, rv, ra))
        s[:] = self.s

    def keep_rows(self, rows: NDArray[np.intp]) -> None:
        """A batch dropped its other rows: keep the run-time state of ``rows`` only, in that
        order (a law with per-row state overrides it; the default has none)."""
        return None

    def rows(self, q: Array, v: Array, ref: Reference) -> tuple[Array, ...]:
        """``q, v`` and the reference as C-contiguous float arrays of ``q``'s shape (a kernel's
        arguments), checked: a kernel does not check its bounds.

        Raises:
            ValueError: shapes that are not one ``(n,)`` or ``(B, n)``.
        """
        q = np.ascontiguousarray(q, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        shape = q.shape
        if q.ndim not in (1, 2) or shape[-1] != self.n or v.shape != shape:
            raise ValueError(f"q {q.shape} and v {v.shape} must be (n,) or (B, n), n = {self.n}")
        out = [q, v]
        for x in (ref.q, ref.v, ref.a):
            x = np.ascontiguousarray(x, dtype=float)
            if x.shape != shape:  # broadcast_to costs ~2 us: only when the shapes differ
                x = np.ascontiguousarray(np.broadcast_to(x, shape))
            out.append(x)
        return tuple(out)

    def rnea(self, q: Array, v: Array, a: Array) -> Array:
        """The nominal RNEA on one arm ``(n,)`` on its own Pinocchio data, or the batched one."""
        nom = self.nominal
        if q.ndim == 1 and nom._identity:
            return pin.rnea(nom.model, nom.data, q, v, a)
        return nom.inverse_dynamics(q, v, a)

    @staticmethod
    def errors(q: Array, v: Array, ref: Reference) -> tuple[Array, Array]:
        r"""Tracking errors :math:`e = q - q_d` and :math:`\dot e = \dot q - \dot q_d`."""
        return q - ref.q, v - ref.v

    def _set_surface(self, *, K1: Any, K2: Any, alpha: float, beta: float, r: float,
                     delta: float, k: float) -> None:
        r"""Validate and store the gains of the surface (20) and the reaching terms that both
        fixed-time laws share: ``K1, K2`` positive diagonal, :math:`0 < \alpha < 1`,
        :math:`\beta > 1`, :math:`r > 1`, :math:`0 < \delta \le 1`, :math:`k > 0`.

        Raises:
            InvalidGainError: a gain out of its range.
        """
        self.K1 = positive_diagonal("K1", K1, self.n)
        self.K2 = positive_diagonal("K2", K2, self.n)
        self.alpha = in_range("alpha", alpha, 0.0, 1.0)
        self.beta = in_range("beta", beta, 1.0, np.inf)
        self.r = in_range("r", r, 1.0, np.inf)
        self.delta = in_range("delta", delta, 0.0, 1.0, hi_open=False)
        self.k = in_range("k", k, 0.0, np.inf)

    def _set_layer(self, phi: float | str | None, dt: float | None, kappa: float,
                   phi_min: float) -> None:
        """Build the :class:`BoundaryLayer` and mirror its settings as attributes.

        Raises:
            InvalidGainError: see :class:`BoundaryLayer`.
        """
        self.layer = BoundaryLayer(phi, dt, kappa, phi_min)
        self.phi, self.dt = self.layer.phi, self.layer.dt
        self.kappa, self.phi_min = self.layer.kappa, self.layer.phi_min

    def _record(self, **params: Any) -> None:
        self._params = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in params.items()}

    @property
    def params(self) -> dict[str, Any]:
        """The gains as given to the constructor, JSON-ready."""
        return dict(self._params)

    @property
    def continuous(self) -> bool:
        """True for a boundary-layer (chattering-free) form."""
        return self._params.get("phi") not in (None, 0, 0.0)

    def diagnostics(self) -> dict[str, Any]:
        """Run-time figures the law kept (e.g. the largest sampled-data layer gain)."""
        return {}

    def reset(self) -> None:
        """Clear run-time state before a new run."""
        self.s = np.zeros(self.n)


class NominalInertiaSMC(Controller):
    r"""Shared part of the baselines that use the nominal inertia :math:`M_0(q)`.

    Their robust term (69) is

    .. math:: u_1 = -\big(b_0 + b_1\|q\| + b_2\|\dot q\|^2 + k_1/\|M_0^{-1}(q)\|\big)
              \frac{s}{\|s\| (+\varphi)},

    with :math:`1/\|M_0^{-1}(q)\|_2 = \lambda_{\min}(M_0(q))`, and b0, b1, b2 bounding the
    classic lumped uncertainty :math:`\|\Delta M\ddot q + \Delta C\dot q + \Delta g + d\|`.

    Args:
        nominal: nominal model.
        k1: gain > 0 [rad/s^2] on the reaching term.
        b0: bound constant [N m], >= 0.
        b1: bound coefficient on :math:`\|q\|`, >= 0.
        b2: bound coefficient on :math:`\|\dot q\|^2`, >= 0.
        phi: boundary layer > 0, or None for the discontinuous law.
    """

    def __init__(self, nominal: Dynamics, *, k1: float, b0: float, b1: float, b2: float,
                 phi: float | None) -> None:
        super().__init__(nominal)
        self.k1 = in_range("k1", k1, 0.0, np.inf)
        self.b0 = in_range("b0", b0, 0.0, np.inf, lo_open=False)
        self.b1 = in_range("b1", b1, 0.0, np.inf, lo_open=False)
        self.b2 = in_range("b2", b2, 0.0, np.inf, lo_open=False)
        self.phi = None if phi in (None, 0, 0.0) else in_range("phi", phi, 0.0, np.inf)

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    **gains: Any) -> Controller:
        """The baselines take b0, b1, b2 of (69) from ``bounds``; ``gains`` override them."""
        return cls(nominal, **{"b0": bounds.baseline_b0, "b1": bounds.baseline_b1,
                               "b2": bounds.baseline_b2, **gains})

    #: the law's surface kernel on one arm: ``(q, v, rq, rv, ra, G, s_out, a_out)`` writes s
    #: and the acceleration a of :math:`\tau_0 + u_0 = \mathrm{rnea}(q, \dot q, a)`
    surface_row: ClassVar[Kernel]
    #: the same on ``(B, n)`` rows
    surface_rows: ClassVar[Kernel]

    def _gains(self) -> Array:
        """The ``G`` argument of :attr:`surface_row` (the law's diagonals, ``(k, n)``)."""
        raise NotImplementedError

    def _packed(self) -> tuple[Array, Array]:
        if not hasattr(self, "_G"):
            self._G = np.ascontiguousarray(self._gains())
            self._P = np.array([self.b0, self.b1, self.b2, self.k1, self.phi or 0.0])
        return self._G, self._P

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        r"""The torque :math:`\mathrm{rnea}(q, \dot q, a) + u_1` (69). See
        :class:`Controller`."""
        q, v, rq, rv, ra = self.rows(q, v, ref)
        s, a = np.empty_like(q), np.empty_like(q)
        if q.ndim == 1:
            self.torque_into(t, q, v, rq, rv, ra, a, s)
            return a
        self.torque_rows(t, q, v, rq, rv, ra, a, s, self.nominal._threads(q.shape[0]))
        return a

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        G, P = self._packed()
        a = np.empty_like(tau_cmd)
        self.surface_rows.variant(threads)(q, v, rq, rv, ra, G, s, a)
        nom = self.nominal
        if nom._identity:
            nom.rnea_rows(q, v, a, tau_cmd, threads)
        else:
            tau_cmd[:] = nom.inverse_dynamics(q, v, a)
        robust_rows.variant(threads)(q, v, s, nom.mass_matrix(q), P, tau_cmd)
        self.s = s

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        G, P = self._packed()
        self.surface_row(q, v, rq, rv, ra, G, s, tau_cmd)  # tau_cmd holds a for now
        tau_cmd[:] = self.rnea(q, v, tau_cmd)
        nom = self.nominal
        M = pin.crba(nom.model, nom.data, q) if nom._identity else nom.mass_matrix(q)
        robust_row(q, v, s, M, P, tau_cmd)
        self.s = s

    def robust_term(self, q: Array, v: Array, s: Array) -> Array:
        """The switching torque :math:`u_1` of (69) [N m], shape of ``s``."""
        q, v, s = (np.ascontiguousarray(x, dtype=float) for x in (q, v, s))
        out = np.zeros(s.shape)
        P = self._packed()[1]
        if q.ndim == 1:
            robust_row(q, v, s, self.nominal.mass_matrix(q), P, out)
        else:
            robust_rows(q, v, s, self.nominal.mass_matrix(q), P, out)
        return out


@kernel
def robust_row(q: Array, v: Array, s: Array, M: Array, P: Array, tau: Array) -> None:
    r"""Adds the switching torque :math:`u_1` of (69) to ``tau`` (one arm, ``(n,)``).

    :math:`\lambda_{\min}(M_0(q))` comes from ``M``'s upper triangle (CRBA's).
    ``P = [b0, b1, b2, k1, phi]`` (phi 0: the discontinuous law, 0 at s = 0).
    """
    n = q.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            A[i, j] = M[i, j]
            A[j, i] = M[i, j]
    lam_min = np.linalg.eigvalsh(A)[0]
    q_sq = 0.0
    v_sq = 0.0
    s_sq = 0.0
    for i in range(n):
        q_sq += q[i] * q[i]
        v_sq += v[i] * v[i]
        s_sq += s[i] * s[i]
    gain = P[0] + P[1] * math.sqrt(q_sq) + P[2] * v_sq + P[3] * lam_min
    den = math.sqrt(s_sq) + P[4]
    if den > 0.0:
        for i in range(n):
            tau[i] += -gain * (s[i] / den)


@kernel
def robust_rows(q: Array, v: Array, s: Array, M: Array, P: Array, tau: Array) -> None:
    """:func:`robust_row` on each row of ``(B, n)`` arrays; ``M`` ``(B, n, n)``."""
    for b in prange(q.shape[0]):
        robust_row(q[b], v[b], s[b], M[b], P, tau[b])
