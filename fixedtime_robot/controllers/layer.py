r"""The switching term's boundary layer: none, a fixed width, or sampling-aware.

Inside the layer the switching term of (60) acts as a linear gain :math:`u/\varphi` on s. Under a
hold of period dt that loop is well damped while :math:`dt\,(u/\varphi)\,m \le \kappa < 1` and
unstable past 2, so the sampling-aware layer takes :math:`\varphi = \max(\varphi_{\min},
u\,m\,dt/\kappa)` (SPEC's sampled-data note, ``docs/boundary_layer.md``). The kernels here are
shared by every law with a layer.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidGainError
from ..jit import kernel
from ..validation import in_range

__all__ = ["unit_direction", "layer_width", "zero_rows", "merge_layer_state", "BoundaryLayer",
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
        self._P = np.full(5, np.nan)  # the live packed form (packed())
        self.dt = None if dt is None else in_range("dt (control period)", dt, 0.0, np.inf)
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
        self.kappa = kappa
        self.phi_min = phi_min
        self.reset()

    @property
    def kappa(self) -> float:
        """Target figure of the auto layer, in (0, 2); setting it updates :meth:`packed`."""
        return self._kappa

    @kappa.setter
    def kappa(self, value: float) -> None:
        self._kappa = in_range("kappa", value, 0.0, 2.0)
        self._P[3] = self._kappa

    @property
    def phi_min(self) -> float:
        """Floor of the auto layer, > 0; setting it updates :meth:`packed`."""
        return self._phi_min

    @phi_min.setter
    def phi_min(self, value: float) -> None:
        self._phi_min = in_range("phi_min", value, 0.0, np.inf)
        self._P[2] = self._phi_min

    @property
    def mode(self) -> int:
        """0 discontinuous, 1 fixed width, 2 auto: the ``mode`` of :func:`layer_width`."""
        return 0 if self.phi is None else (2 if self.phi == "auto" else 1)

    def packed(self) -> Array:
        """``[mode, phi, phi_min, kappa, dt]`` for :func:`layer_width` (nan: no phi or dt).

        The same array on every call, updated in place when :attr:`kappa` or :attr:`phi_min`
        change (e.g. by :func:`~fixedtime_robot.sim.noise.sensing_layer` after the law was
        built), so a law that keeps it for its kernels always passes the current layer.
        """
        self._P[0] = self.mode
        self._P[1] = self.phi if isinstance(self.phi, float) else np.nan
        self._P[4] = np.nan if self.dt is None else self.dt
        return self._P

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
