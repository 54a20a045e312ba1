r"""The controller's own low-pass on the measured velocity, before the law.

A bench's velocity (an encoder's filtered difference) errs by up to :math:`a\Delta/dt`
(:func:`~fixedtime_robot.sim.noise.velocity_noise_bound`): at 1 kHz and :math:`10^4` counts
0.3 rad/s, which the switching term's layer gain turns into torque. Servo drives let the
controller filter it further; so does this wrapper, per joint and sample:

.. math:: \hat v_k = \hat v_{k-1} + a\,(v_k - \hat v_{k-1}), \qquad a = 1 - e^{-2\pi f_c dt}

per joint (a joint may be left unfiltered: :math:`a = 1`)

from :math:`\hat v_0 = v_0` (no start-up transient), and the law gets :math:`\hat v_k`. Its
lag :math:`1/(2\pi f_c)` acts like a delay on the layer's loop; a design for a realism profile
chooses :math:`f_c` and verifies the loop under the profile with it
(:mod:`~fixedtime_robot.design.profile`). The filter's state is per trajectory: a batch that
drops rows keeps the state of the rows it keeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import InvalidArgumentError
from ..trajectories import Reference
from .base import Array, Controller
from .wrapped import WrappedLaw

__all__ = ["VelocityFilter", "lowpass_coefficient", "per_joint_cutoffs"]


def lowpass_coefficient(cutoff: Any, dt: float) -> Any:
    r"""The coefficient :math:`a = 1 - e^{-2\pi f_c dt}` of a first-order low-pass stepped at
    ``dt`` [s], per entry of ``cutoff`` [Hz] (a number or an array; None or nan: no filter,
    :math:`a = 1`; inf: :math:`a = 1`), an array of ``cutoff``'s shape."""
    fc = np.asarray(np.nan if cutoff is None else cutoff, dtype=float)
    return np.where(np.isnan(fc), 1.0, 1.0 - np.exp(-2.0 * np.pi * np.where(np.isnan(fc), 0.0,
                                                                            fc) * dt))


def per_joint_cutoffs(cutoff: Any, n: int) -> tuple[Array, bool]:
    """Cut-offs [Hz] per joint ``(n,)`` from one value or ``n`` (None for an unfiltered joint:
    nan), and whether every given one is a finite number > 0.

    Raises:
        TypeError, ValueError: neither one value nor ``n``, or an entry that is no number.
    """
    raw = np.broadcast_to(np.asarray(cutoff, dtype=object), (n,))
    fc = np.array([np.nan if x is None else float(x) for x in raw])
    return fc, not np.any(~np.isnan(fc) & ~(np.isfinite(fc) & (fc > 0)))


class VelocityFilter(WrappedLaw):
    r"""A law fed the low-passed velocity :math:`\hat v` (module docstring).

    Args:
        law: the law.
        cutoff: :math:`f_c` [Hz] > 0, one for every joint or one per joint (None for a joint
            the filter passes unchanged: :math:`a_i = 1`).
        dt: the control period [s] the filter is stepped at (one call per sample), > 0.

    Raises:
        InvalidArgumentError: a cutoff or period that is not a finite number > 0.
    """

    key = "velocity_filter"

    def __init__(self, law: Controller, cutoff: float, dt: float) -> None:
        super().__init__(law)
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise InvalidArgumentError(f"velocity filter: dt must be a finite number > 0, got "
                                       f"{dt!r}")
        try:
            fc, valid = per_joint_cutoffs(cutoff, self.n)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"velocity filter: cutoff must be one number or {self.n} "
                                       f"(None for an unfiltered joint) [Hz], got {cutoff!r}"
                                       ) from None
        if not valid:
            raise InvalidArgumentError(f"velocity filter: a cutoff must be a finite number > 0 "
                                       f"[Hz] (or None), got {cutoff!r}")
        self.cutoff = fc                                    # (n,) [Hz], nan: unfiltered
        self.filter_dt = float(dt)
        self.a = lowpass_coefficient(fc, self.filter_dt)  # (n,)
        self._v_hat: Array | None = None  # (n,) or (B, n); None before the first call

    def filtered(self, v: Array) -> Array:
        r""":math:`\hat v_k` from the measured ``v`` ``(n,)`` or ``(B, n)`` (a new array; the
        state advances one sample)."""
        v = np.asarray(v, dtype=float)
        if self._v_hat is None or self._v_hat.shape != v.shape:
            self._v_hat = v.copy()
        else:
            self._v_hat = self._v_hat + self.a * (v - self._v_hat)
        return self._v_hat.copy()

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The law's torque at the filtered velocity."""
        return self.law.compute_torque(t, q, self.filtered(v), ref)

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        """The law's hot path at the filtered velocity ``(n,)``."""
        self.law.torque_into(t, q, self.filtered(v), rq, rv, ra, tau_cmd, s)

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        """The law's batched hot path at the filtered velocity ``(B, n)``."""
        self.law.torque_rows(t, q, np.ascontiguousarray(self.filtered(v)), rq, rv, ra, tau_cmd,
                             s, threads)

    def keep_rows(self, rows: Any) -> None:
        """The law's, and the filter's state of ``rows``."""
        self.law.keep_rows(rows)
        if self._v_hat is not None and self._v_hat.ndim == 2:
            self._v_hat = self._v_hat[rows]

    def reset(self) -> None:
        """The law's, and the filter's state."""
        self.law.reset()
        self._v_hat = None

    def describe(self) -> dict[str, Any]:
        """The filter, JSON-ready."""
        return {"cutoff": [None if np.isnan(x) else float(x) for x in self.cutoff],
                "dt": self.filter_dt}
