r"""The controller interface and the logic every sliding-mode law shares.

A controller maps the measured state and the desired motion to a torque request:
``compute_torque(t, q, v, ref) -> tau`` with ``q, v`` of shape ``(n,)`` (one arm) or ``(B, n)``
(a batch of arms in lockstep). It never saturates: the simulator applies the torque limits.
After each call, :attr:`Controller.s` holds the sliding variable it used, same shape as ``q``.
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..dynamics import Dynamics, shape_errors
from ..exceptions import InvalidGainError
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

    def width(self, u: Array, m: float) -> float | Array:
        """The layer for switching gains ``u`` ``(..., 1)``; 0 for the discontinuous law."""
        if self.phi is None:
            return 0.0
        u_min, u_max = float(u.min()), float(u.max())
        if self.phi == "auto":
            phi: float | Array = np.maximum(self.phi_min, u * m * self.dt / self.kappa)
            # phi grows with u: its extremes are at u's
            lo, hi = (max(self.phi_min, x * m * self.dt / self.kappa) for x in (u_min, u_max))
            self._phi_used = (min(self._phi_used[0], lo), max(self._phi_used[1], hi))
            # dt (u/phi) m grows with u (u m dt / phi_min, then kappa): largest at u_max
            self._max_gain = max(self._max_gain, self.dt * u_max / hi * m)
        else:
            phi = self.phi
            if self.dt is not None:
                self._max_gain = max(self._max_gain, self.dt * u_max / phi * m)
        return phi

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
        if self.phi is not None and self.dt is not None:
            out["max_layer_gain"] = self._max_gain
            out["layer_gain_stable"] = self._max_gain < 2.0
        if self.phi == "auto" and np.isfinite(self._phi_used[0]):
            out["phi_min_used"], out["phi_max_used"] = self._phi_used
        return out

    def reset(self) -> None:
        """Forget the figures of a previous run."""
        self._max_gain = 0.0
        self._phi_used = (np.inf, 0.0)  # (min, max) of the auto layer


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

    @staticmethod
    def errors(q: Array, v: Array, ref: Reference) -> tuple[Array, Array]:
        r"""Tracking errors :math:`e = q - q_d` and :math:`\dot e = \dot q - \dot q_d`."""
        return q - ref.q, v - ref.v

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

    def robust_term(self, q: Array, v: Array, s: Array) -> Array:
        """The switching torque :math:`u_1` of (69) [N m], shape of ``s``."""
        lam_min = np.linalg.eigvalsh(self.nominal.mass_matrix(q))[..., :1]  # (..., 1)
        gain = (self.b0 + self.b1 * np.linalg.norm(q, axis=-1, keepdims=True)
                + self.b2 * np.sum(v * v, axis=-1, keepdims=True) + self.k1 * lam_min)
        norm = np.linalg.norm(s, axis=-1, keepdims=True)
        return -gain * unit_direction(s, norm, self.phi or 0.0)
