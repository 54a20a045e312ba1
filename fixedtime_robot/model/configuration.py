r"""Pinocchio's configuration and this package's joint angles, either accepted.

The package works in generalized coordinates, ``q`` of shape ``(n,)`` with ``n = model.nv``:
a continuous joint's angle :math:`\theta` (unwrapped), other joints' positions as they are.
Pinocchio's own configuration has ``nq`` entries: a continuous joint (``JointModelRUBX`` ...)
holds the pair :math:`(\cos\theta, \sin\theta)`. On an arm with continuous joints the two have
different sizes (kinova: nq = 9, nv = 6), so :func:`to_angles` tells them apart by their length
and says which it got; where nq = nv they are the same thing.

A continuous joint's angle read from its pair is only known up to :math:`2\pi`. It is taken on
the branch nearest to a given angle (``near``): the desired angle for a measured position, so
the tracking error of a continuous joint is Pinocchio's ``difference``, in
:math:`(-\pi, \pi]`; the reference's start for an initial position; the previous sample along
a path (a reference), so that the path is continuous.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError

__all__ = ["Angles", "to_angles", "configuration", "continuous_joints", "unwrap_path",
           "ANGLES", "PINOCCHIO"]

Array = NDArray[np.float64]

#: what :func:`to_angles` got: joint angles ``(n,)``
ANGLES = "angles"
#: what :func:`to_angles` got: Pinocchio's configuration ``(nq,)``
PINOCCHIO = "pinocchio"
_UNIT_TOL = 1e-6  # |cos^2 + sin^2 - 1| allowed in a given pair


class Angles(NamedTuple):
    """Joint angles read from either form.

    Attributes:
        q: the angles ``(n,)`` (or ``(K, n)``).
        form: :data:`ANGLES` or :data:`PINOCCHIO`.
        text: what was read, for a message (e.g. ``"Pinocchio's configuration (nq = 9, cos/sin
            pairs for j1, j4, j6)"``).
    """

    q: Array
    form: str
    text: str


def continuous_joints(model: pin.Model) -> list[tuple[str, int, int]]:
    """The continuous joints: ``(name, idx_q, idx_v)`` of each joint with nq = 2, nv = 1."""
    return [(str(model.names[j]), model.joints[j].idx_q, model.joints[j].idx_v)
            for j in range(1, model.njoints)
            if model.joints[j].nq == 2 and model.joints[j].nv == 1]


def configuration(model: pin.Model, q: ArrayLike) -> Array:
    r"""Pinocchio's configuration ``(nq,)`` (or ``(K, nq)``) of joint angles ``(n,)``: each
    continuous joint's :math:`\theta` becomes :math:`(\cos\theta, \sin\theta)`.

    Args:
        model: the model.
        q: joint angles ``(n,)`` or ``(K, n)``.

    Returns:
        A new array.
    """
    q = np.asarray(q, dtype=float)
    out = np.empty(q.shape[:-1] + (model.nq,))
    cont = {iq: iv for _, iq, iv in continuous_joints(model)}
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.idx_q in cont:
            out[..., jm.idx_q] = np.cos(q[..., jm.idx_v])
            out[..., jm.idx_q + 1] = np.sin(q[..., jm.idx_v])
        else:
            out[..., jm.idx_q:jm.idx_q + jm.nq] = q[..., jm.idx_v:jm.idx_v + jm.nv]
    return out


def to_angles(model: pin.Model, q: ArrayLike, *, near: ArrayLike | None = None,
              what: str = "q") -> Angles:
    r"""Joint angles from joint angles ``(n,)`` or from Pinocchio's configuration ``(nq,)``.

    A continuous joint's pair :math:`(c, s)` gives :math:`\theta = \operatorname{atan2}(s, c)`
    on the branch nearest ``near`` (else in :math:`(-\pi, \pi]`). Given angles are returned as
    they are (their branch is the caller's).

    Args:
        model: the model.
        q: ``(n,)`` angles or ``(nq,)`` configuration; ``(K, n)`` / ``(K, nq)`` rows too.
        near: angles ``(n,)`` (or ``(K, n)``) whose branch continuous joints take, or None.
        what: the argument's name, for messages.

    Returns:
        The :class:`Angles`.

    Raises:
        InvalidArgumentError: neither size, not finite, or a (cos, sin) pair off the unit
            circle.
    """
    try:
        x = np.array(q, dtype=float)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"{what} must be numbers, got {q!r}") from None
    n, nq = model.nv, model.nq
    cont = continuous_joints(model)
    if x.ndim not in (1, 2) or x.shape[-1] not in (n, nq):
        sizes = f"n = {n} joint angles" + (
            f" or Pinocchio's nq = {nq} configuration (cos, sin for the continuous joints "
            f"{', '.join(c[0] for c in cont)})" if nq != n else "")
        raise InvalidArgumentError(f"{what} must have {sizes}, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InvalidArgumentError(f"{what} must be finite, got {x.tolist()}")
    if nq == n:
        angles, form, text = x, ANGLES, f"joint angles (n = nq = {n})"
    elif x.shape[-1] == n:
        angles, form, text = x.copy(), ANGLES, f"joint angles (n = {n}; Pinocchio's nq = {nq})"
    else:
        angles = np.empty(x.shape[:-1] + (n,))
        for j in range(1, model.njoints):
            jm = model.joints[j]
            if jm.nq == jm.nv:
                angles[..., jm.idx_v:jm.idx_v + jm.nv] = x[..., jm.idx_q:jm.idx_q + jm.nq]
        for name, iq, iv in cont:
            c, s = x[..., iq], x[..., iq + 1]
            off = np.abs(c * c + s * s - 1.0)
            if np.any(off > _UNIT_TOL):
                raise InvalidArgumentError(
                    f"{what}: the (cos, sin) pair of continuous joint {name} (entries {iq}, "
                    f"{iq + 1} of Pinocchio's configuration) is off the unit circle (cos^2 + "
                    f"sin^2 = {float(np.max(c * c + s * s)):.6g}); give a normalised "
                    "configuration (pinocchio.normalize) or the n joint angles")
            angles[..., iv] = np.arctan2(s, c)
        form = PINOCCHIO
        text = (f"Pinocchio's configuration (nq = {nq}, cos/sin pairs for the continuous "
                f"joints {', '.join(c[0] for c in cont)}; read as n = {n} angles)")
    if near is not None and form == PINOCCHIO:
        ref = np.broadcast_to(np.asarray(near, dtype=float), angles.shape)
        for _, _, iv in cont:
            turns = np.round((angles[..., iv] - ref[..., iv]) / (2 * np.pi))
            angles[..., iv] = angles[..., iv] - 2 * np.pi * turns
    return Angles(angles, form, text)


def unwrap_path(model: pin.Model, q: ArrayLike, what: str = "the reference") -> Angles:
    """Angles along a path of configurations ``(K, n)`` or ``(K, nq)``: each continuous
    joint's angle continuous from one row to the next (``numpy.unwrap``), starting in
    :math:`(-\\pi, \\pi]`.

    Args:
        model: the model.
        q: the path's positions, one row per point.
        what: its name, for messages.

    Returns:
        The :class:`Angles`, ``(K, n)``.
    """
    read = to_angles(model, q, what=what)
    if read.form != PINOCCHIO:
        return read
    angles = read.q.copy()
    for _, _, iv in continuous_joints(model):
        angles[:, iv] = np.unwrap(angles[:, iv])
    return Angles(angles, read.form, read.text)
