r"""A payload carried at a frame: a point mass added to a copy of the plant's model, and the range
of payloads the bounds and a design cover.

A point mass :math:`m` at a frame rigidly fixed to body :math:`b` adds :math:`m` times the
inertia of a unit point mass at the frame's origin to body :math:`b`; every term of the
dynamics is linear in the bodies' inertias, so

.. math::

    M(q; m) = M(q) + m\,M_p(q), \qquad C(q,\dot q; m)\dot q = C\dot q + m\,C_p\dot q, \qquad
    g(q; m) = g(q) + m\,g_p(q),

with :math:`M_p, C_p, g_p` the terms of a model that is that unit point mass alone
(:func:`unit_payload_model`), :math:`M_p \succeq 0`. Over a range :math:`[m_-, m_+]` the
inertia is then bracketed exactly by the two ends,
:math:`M(q; m_-) \preceq M(q; m) \preceq M(q; m_+)`.

>>> r = PayloadRange.parse("0:3")
>>> r.levels(3)
[0.0, 1.5, 3.0]
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidArgumentError
from ..files.inputs import nullable, number

__all__ = ["PayloadRange", "MAX_PAYLOAD", "PAYLOAD_SCHEMA", "payload_frame", "with_payload",
           "unit_payload_model"]

#: the largest payload accepted [kg] (a typo's guard: no arm here carries a tonne)
MAX_PAYLOAD = 1000.0

#: an ASCII decimal number: digits, an optional fraction and exponent (no sign, no nan/inf,
#: no underscores, no other scripts' digits)
_DECIMAL = re.compile(r"[0-9]+(\.[0-9]*)?([eE][+-]?[0-9]+)?|\.[0-9]+([eE][+-]?[0-9]+)?")


def _mass(value: Any, what: str) -> float:
    """A mass [kg] in [0, MAX_PAYLOAD], or a one-line InvalidArgumentError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidArgumentError(f"payload {what} must be a number in [0, {MAX_PAYLOAD:g}] "
                                   f"kg, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and 0.0 <= x <= MAX_PAYLOAD):
        raise InvalidArgumentError(f"payload {what} must be a finite number in "
                                   f"[0, {MAX_PAYLOAD:g}] kg, got {value!r}")
    return x


@dataclass(frozen=True)
class PayloadRange:
    """Every payload from ``low`` to ``high`` [kg], a point mass at ``frame``.

    Attributes:
        low: the lightest payload [kg], in ``[0, MAX_PAYLOAD]``.
        high: the heaviest [kg], ``low <= high <= MAX_PAYLOAD``.
        frame: the frame carrying it; None: the tool frame (the last frame on the last joint,
            :func:`payload_frame`).

    Raises:
        InvalidArgumentError: a mass that is not a finite number in ``[0, MAX_PAYLOAD]``,
            ``low > high``, or a frame that is not a non-empty name (one line, the value named).
    """

    low: float
    high: float
    frame: str | None = None

    def __post_init__(self) -> None:
        low, high = _mass(self.low, "low"), _mass(self.high, "high")
        if low > high:
            raise InvalidArgumentError(f"payload range {low:g}:{high:g} kg has low > high; "
                                       f"give MIN:MAX with 0 <= MIN <= MAX <= {MAX_PAYLOAD:g}")
        if self.frame is not None and (not isinstance(self.frame, str)
                                       or not self.frame.strip()):
            raise InvalidArgumentError(f"payload frame must be a frame's name, got "
                                       f"{self.frame!r}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @classmethod
    def parse(cls, text: str, frame: str | None = None) -> PayloadRange:
        """``MAX`` (= ``0:MAX``) or ``MIN:MAX`` [kg], ASCII decimal numbers.

        Args:
            text: the option's text, e.g. ``"3"``, ``"0.5:2"``.
            frame: the frame (None: the tool frame).

        Raises:
            InvalidArgumentError: anything else, in one line naming the text.
        """
        if not isinstance(text, str):
            raise InvalidArgumentError(f"--payload expects MAX or MIN:MAX [kg], got {text!r}")
        parts = text.strip().split(":")
        if len(parts) > 2 or not all(_DECIMAL.fullmatch(p.strip()) for p in parts):
            raise InvalidArgumentError(
                f"--payload expects MAX or MIN:MAX [kg] (decimal numbers in "
                f"[0, {MAX_PAYLOAD:g}]), got {text!r}")
        values = [float(p) for p in parts]
        low, high = (0.0, values[0]) if len(values) == 1 else values
        if not high <= MAX_PAYLOAD:
            raise InvalidArgumentError(f"--payload {text!r}: {high:g} kg is above the "
                                       f"{MAX_PAYLOAD:g} kg accepted; give masses in "
                                       f"[0, {MAX_PAYLOAD:g}] kg")
        return cls(low, high, frame)

    def levels(self, k: int) -> list[float]:
        """``k`` masses evenly spaced from ``low`` to ``high``, both ends included (one mass
        when ``k == 1`` or the range is a single mass).

        Raises:
            InvalidArgumentError: ``k < 1``.
        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise InvalidArgumentError(f"payload levels need k >= 1, got {k!r}")
        if k == 1 or self.low == self.high:
            return [self.high] if k == 1 else [self.low]
        return [float(x) for x in np.linspace(self.low, self.high, int(k))]

    def contains(self, mass: float, tol: float = 1e-12) -> bool:
        """Whether ``mass`` [kg] is inside the range (``tol`` for rounding)."""
        return self.low - tol <= float(mass) <= self.high + tol

    def describe(self) -> str:
        """``"0-3 kg at the tool frame"``."""
        where = "the tool frame" if self.frame is None else f"frame {self.frame!r}"
        span = f"{self.low:g}" if self.low == self.high else f"{self.low:g}-{self.high:g}"
        return f"{span} kg at {where}"

    def to_dict(self) -> dict[str, Any]:
        """``{"low", "high", "frame"}``, JSON-ready."""
        return {"low": self.low, "high": self.high, "frame": self.frame}

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> PayloadRange:
        """The range :meth:`to_dict` wrote.

        Raises:
            InvalidArgumentError: not an object of ``low``, ``high`` (and ``frame``), or bad
                values.
        """
        if not isinstance(doc, Mapping) or not {"low", "high"} <= set(doc) \
                or not set(doc) <= {"low", "high", "frame"}:
            raise InvalidArgumentError(f"a payload range is an object of low, high [kg] and "
                                       f"frame, got {doc!r}")
        return cls(doc["low"], doc["high"], doc.get("frame"))


#: The JSON Schema of :meth:`PayloadRange.to_dict` (the relation low <= high is the
#: constructor's to check).
PAYLOAD_SCHEMA = {
    "type": "object", "description": "a payload range: an object of low, high [kg] and frame",
    "required": ["low", "high"], "additionalProperties": False,
    "properties": {
        "low": number(f"a mass in [0, {MAX_PAYLOAD:g}] kg", minimum=0, maximum=MAX_PAYLOAD),
        "high": number(f"a mass in [0, {MAX_PAYLOAD:g}] kg", minimum=0, maximum=MAX_PAYLOAD),
        "frame": nullable({"type": "string", "minLength": 1, "description": "a frame's name"}),
    },
}


def payload_frame(model: pin.Model, name: str | None, what: str = "payload frame") -> int:
    """The index of the frame carrying a payload.

    Args:
        model: the plant's model.
        name: a frame's name, or None for the tool frame: the last frame on the last joint.
        what: what the frame is called in the error.

    Returns:
        The frame's index in ``model.frames``.

    Raises:
        InvalidArgumentError: a name that is not a frame of the model.
    """
    if name is not None:
        if not model.existFrame(name):
            raise InvalidArgumentError(f"{what} {name!r} is not a frame of {model.name}")
        return int(model.getFrameId(name))
    last = model.njoints - 1
    ids = [i for i, f in enumerate(model.frames) if f.parentJoint == last]
    return ids[-1]


def with_payload(model: pin.Model, mass: float, frame: str | None = None, *,
                 what: str = "payload frame") -> pin.Model:
    """A copy of ``model`` with a point mass ``mass`` [kg] at ``frame`` (the input untouched).

    Args:
        model: the plant's model.
        mass: the payload [kg], >= 0.
        frame: the frame carrying it (None: the tool frame, :func:`payload_frame`).
        what: what the frame is called in an error.

    Returns:
        The new model (an exact copy when ``mass`` is 0).

    Raises:
        InvalidArgumentError: a mass outside ``[0, MAX_PAYLOAD]`` or an unknown frame.
    """
    m = _mass(mass, "mass")
    out = pin.Model(model)
    if m == 0.0:
        return out
    f = out.frames[payload_frame(out, frame, what)]
    point = pin.Inertia(m, np.zeros(3), np.zeros((3, 3)))
    out.inertias[f.parentJoint] = out.inertias[f.parentJoint] + f.placement.act(point)
    return out


def unit_payload_model(model: pin.Model, frame: str | None = None) -> pin.Model:
    """The model of a 1 kg point mass at ``frame`` alone: every body's inertia zero but the
    point's, no rotor inertia; its M, C q̇ and g are the :math:`M_p, C_p\\dot q, g_p` of the
    module docstring, so a payload ``m`` adds ``m`` times them.

    Raises:
        InvalidArgumentError: an unknown frame.
    """
    out = pin.Model(model)
    fid = payload_frame(out, frame)
    for j in range(1, out.njoints):
        out.inertias[j] = pin.Inertia.Zero()
    out.armature = np.zeros(out.nv)
    f = out.frames[fid]
    out.inertias[f.parentJoint] = f.placement.act(pin.Inertia(1.0, np.zeros(3),
                                                              np.zeros((3, 3))))
    return out
