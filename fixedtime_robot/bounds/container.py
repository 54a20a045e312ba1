r"""The model bounds a law is built from: a container that saves, loads and prints itself.

One :class:`Bounds` object carries the paper's law's and the baselines' quantities and, when
estimated, the passivity form's (:class:`PassivityBounds`), so that a comparison shares one set
of bounds across laws. Each law reads what it needs (``Controller.from_bounds``).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import InvalidBoundError, ResultNotFoundError
from ..files.inputs import (
    array_of,
    check_document,
    integer,
    load_document,
    nullable,
    number,
)
from ..files.outputs import atomic_write_text
from ..files.serialization import to_jsonable
from ..model.payload import PAYLOAD_SCHEMA, PayloadRange

__all__ = ["Bounds", "PassivityBounds", "BOUNDS_SCHEMA"]

_POS = number("a finite number > 0", exclusiveMinimum=0)
_NONNEG = number("a finite number >= 0", minimum=0)
_SHA = {"type": "string", "pattern": "^[0-9a-f]{64}$",
        "description": "a SHA-256 fingerprint (64 hex digits)"}
_RAW = {"type": "object", "additionalProperties": nullable(number("a finite number")),
        "description": "an object of finite numbers"}
_FREE = {"type": "object", "description": "an object"}
_PASSIVITY_SCHEMA = {
    "type": "object", "description": "the passivity form's bounds (an object)",
    "required": ["beta_M", "beta_C", "beta_g", "beta_d", "mu1", "mu2", "M_bar", "M_d", "nu"],
    "properties": {**{k: _NONNEG for k in ("beta_M", "beta_C", "beta_g", "beta_d")},
                   **{k: _POS for k in ("mu1", "mu2", "M_bar", "M_d")},
                   "nu": number("a finite number >= 1", minimum=1),
                   "domain": {"enum": ["revolutions", "limits"],
                              "description": "'revolutions' or 'limits'"},
                   "raw": _RAW, "diagnostics": _FREE},
}
#: The JSON Schema of a bounds file (and of the ``bounds`` of a controller file): types and
#: ranges; the relations between values (m1 <= m2, c < 1) are checked by :class:`Bounds`.
BOUNDS_SCHEMA = {
    "type": "object",
    "description": "an object of bounds (written by `fixedtime-robot bounds`)",
    "required": ["m1", "m2", "c", "b0", "b2", "D"],
    "properties": {
        "m1": _POS, "m2": _POS,
        "c": number("a finite number in [0, 1)", minimum=0, exclusiveMaximum=1),
        "b0": _NONNEG, "b2": _NONNEG,
        "D": nullable(array_of(_POS, "a list of numbers > 0, one per joint", minItems=1)),
        "baseline_b0": _NONNEG, "baseline_b1": _NONNEG, "baseline_b2": _NONNEG,
        "margin": _NONNEG, "disturbance_bound": _NONNEG,
        "mode": {"enum": ["known-plant", "uncertainty-set", "given"],
                 "description": "'known-plant', 'uncertainty-set' or 'given'"},
        "uncertainty": nullable(number("a number in [0, 1)", minimum=0, exclusiveMaximum=1)),
        "raw": _RAW, "samples": integer("an integer >= 0", minimum=0),
        "seed": integer("an integer >= 0", minimum=0),
        "robot": {"type": "string", "description": "a string"},
        "diagnostics": _FREE, "nominal_sha256": nullable(_SHA),
        "passivity": nullable(_PASSIVITY_SCHEMA),
        "payload": nullable(PAYLOAD_SCHEMA),
    },
}


@dataclass
class PassivityBounds:
    r"""The passivity form's model bounds (``docs/passivity_form.md``).

    With :math:`\Delta X = \hat X - X` (nominal minus true) and :math:`F` any factor with
    :math:`F^\top F = \hat M^{-1}` (the inverse Cholesky factor):

    Attributes:
        beta_M: :math:`\ge \sup_q \|F\,\Delta M(q)\|`, margin included.
        beta_C: :math:`\ge \sup_{q,\|x\|=\|y\|=1} \|F\,\Delta C(q,x)y\|`
            :math:`= \sup_{q,\|u\|=1}\|F\,\Delta C(q,u)u\|` (symmetric bilinear), margin
            included.
        beta_g: :math:`\ge \sup_q \|F\,\Delta g(q)\|`, margin included.
        beta_d: :math:`\ge \sup_q \|F\|\,d_M`, margin included.
        mu1: :math:`\le \inf_q \lambda_{\min}(M^{-1}\hat M)`, margin included.
        mu2: :math:`\ge \sup_q \lambda_{\max}(M^{-1}\hat M)`, margin included.
        M_bar: :math:`\ge \sup_q \lambda_{\max}(M)`, margin included.
        M_d: :math:`\ge \sup_q \max_i M_{ii}`, margin included.
        nu: :math:`\ge \sup_q \lambda_{\max}(\operatorname{diag}(M)^{-1/2} M
            \operatorname{diag}(M)^{-1/2})`, in [1, n], margin included.
        domain: ``"revolutions"`` (revolute joints over [-pi, pi], where M, C, g repeat) or
            ``"limits"`` (the joint box).
        raw: the sampled-and-refined extremes before the margin.
        diagnostics: running extremes, refinement gains and the hold-out check.
    """

    beta_M: float
    beta_C: float
    beta_g: float
    beta_d: float
    mu1: float
    mu2: float
    M_bar: float
    M_d: float
    nu: float
    domain: str = "revolutions"
    raw: dict[str, float] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.mu1 > 0 and self.mu2 >= self.mu1):
            raise InvalidBoundError(f"need 0 < mu1 <= mu2, got mu1 = {self.mu1}, "
                                    f"mu2 = {self.mu2}")
        for name in ("beta_M", "beta_C", "beta_g", "beta_d"):
            if not getattr(self, name) >= 0:
                raise InvalidBoundError(f"{name} must be >= 0, got {getattr(self, name)}")

    def table(self) -> str:
        """A readable table of the quantities beside their raw extremes."""
        r = self.raw
        rows = [
            ("beta_M", self.beta_M, "sup ||M_hat^-1/2 (M_hat - M)||"),
            ("beta_C", self.beta_C, "sup ||M_hat^-1/2 (C_hat - C)(q, u) u||, ||u|| = 1"),
            ("beta_g", self.beta_g, "sup ||M_hat^-1/2 (g_hat - g)||"),
            ("beta_d", self.beta_d, "sup ||M_hat^-1/2|| d_M"),
            ("mu1", self.mu1, "inf lambda_min(M^-1 M_hat)"),
            ("mu2", self.mu2, "sup lambda_max(M^-1 M_hat)"),
            ("M_bar", self.M_bar, "sup lambda_max(M)"),
            ("M_d", self.M_d, "sup max_i M_ii"),
            ("nu", self.nu, "sup lambda_max(diag(M)^-1/2 M diag(M)^-1/2), <= n"),
        ]
        lines = [f"passivity form (q over {self.domain}):",
                 f"{'bound':<12} {'reported':>12} {'raw':>12}  note",
                 f"{'-' * 12} {'-' * 12} {'-' * 12}  {'-' * 30}"]
        for name, val, note in rows:
            raw = r.get(name)
            raw_s = f"{raw:12.6g}" if raw is not None else f"{'':>12}"
            lines.append(f"{name:<12} {val:12.6g} {raw_s}  {note}")
        ho = self.diagnostics.get("holdout", {})
        if ho:
            lines.append(f"hold-out: {ho['samples']} fresh samples, "
                         f"{ho['violations_total']} violations")
        return "\n".join(lines)


@dataclass
class Bounds:
    """Model bounds for the Fixed TSMC and the baselines, with how they were found.

    Attributes:
        m1: lower bound of lambda(D^1/2 M^-1 D^1/2) over the workspace.
        m2: upper bound.
        c: (m2 - m1)/(m1 + m2), < 1.
        b0: constant of (34) [N m], margin included.
        b2: velocity coefficient of (34) [N m s^2], margin included.
        D: diagonal preconditioner ``(n,)``; None or ones = the paper's scalar law.
        baseline_b0: constant of the baselines' bound [N m], margin included.
        baseline_b1: coefficient on ||q|| (0, see the module docstring).
        baseline_b2: coefficient on ||q_dot||^2, margin included.
        margin: relative safety margin on the b's.
        disturbance_bound: d_M [N m] used.
        mode: ``"known-plant"``, ``"uncertainty-set"`` or ``"given"`` (values from the paper or
            the user, see :meth:`from_values`).
        uncertainty: the ``a`` of the uncertainty set (None in known-plant mode).
        raw: the sampled-and-refined maxima before the margin, per quantity.
        samples: number of samples.
        seed: seed of the sequences.
        robot: robot name.
        diagnostics: running maxima, refinement gains and the hold-out check.
        nominal_sha256: fingerprint of the nominal model the bounds were estimated for
            (:func:`~fixedtime_robot.controllers.controller_file.model_fingerprint`), or None
            when not
            recorded; :func:`~fixedtime_robot.sim.build.build_run` refuses bounds made for
            another nominal model.
        passivity: the passivity form's quantities, when estimated (``laws=`` of
            :func:`~fixedtime_robot.bounds.estimate_bounds`), else None.
        payload: the payload range the bounds hold over
            (:class:`~fixedtime_robot.model.payload.PayloadRange`; its dict is read as one),
            or None: no payload.
    """

    m1: float
    m2: float
    c: float
    b0: float
    b2: float
    D: list[float] | None
    baseline_b0: float = 0.0
    baseline_b1: float = 0.0
    baseline_b2: float = 0.0
    margin: float = 0.05
    disturbance_bound: float = 0.0
    mode: str = "known-plant"
    uncertainty: float | None = None
    raw: dict[str, float] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    robot: str = ""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    nominal_sha256: str | None = None
    passivity: PassivityBounds | None = None
    payload: PayloadRange | None = None

    def __post_init__(self) -> None:
        if isinstance(self.passivity, dict):
            self.passivity = PassivityBounds(**self.passivity)
        if isinstance(self.payload, dict):
            self.payload = PayloadRange.from_dict(self.payload)
        if not (self.m1 > 0 and self.m2 >= self.m1):
            raise InvalidBoundError(f"need 0 < m1 <= m2, got m1 = {self.m1}, m2 = {self.m2}")
        if not 0 <= self.c < 1:
            raise InvalidBoundError(f"c must be in [0, 1), got {self.c}")

    @classmethod
    def from_values(cls, *, m1: float, m2: float, b0: float, b2: float, b1: float = 0.0,
                    c: float | None = None, D: list[float] | None = None,
                    baseline_b0: float | None = None, baseline_b2: float | None = None,
                    robot: str = "") -> Bounds:
        """Bounds given as numbers (the paper's, or a user's), not estimated.

        The baselines take ``b0, b1, b2`` too unless ``baseline_b0`` / ``baseline_b2`` are
        given (the paper uses one set of b's for all laws).

        Args:
            m1: lower bound of lambda(D^1/2 M^-1 D^1/2), > 0.
            m2: upper bound, >= m1.
            b0: constant of (34) [N m].
            b2: velocity coefficient of (34).
            b1: the baselines' coefficient on ||q|| (69).
            c: inertia-mismatch bound; default (m2 - m1)/(m1 + m2).
            D: diagonal preconditioner, default None (the scalar law).
            baseline_b0: the baselines' constant, default ``b0``.
            baseline_b2: the baselines' velocity coefficient, default ``b2``.
            robot: robot name, for the record.

        Returns:
            The :class:`Bounds`, mode ``"given"``.

        Raises:
            InvalidBoundError: values out of range.
        """
        c = (m2 - m1) / (m1 + m2) if c is None else float(c)
        return cls(m1=float(m1), m2=float(m2), c=c, b0=float(b0), b2=float(b2), D=D,
                   baseline_b0=float(b0 if baseline_b0 is None else baseline_b0),
                   baseline_b1=float(b1),
                   baseline_b2=float(b2 if baseline_b2 is None else baseline_b2),
                   margin=0.0, mode="given", robot=robot)

    @property
    def m0(self) -> float:
        """The scalar 2/(m1 + m2) of M0 = m0 D (30)."""
        return 2.0 / (self.m1 + self.m2)

    @property
    def switching_gain(self) -> float:
        """The factor 1/(1 - c) of (25)."""
        return 1.0 / (1.0 - self.c)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return to_jsonable(asdict(self))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the bounds as JSON.

        Args:
            path: the file.

        Returns:
            The path.
        """
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_text(p, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Bounds:
        """Read bounds written by :meth:`save`.

        Args:
            path: the JSON file.

        Returns:
            The bounds.

        Raises:
            ResultNotFoundError: a missing file.
            InvalidBoundError: not a regular file, too large, not JSON, too deep, a key of the
                wrong type or out of range (:data:`BOUNDS_SCHEMA`).
        """
        p = Path(path)
        doc = load_document(p, "bounds file", error=InvalidBoundError,
                            missing=ResultNotFoundError)
        if not isinstance(doc, dict):
            raise InvalidBoundError(f"{p}: not a bounds file: a bounds JSON must be an object "
                                    f"(written by `fixedtime-robot bounds`), got "
                                    f"{json.dumps(doc)[:40]}")
        check_document(doc, BOUNDS_SCHEMA, f"bounds file {p}", InvalidBoundError)
        known = {f for f in cls.__dataclass_fields__}
        try:
            return cls(**{k: v for k, v in doc.items() if k in known})
        except InvalidBoundError as exc:
            raise InvalidBoundError(f"bounds file {p}: {exc}") from None

    def table(self) -> str:
        """A readable table of the reported bounds beside their raw maxima."""
        r = self.raw
        rows = [
            ("m1", self.m1, r.get("m1"), "min lambda(D^1/2 M^-1 D^1/2)"),
            ("m2", self.m2, r.get("m2"), "max lambda(D^1/2 M^-1 D^1/2)"),
            ("c", self.c, None, f"(m2-m1)/(m1+m2); 1/(1-c) = {self.switching_gain:.4g}"),
            ("b0", self.b0, r.get("b0"), f"(34), d_M = {self.disturbance_bound:g} N m"),
            ("b2", self.b2, r.get("b2"), "(34)"),
            ("baseline b0", self.baseline_b0, r.get("baseline_b0"), "(69), torques in limits"),
            ("baseline b1", self.baseline_b1, None, "(69)"),
            ("baseline b2", self.baseline_b2, r.get("baseline_b2"), "(69)"),
        ]
        lines = [f"{'bound':<12} {'reported':>12} {'raw max':>12}  note",
                 f"{'-' * 12} {'-' * 12} {'-' * 12}  {'-' * 30}"]
        for name, val, raw, note in rows:
            raw_s = f"{raw:12.6g}" if raw is not None else f"{'':>12}"
            lines.append(f"{name:<12} {val:12.6g} {raw_s}  {note}")
        for key in ("b0_gravity", "b2"):
            series = self.diagnostics.get("running_max", {}).get(key, [])
            if series:
                picks = [series[0], series[len(series) // 2], series[-1]]
                lines.append(f"running max of {key}: " + ", ".join(
                    f"{v:.6g} at {c} samples" for c, v in picks)
                    + f"; refinement x{self.diagnostics['refine_gain'].get(key, 1.0):.4f}")
        ho = self.diagnostics.get("holdout", {})
        if self.mode != "given":
            lines.append(
                f"mode {self.mode}, {self.samples} samples, seed {self.seed}, margin "
                f"{self.margin:.0%} on the b's; hold-out: {ho.get('samples', 0)} fresh samples, "
                f"{ho.get('violations_total', 'n/a')} violations")
            if self.payload is not None:
                lines.append(f"payload range: the bounds hold for every payload of "
                             f"{self.payload.describe()}")
        else:
            lines.append("values given (the paper's or the user's), not estimated")
        if self.passivity is not None:
            lines.append(self.passivity.table())
        return "\n".join(lines)

