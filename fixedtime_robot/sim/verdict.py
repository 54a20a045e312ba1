r"""The verdict on a run: settled into its error band, not settled, or diverged; and, when the
run states a settling time it did not meet, why.

A run **settled** at :math:`t_s` when :math:`\|e\| \le` ``band`` from :math:`t_s` to its last
sample (:func:`~fixedtime_robot.sim.metrics.settling_time`) *and* it reached its final time;
one that reached its end outside the band is **not settled**; one that stopped on a
non-finite state or past its error bound **diverged** (an interrupted run, or a robot run a
safety check stopped, is not settled: it did not reach its end).

**The band** is, first found: the ``band`` given; ``meta["band"]["value"]`` (a run built from a
controller file that records the band it was designed for); the law's ``delta`` (the
fixed-time laws: what ``design`` verifies settling to; a loaded result reads it from
``meta["gains"]``); else :data:`DEFAULT_BAND`.

**The stated time** is a controller file's (``meta["stated_time"]``: ``T_cert`` or
``T_verified``), else Theorem 1's :math:`T` of the law (``convergence_time()``, or a result's
``meta["theorem1"]``), else none.

**Reasons**, when a time is stated and the run did not settle by it: a realism outside
Theorem 1's setting (``meta["realism"]`` is not the realism the controller file was verified for,
``meta["design_realism"]``, absent: ideal; compared by parameters, not by name or seed); the
torque at a limit (Theorem 1's premise is none), until when; a bound exceeded: the equivalent
disturbance the URDF plant saw (:func:`~fixedtime_robot.model.disturbances.equivalent_disturbance`
of the applied torque: d(t), friction and a payload show up; a realism's delay, DAC, lag and
torque noise are in the applied torque, so they do not) above the :math:`d_M` the law's bounds
assumed (``meta["bounds"]["disturbance_bound"]``); the run ended early, or before the stated
time.

The estimate's own error is :math:`O(dt^2)`: on ideal runs at most :math:`6.1 \cdot 10^{-6}
\max_k\|\tau_k\|` (su2020_2dof paper-A and paper-X, every law, dt = 1 and 5 ms; Panda generic
:math:`4.9 \cdot 10^{-6}`), so :math:`\|d_k\|` counts as above :math:`d_M` only past
:math:`d_M +` :data:`DISTURBANCE_TOLERANCE` :math:`\max_k\|\tau_k\|`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..exceptions import FixedTimeRobotError, InvalidArgumentError
from .metrics import default_transient, last_saturated, settling_time

if TYPE_CHECKING:
    import pinocchio as pin

    from .results import SimulationResult

__all__ = ["Verdict", "judge", "judge_result", "same_realism", "resolve_band", "stated_time",
           "Band", "StatedTime", "DEFAULT_BAND", "DISTURBANCE_TOLERANCE", "KINDS", "STATED_KINDS",
           "REACHED_END"]

Array = NDArray[np.float64]

DEFAULT_BAND = 1e-2  #: the band [rad] of a run that states none (nor does its law)
#: the equivalent disturbance exceeds d_M only past d_M + this x max ||tau|| (see the module)
DISTURBANCE_TOLERANCE = 1e-3
#: the kinds of verdict
KINDS = ("settled", "not-settled", "diverged")
#: the kinds of stated time
STATED_KINDS = ("T_cert", "T_verified", "Theorem 1")
#: the statuses of a run that reached its final time ("completed": a result saved before verdicts)
REACHED_END = ("completed", "settled", "not-settled")
#: the statuses of a run that diverged
DIVERGED = ("diverged", "error-bound")
#: realism parameters that do not change the setting (the seed draws other noise of one law)
_NOT_THE_SETTING = ("name", "seed")


def _real(x: Any) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and not isinstance(x, bool)


def _finite(x: Any) -> bool:
    return _real(x) and math.isfinite(float(x))


def _number(x: Any, what: str, *, low: float, null: bool = True) -> float | None:
    """``x`` as a float >= ``low`` or nan (None stays None when ``null``), else
    InvalidArgumentError naming ``what``."""
    if x is None and null:
        return None
    if not (_real(x) and (math.isnan(float(x)) or float(x) >= low)):
        raise InvalidArgumentError(f"verdict: {what} must be a number >= {low:g}"
                                   f"{' or None' if null else ''}, got {x!r}")
    return float(x)


@dataclass
class Verdict:
    """How a run ended against its band and its stated time.

    Attributes:
        kind: ``"settled"``, ``"not-settled"`` or ``"diverged"``.
        band: the error band [rad] the run is judged against.
        band_source: where the band came from (``"argument"``, the controller file's,
            ``"the law's delta"``, ``"default"``).
        settled_at: the time [s] from which ``||e|| <= band`` held to the end, None when not
            settled.
        final_error: ``||e||`` at the last sample [rad] (nan for no samples).
        stayed_within: max ``||e||`` over the tail the run is judged on [rad]: after the stated
            time when the run is longer, else after the metrics' transient.
        tail_from: the start of that tail [s].
        end: the last sample's time [s].
        stated_time: the settling time the run states [s], or None.
        stated_kind: ``"T_cert"``, ``"T_verified"`` or ``"Theorem 1"``, None without one.
        late: settled, but after the stated time.
        reasons: why the stated time does not cover the run (short strings; empty when it
            settled in time; without a stated time only an early end).
        detail: how a run that did not reach its end stopped (its message), else ``""``.
        max_disturbance: max ``||d_k||`` of the equivalent disturbance [N m] when it was
            computed (:func:`~fixedtime_robot.model.disturbances.equivalent_disturbance`),
            else None.
        disturbance_bound: the d_M [N m] it was compared with, None when not computed.

    Raises:
        InvalidArgumentError: a kind, band, time or reason out of range.
    """

    kind: str
    band: float
    band_source: str
    settled_at: float | None
    final_error: float
    stayed_within: float
    tail_from: float
    end: float
    stated_time: float | None = None
    stated_kind: str | None = None
    late: bool = False
    reasons: list[str] = field(default_factory=list)
    detail: str = ""
    max_disturbance: float | None = None
    disturbance_bound: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InvalidArgumentError(f"verdict: kind must be one of {', '.join(KINDS)}, got "
                                       f"{self.kind!r}")
        if not (_finite(self.band) and self.band > 0):
            raise InvalidArgumentError(f"verdict: band must be a finite number > 0 [rad], got "
                                       f"{self.band!r}")
        self.band = float(self.band)
        for name in ("final_error", "stayed_within", "tail_from", "end"):
            setattr(self, name, _number(getattr(self, name), name, low=0.0, null=False))
        for name in ("settled_at", "stated_time", "max_disturbance", "disturbance_bound"):
            x = _number(getattr(self, name), name, low=0.0)
            if x is not None and not math.isfinite(x):
                raise InvalidArgumentError(f"verdict: {name} must be finite, got {x}")
            setattr(self, name, x)
        if (self.settled_at is None) != (self.kind != "settled"):
            raise InvalidArgumentError(f"verdict: a settled run has a settling time and only it "
                                       f"(kind {self.kind!r}, settled_at {self.settled_at!r})")
        if (self.stated_time is None) != (self.stated_kind is None) or \
                self.stated_kind not in (None, *STATED_KINDS):
            raise InvalidArgumentError(f"verdict: a stated time has a kind in "
                                       f"{', '.join(STATED_KINDS)}, got {self.stated_time!r} "
                                       f"and {self.stated_kind!r}")
        if self.late not in (True, False) or (self.late and (self.kind != "settled"
                                                             or self.stated_time is None)):
            raise InvalidArgumentError(f"verdict: late is True only for a run settled after its "
                                       f"stated time, got {self.late!r}")
        self.late = bool(self.late)
        if isinstance(self.reasons, str) or not all(isinstance(r, str) for r in self.reasons):
            raise InvalidArgumentError(f"verdict: reasons must be a list of strings, got "
                                       f"{self.reasons!r}")
        self.reasons = list(self.reasons)  # a copy: the caller's list stays its own

    # ------------------------------------------------------------------ reading
    @property
    def converged(self) -> bool:
        """True when the run settled into its band."""
        return self.kind == "settled"

    def settled_by(self, time: float) -> bool:
        """True when the run settled at or before ``time`` [s]."""
        return self.settled_at is not None and self.settled_at <= time

    def stated(self) -> str:
        """The stated time as text (``T_cert = 4.95 s``, ``Theorem 1's T = 28.3 s``)."""
        kind = "Theorem 1's T" if self.stated_kind == "Theorem 1" else self.stated_kind
        return f"{kind} = {self.stated_time:.3g} s" if self.stated_time is not None else "none"

    def _why(self) -> str:
        return "; ".join(self.reasons) or ("no reason found (the realism it was verified for, "
                                           "no torque at a limit, the equivalent disturbance "
                                           "within the bounds)")

    def short(self) -> str:
        """A table cell, e.g. ``settled at 6.1 s, after T_cert``, ``diverged at 1.2 s``."""
        if self.kind == "settled":
            return f"settled at {self.settled_at:.3g} s" + (
                f", after {self.stated_kind}" if self.late else "")
        if self.kind == "not-settled":
            return f"not settled into {self.band:.3g} rad"
        return f"diverged at {self.end:.3g} s"

    def line(self, *, reasons: bool = True) -> str:
        """The verdict in one line, with the ``reasons`` (or without: a figure's title), e.g.
        ``settled at 0.42 s into ||e|| <= 0.005 rad (the law's delta), before T_verified = 1.03
        s`` or ``not settled: final ||e|| = 0.65 rad, ...; T_cert = 4.95 s does not cover this
        run: realism lab is outside Theorem 1's setting (exact state, no delay)``."""
        band = f"{self.band:.3g} rad ({self.band_source})"
        if self.kind == "settled":
            text = f"settled at {self.settled_at:.3g} s into ||e|| <= {band}"
            if self.stated_time is None:
                return text
            if not self.late:
                return f"{text}, before {self.stated()}"
            return f"{text}, after {self.stated()}" + (f": {self._why()}" if reasons else "")
        if self.kind == "not-settled":
            text = (f"not settled: final ||e|| = {self.final_error:.3g} rad, stayed within "
                    f"{self.stayed_within:.3g} rad after {self.tail_from:.3g} s, band {band}")
        else:
            text = f"diverged at t = {self.end:.4g} s" + (f" ({self.detail})" if self.detail
                                                          else "") + f", band {band}"
        if not reasons:
            return text
        if self.stated_time is not None:
            return f"{text}; {self.stated()} does not cover this run: {self._why()}"
        return f"{text}; {'; '.join(self.reasons)}" if self.reasons else text

    # ------------------------------------------------------------------ records
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (nan as None), with the :meth:`line`."""
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and math.isnan(v):
                d[k] = None
        d["line"] = self.line()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Verdict:
        """Inverse of :meth:`to_dict` (the ``line`` is recomputed, not read).

        Raises:
            InvalidArgumentError: a missing or unknown key, or a value out of range.
        """
        if not isinstance(d, Mapping):
            raise InvalidArgumentError(f"verdict: expected an object, got {type(d).__name__}")
        fields = dataclasses.fields(cls)
        values = {k: v for k, v in d.items() if k != "line"}
        unknown = sorted(set(values) - {f.name for f in fields})
        missing = [f.name for f in fields if f.name not in values
                   and f.default is dataclasses.MISSING
                   and f.default_factory is dataclasses.MISSING]
        if unknown or missing:
            raise InvalidArgumentError(f"verdict: unknown keys {unknown}, missing keys {missing}")
        for k in ("final_error", "stayed_within", "tail_from", "end"):
            values[k] = float("nan") if values[k] is None else values[k]
        values["reasons"] = list(values.get("reasons") or [])
        return cls(**values)


# ---------------------------------------------------------------------- the pieces
class Band(NamedTuple):
    """A band [rad] and where it came from."""

    value: float
    source: str


class StatedTime(NamedTuple):
    """A stated settling time [s] and its kind (:data:`STATED_KINDS`)."""

    T: float
    kind: str


class _Peak(NamedTuple):
    """The equivalent disturbance's peak [N m] and time [s], the d_M and the tolerance [N m]."""

    value: float
    t: float
    d_M: float
    tol: float


def resolve_band(band: float | None, meta: Mapping[str, Any], controller: Any = None) -> Band:
    """The band [rad] a run is judged against and where it came from (module docstring).

    Raises:
        InvalidArgumentError: a given or recorded band that is not a finite number > 0.
    """
    if band is not None:
        if not (_finite(band) and band > 0):
            raise InvalidArgumentError(f"the band must be a finite number > 0 [rad], got "
                                       f"{band!r}")
        return Band(float(band), "argument")
    rec = meta.get("band")
    if rec is not None:
        value = rec.get("value") if isinstance(rec, Mapping) else None
        if not (_finite(value) and value > 0):
            raise InvalidArgumentError(f"meta['band'] must be {{'value': a number > 0 [rad], "
                                       f"'source': text}}, got {rec!r}")
        return Band(float(value), str(rec.get("source") or "the run's band"))
    delta = getattr(controller, "delta", None) if controller is not None else \
        (meta.get("gains") or {}).get("delta")
    if _finite(delta) and delta > 0:
        return Band(float(delta), "the law's delta")
    return Band(DEFAULT_BAND, "default")


def stated_time(meta: Mapping[str, Any], controller: Any = None) -> StatedTime | None:
    """The settling time a run states [s] and its kind (module docstring), or None."""
    st = meta.get("stated_time")
    if isinstance(st, Mapping) and _finite(st.get("T")) and st["T"] > 0:
        kind = st.get("kind")
        return StatedTime(float(st["T"]), kind if kind in STATED_KINDS else "T_cert")
    T = None
    if controller is not None and hasattr(controller, "convergence_time"):
        try:
            T = controller.convergence_time().T
        except (FixedTimeRobotError, ArithmeticError, ValueError):
            T = None
    if T is None:
        T = (meta.get("theorem1") or {}).get("T")
    return StatedTime(float(T), "Theorem 1") if _finite(T) and T > 0 else None


def _realism_key(d: Any) -> Any:
    """A comparable form of a realism record: its parameters (defaults filled in), without the
    name and the seed; None for the ideal loop."""
    if d is None:
        return None
    if not isinstance(d, Mapping):
        return repr(d)
    from .realism import Realism

    plain = {k: v for k, v in d.items() if k not in _NOT_THE_SETTING}
    try:  # a profile's seed is not the setting either
        r = dataclasses.replace(Realism.from_dict(plain), seed=0)
    except (FixedTimeRobotError, TypeError, ValueError):  # a form this version does not read
        return sorted((k, repr(v)) for k, v in plain.items())
    return None if r.is_identity else r


def same_realism(a: Mapping[str, Any] | None, b: Mapping[str, Any] | None) -> bool:
    """True when two realism records (``Realism.to_dict()``, None for ideal) have the same
    parameters: the names and the seeds of the draws are not compared."""
    return _realism_key(a) == _realism_key(b)


def _plant_model(meta: Mapping[str, Any]) -> pin.Model | None:
    """The URDF plant a result ran on, loaded again from ``meta["robot"]`` (its armature and
    the run's gravity), or None when it cannot be (a Pinocchio model, a missing URDF)."""
    desc = meta.get("robot")
    if not isinstance(desc, Mapping) or desc.get("source") == "model":
        return None
    from ..model.robots import load_robot

    try:
        robot = load_robot(desc["urdf"] if desc.get("source") == "path" else desc["name"],
                           package_dirs=list(desc.get("package_dirs") or []),
                           lock_joints=list(desc.get("locked_joints") or []),
                           armature=desc.get("armature"),
                           gravity=meta.get("gravity", desc.get("gravity")),
                           balance_inertia=desc.get("balance_inertia") is True)
    except (FixedTimeRobotError, KeyError, TypeError, ValueError, OSError):
        return None
    return robot.model


def _disturbance(model: pin.Model | None, meta: Mapping[str, Any], t: Array, q: Array | None,
                 v: Array | None, tau: Array) -> _Peak | None:
    """The equivalent disturbance's peak, or None when the plant or the states are not at
    hand."""
    if q is None or v is None or t.size < 2:
        return None
    model = _plant_model(meta) if model is None else model
    if model is None or model.nv != q.shape[1]:
        return None
    from ..model.disturbances import equivalent_disturbance

    with np.errstate(invalid="ignore"):
        d = np.linalg.norm(equivalent_disturbance(model, t, q, v, tau), axis=1)
    if not np.isfinite(d).any():  # measured: periods with a time step and finite records
        return None
    d = np.where(np.isfinite(d), d, -1.0)
    bounds = meta.get("bounds") or {}
    d_M = float(bounds.get("disturbance_bound") or 0.0)
    if bounds.get("mode") == "given":  # values (the paper's, a user's): their b0 covers the
        d_M = max(d_M, float(meta.get("disturbance_bound") or 0.0))  # run's stated d_M
    norms = np.linalg.norm(tau, axis=1)
    tol = DISTURBANCE_TOLERANCE * float(np.max(norms[np.isfinite(norms)], initial=0.0)) + 1e-9
    i = int(np.argmax(d))
    return _Peak(float(d[i]), float(t[i]), d_M, tol)


# ---------------------------------------------------------------------- judging
def judge(t: Array, e: Array, *, tau_cmd: Array, tau_max: Array, tau: Array | None = None,
          q: Array | None = None, v: Array | None = None, status: str = "completed",
          message: str = "", meta: Mapping[str, Any] | None = None, band: float | None = None,
          controller: Any = None, model: pin.Model | None = None) -> Verdict:
    """The :class:`Verdict` of a recorded run (the rules: the module docstring).

    Args:
        t: sample times [s], ``(N,)``.
        e: errors ``q - q_d`` [rad], ``(N, n)``.
        tau_cmd: the law's requested torques [N m], ``(N, n)``.
        tau_max: torque limits [N m], ``(n,)`` (inf for none).
        tau: the applied torques [N m], ``(N, n)`` (default: ``tau_cmd`` clipped to the limits).
        q: true positions ``(N, n)`` (for the equivalent disturbance; None: not computed).
        v: true velocities ``(N, n)``.
        status: how the run ended (:data:`REACHED_END`: at its final time).
        message: the run's one line on how it ended (kept for a run that stopped early).
        meta: the run's metadata (band, stated time, Theorem 1, realism, bounds, robot).
        band: the band [rad]; default as the module docstring says.
        controller: the law (its ``delta`` and Theorem 1's T), or None (read from ``meta``).
        model: the true plant's model for the equivalent disturbance, or None (loaded again
            from ``meta["robot"]`` when needed).

    Returns:
        The verdict (the inputs are not modified).

    Raises:
        InvalidArgumentError: a given or recorded band out of range.
    """
    meta = meta or {}
    t = np.asarray(t, dtype=float)
    err = np.linalg.norm(np.asarray(e, dtype=float), axis=1) if t.size else np.zeros(0)
    value, source = resolve_band(band, meta, controller)
    stated = stated_time(meta, controller)
    T, T_kind = stated if stated is not None else (None, None)
    reached = status in REACHED_END
    t0, end = (float(t[0]), float(t[-1])) if t.size else (0.0, 0.0)  # no samples: a stop at 0
    ts = settling_time(t, err, value) if reached else float("nan")
    settled = bool(np.isfinite(ts))
    kind = "settled" if settled else "diverged" if status in DIVERGED else "not-settled"
    transient = meta.get("transient")
    tail_from = t0 + T if T is not None and end > t0 + T else \
        t0 + float(default_transient(t) if transient is None else transient)
    tail = err[t >= tail_from] if (t >= tail_from).any() else err[-1:]
    within = float(np.nanmax(tail)) if np.isfinite(tail).any() else float("nan")
    late = settled and T is not None and ts > t0 + T
    reasons: list[str] = []
    d_max = d_M = None
    if T is not None and not (settled and not late):
        reasons += _setting_reasons(meta)
        t_sat = last_saturated(t, tau_cmd, tau_max) if t.size else float("nan")
        if np.isfinite(t_sat):
            reasons.append(_saturation_reason(t_sat, T, T_kind))
        applied = np.clip(tau_cmd, -np.asarray(tau_max), tau_max) if tau is None else tau
        found = _disturbance(model, meta, t, q, v, np.asarray(applied, dtype=float))
        if found is not None:
            d_max, d_M = found.value, found.d_M
            if d_max > d_M + found.tol:
                reasons.append(f"the equivalent disturbance reached ||d|| = {d_max:.3g} N m at "
                               f"t = {found.t:.3g} s, above the d_M = {d_M:.3g} N m the "
                               "bounds assumed")
        if reached and not settled and end < t0 + T:
            reasons.append(f"the run ended at {end:.3g} s, before T")
    if not reached:
        reasons.append(f"the run ended early at t = {end:.4g} s ({status})")
    return Verdict(kind=kind, band=value, band_source=source,
                   settled_at=float(ts) if settled else None,
                   final_error=float(err[-1]) if err.size else float("nan"),
                   stayed_within=within, tail_from=tail_from, end=end, stated_time=T,
                   stated_kind=T_kind, late=bool(late), reasons=reasons,
                   detail="" if reached else message, max_disturbance=d_max,
                   disturbance_bound=d_M)


def _setting_reasons(meta: Mapping[str, Any]) -> list[str]:
    """The realism reason: the run's realism is not the one the stated time was verified
    for."""
    ran = meta.get("realism")
    designed = meta.get("design_realism")
    if ran is None or same_realism(ran, designed):
        return []
    name = ran.get("name", "custom") if isinstance(ran, Mapping) else "custom"
    if _realism_key(designed) is None:
        return [f"realism {name} is outside Theorem 1's setting (exact state, no delay)"]
    other = designed.get("name", "custom") if isinstance(designed, Mapping) else "custom"
    return [f"realism {name} is not the realism ({other}) the controller file was verified "
            "for"]


def _saturation_reason(t_sat: float, T: float, kind: str | None) -> str:
    text = f"torque at a limit until t = {t_sat:.3g} s"
    if kind == "T_verified":
        return text
    return f"{text} (Theorem 1's premise is none; T from there ends at {t_sat + T:.3g} s)"


def judge_result(result: SimulationResult, *, band: float | None = None,
                 controller: Any = None, model: pin.Model | None = None) -> Verdict:
    """:func:`judge` of a :class:`~fixedtime_robot.sim.results.SimulationResult` (its arrays,
    status, message and metadata; the keywords as there)."""
    return judge(result.t, result.e, tau_cmd=result.tau_cmd, tau_max=result.tau_max,
                 tau=result.tau, q=result.q, v=result.v, status=result.status,
                 message=result.message, meta=result.meta, band=band, controller=controller,
                 model=model)

