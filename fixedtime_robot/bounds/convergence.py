r"""Whether estimated bounds are bounds yet: the hold-out's violations and the running maxima.

An estimate from :math:`N` samples is a sampled extreme, refined and widened by the margin. Two
signs say it has not converged:

- **hold-out violations**: fresh samples beyond the reported bounds (``diagnostics["holdout"]``,
  sized by :func:`~fixedtime_robot.bounds.sampling.holdout_size`);
- **a rising maximum**: over the last doubling of the samples (:math:`N/2 \to N`) the extreme
  the estimate reports moved by more than the margin, so the margin is unlikely to cover the
  next doubling. The extreme compared is the refined one (the local searches from the worst
  samples, run again on the first half: ``diagnostics["refined_max"]``) where the estimate has
  it, else the sampled running maximum. The sampled one alone misleads: on Panda the sampled
  maximum of beta_C rose 11 % from 2048 to 4096 samples and again at 16384, while the refined
  one, which the bound reports, stayed at 0.4952 from 4096 on; more samples, as that warning
  advised, only made the sampled rise larger.

Only the parts the law in use needs are checked (``law``): the paper's for the constant-M0
laws, the passivity form's for the laws on the nominal model (and both for the others).

:func:`shortfalls` lists them, each with the worst excess and a sample count that would resolve
it: with :math:`v` violations in :math:`H` fresh samples, about a fraction :math:`p = v/H` of the
domain lies beyond the bounds, and :math:`N' \ge 3/p` samples catch it with 95 % probability
(the rule of three); at least :math:`4N` (two doublings) either way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .container import Bounds
from .estimate import PASSIVITY_LAWS
from .passivity import PASSIVITY_SIGNS

__all__ = ["Shortfall", "shortfalls", "CONSTANT_M0_LAWS"]

#: a running extreme this close to 0 is numerical noise (a quantity the pair has none of)
_NOISE = 1e-9


@dataclass(frozen=True)
class Shortfall:
    """Why one part of an estimate may not be a bound yet.

    Attributes:
        part: which bounds (``"the paper's law's and the baselines'"`` or ``"the passivity
            form's"``).
        samples: the estimate's sample count :math:`N`.
        holdout: fresh samples checked (0: none).
        violations: how many of them exceeded the reported bounds, per quantity.
        excess: the worst excess per violated quantity, as a fraction (0.12: 12 % beyond).
        rising: quantity -> how far its extreme moved over the last doubling, as a
            fraction, where that exceeds the margin.
        refined: the quantities of ``rising`` whose extreme is the refined one.
        suggested: a sample count that would resolve it (a power of 2).
    """

    part: str
    samples: int
    holdout: int
    violations: dict[str, int] = field(default_factory=dict)
    excess: dict[str, float] = field(default_factory=dict)
    rising: dict[str, float] = field(default_factory=dict)
    suggested: int = 0
    refined: frozenset[str] = frozenset()

    @property
    def total(self) -> int:
        """All hold-out violations."""
        return int(sum(self.violations.values()))

    def describe(self, samples_flag: str = "--bound-samples") -> str:
        """One line: the count, the worst excess, what still rises, and the fix.

        Args:
            samples_flag: how the reader sets the sample count.
        """
        said = []
        if self.total:
            worst = max(self.excess, key=lambda k: self.excess[k])
            said.append(f"{self.total} of {self.holdout} hold-out samples exceed them ("
                        + ", ".join(f"{k} {v}" for k, v in self.violations.items() if v)
                        + f"; worst: {worst} by {_percent(self.excess[worst])})")
        if self.rising:
            said.append(", ".join(
                f"the {'refined' if k in self.refined else 'running'} maximum of {k} rose "
                f"{v:.1%}" for k, v in self.rising.items())
                + f" over the last doubling to {self.samples} samples (more than the margin)")
        return (f"{self.part} bounds are not converged: {'; '.join(said)}; estimate with "
                f"{samples_flag} {self.suggested} (or more) before trusting them")


def _percent(x: float) -> str:
    """A fraction as a percentage with two significant digits (a tiny excess stays visible)."""
    p = 100.0 * x
    return "< 0.01%" if p < 0.01 else f"{p:.2g}%" if p < 10 else f"{p:.0f}%"


def _rise(series: list[list[float]], sign: float) -> float:
    """How far a running extreme moved over its last doubling, relative (0 if too short)."""
    if len(series) < 2:
        return 0.0
    (n0, a), (n1, b) = series[-2], series[-1]
    if n1 < 2 * n0 - 1 or max(abs(a), abs(b)) <= _NOISE:
        return 0.0
    return float(sign * (b - a) / max(abs(a), 1e-300))


def _part(part: str, diag: dict[str, Any], samples: int, margin: float,
          signs: dict[str, float]) -> Shortfall | None:
    ho = diag.get("holdout") or {}
    violations = {k: int(v) for k, v in (ho.get("violations") or {}).items() if v}
    excess = {k: float(ho["worst_ratio"][k]) - 1.0 for k in violations
              if k in (ho.get("worst_ratio") or {})}
    rising, refined = {}, diag.get("refined_max") or {}
    for k, series in (diag.get("running_max") or {}).items():
        r = _rise(refined.get(k, series), signs.get(k, 1.0))
        if r > margin:
            rising[k] = r
    if not violations and not rising:
        return None
    H = int(ho.get("samples", 0) or 0)
    need = 4 * samples
    if violations and H:
        need = max(need, int(np.ceil(3.0 * H / sum(violations.values()))))
    return Shortfall(part, samples, H, violations, excess, rising,
                     1 << int(np.ceil(np.log2(need))), frozenset(rising).intersection(refined))


#: the laws with the paper's constant M0: they need the paper's part of the bounds alone
CONSTANT_M0_LAWS = frozenset({"fixed-tsmc", "tsmc", "ftsmc"})


def shortfalls(bounds: Bounds, law: str | None = None) -> list[Shortfall]:
    """What says the estimate is not converged yet, per part (empty: nothing does).

    Args:
        bounds: estimated bounds (given ones have nothing to check).
        law: the law in use: only the part it needs (module docstring); None: every part.

    Returns:
        One :class:`Shortfall` per part that has hold-out violations or a rising maximum.
    """
    if bounds.mode == "given":
        return []
    out = []
    paper = None if law in PASSIVITY_LAWS else _part(
        "the paper's law's and the baselines'", bounds.diagnostics, bounds.samples,
        bounds.margin, {"m1": -1.0})
    if paper is not None:
        out.append(paper)
    p = bounds.passivity
    if p is not None and law not in CONSTANT_M0_LAWS:
        d = p.diagnostics
        found = _part("the passivity form's", d, int(d.get("samples", bounds.samples)),
                      float(d.get("margin", bounds.margin)), PASSIVITY_SIGNS)
        if found is not None:
            out.append(found)
    return out
