r"""The controller interface and the logic every sliding-mode law shares.

A controller maps the measured state and the desired motion to a torque request:
``compute_torque(t, q, v, ref) -> tau`` with ``q, v`` of shape ``(n,)`` (one arm) or ``(B, n)``
(a batch of arms in lockstep). It never saturates: the simulator applies the torque limits.
After each call, :attr:`Controller.s` holds the sliding variable it used, same shape as ``q``.
"""

from __future__ import annotations

import inspect
import warnings
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..model.dynamics import Dynamics, shape_errors
from ..trajectories import Reference
from ..validation import in_range, positive_diagonal
from .layer import BoundaryLayer

#: the longest time step [s] a law with state in time (an integrator, an adaptation)
#: integrates: a longer one, or one backwards, is a jump of the caller's clock (a paused loop,
#: a new run without :meth:`Controller.reset`) and is not integrated, with a warning
MAX_STEP = 0.1

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["Controller", "Array"]

Array = NDArray[np.float64]


class Controller(ABC):
    """Base of every control law.

    Subclasses set :attr:`name`, validate their gains in ``__init__`` (raising
    :class:`~fixedtime_robot.exceptions.InvalidGainError`), store them with
    :meth:`_record`, and implement :meth:`compute_torque`.

    Args:
        nominal: the nominal model the law knows (never the true plant).

    Attributes:
        name: registry name.
        nominal: the nominal :class:`~fixedtime_robot.model.dynamics.Dynamics`.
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
        """The hot path of :func:`~fixedtime_robot.sim.simulator.simulate`: :meth:`compute_torque`
        for one arm, written into ``tau_cmd`` and ``s`` ``(n,)``.

        The laws with a kernel override it to call the kernel straight on these rows (no
        :class:`Reference`, no validation: the simulator passes well-formed float rows).
        """
        tau_cmd[:] = self.compute_torque(t, q, v, Reference(rq, rv, ra))
        s[:] = self.s

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        """The batched hot path of :func:`~fixedtime_robot.sim.batch.simulate_batch`:
        :meth:`compute_torque` on ``(B, n)`` rows, written into ``tau_cmd`` and ``s``.

        ``q, v, tau_cmd, s`` are C-contiguous; the reference rows may be read-only broadcast
        views. The laws with kernels override it (their batched :meth:`compute_torque` calls it
        too); ``threads`` is for their Pinocchio calls and parallel kernels. This default calls
        :meth:`compute_torque`.
        """
        tau_cmd[:] = self.compute_torque(t, q, v, Reference(rq, rv, ra))
        s[:] = self.s

    @classmethod
    def gain_parameters(cls) -> list[inspect.Parameter]:
        """The keywords the constructor takes (besides the model), in order; a constructor
        that passes ``**gains`` on to its base's adds the base's (the registry's name check
        and the ``--gain`` help read these)."""
        out: list[inspect.Parameter] = []
        for klass in cls.__mro__:
            init = klass.__dict__.get("__init__")
            if init is None:
                continue
            onward = False
            for p in inspect.signature(init).parameters.values():
                if p.kind is p.VAR_KEYWORD:
                    onward = True
                elif p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name not in (
                        "self", "nominal") and p.name not in {q.name for q in out}:
                    out.append(p)
            if not onward:
                break
        return out

    def set_torque_limits(self, tau_max: ArrayLike) -> None:
        """The limits [N m] ``(n,)`` the plant applies to this law's torque (inf: none). The
        simulators and :class:`~fixedtime_robot.sim.loop.LoopController` call it before a run;
        a law that allocates its torque under them (``fixed-tsmc-metric``) keeps them, and
        this default ignores them: saturation lives in the simulator."""
        return None

    def set_offset(self, offset: Array | None) -> None:
        """The torque [N m] (this law's output's shape) a wrapper adds after this law in the
        next call, or None for none. A law that allocates its torque under the limits
        (``fixed-tsmc-metric``) keeps the sum inside its box; this default ignores it."""
        return None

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


    def kernel_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """:meth:`compute_torque` of a law with kernels: the checked :meth:`rows`, then
        :meth:`torque_into` for one arm or :meth:`torque_rows` for ``(B, n)`` rows.

        Returns:
            Torque [N m], ``q``'s shape; :attr:`s` is set by the kernels.
        """
        q, v, rq, rv, ra = self.rows(q, v, ref)
        tau, s = np.empty_like(q), np.empty_like(q)
        if q.ndim == 1:
            self.torque_into(t, q, v, rq, rv, ra, tau, s)
        else:
            self.torque_rows(t, q, v, rq, rv, ra, tau, s, self.nominal._threads(q.shape[0]))
        return tau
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

    def _elapsed(self, t: float) -> float:
        """The time [s] since the previous call of a run, and ``t`` kept as that call's time:
        0 on the first call (``self._t`` None, as a law with state that advances in time sets
        it in :meth:`reset` or when its state restarts), when ``t`` did not advance, and over a
        jump of the clock (backwards, or more than :data:`MAX_STEP`: warned, not integrated)."""
        last, self._t = self._t, float(t)
        if last is None:
            return 0.0
        step = float(t) - last
        if 0.0 <= step <= MAX_STEP:
            return step
        warnings.warn(f"{type(self).__name__}: the time jumped from {last:g} s to {float(t):g} s "
                      f"({'backwards' if step < 0 else f'more than {MAX_STEP:g} s'}); the "
                      "law's state was held over it, not integrated (call reset() before a new "
                      "run)", RuntimeWarning, stacklevel=4)
        return 0.0

    def reset(self) -> None:
        """Clear run-time state before a new run."""
        self.s = np.zeros(self.n)


