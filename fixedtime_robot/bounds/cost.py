r"""The cost of a bound estimate, estimated before it starts: refused when it would run too long.

Estimating the bounds samples :math:`M(q)`, :math:`C(q, \dot q)`, :math:`g(q)` and their
eigenvalues at each configuration (:math:`O(n^3)` each), refines the worst samples by local
search (:math:`O(n)` evaluations per gradient) and, for the paper's law on a new arm, searches
the diagonal preconditioner in :math:`n` dimensions. Measured on the 2-core machine these
notes come from (``fixedtime-robot info`` on serial chains, default 4096 samples, three
estimates per command): 4 DOF 13 s, 8 DOF 33 s, 14 DOF 76 s, 20 DOF 233 s, growing as
:math:`n^3`. :func:`check_cost` turns that into an estimate per call and refuses, in one line
that names the estimate and the ways out, an estimate above :data:`MAX_ESTIMATE_SECONDS`
(a 50-DOF chain: about 20 min per call, refused at once instead of hours without a word).
"""

from __future__ import annotations

from ..exceptions import InvalidArgumentError

__all__ = ["SECONDS_PER_DOF3", "MAX_ESTIMATE_SECONDS", "estimate_seconds", "check_cost"]

#: seconds per n^3 of one estimate with 4096 samples (233 s / 3 estimates / 20^3, measured)
SECONDS_PER_DOF3 = 0.0097
#: the longest estimate [s] a bound estimation may have before it is refused
MAX_ESTIMATE_SECONDS = 600.0
#: the samples the measured constant is for
_SAMPLES = 4096


def estimate_seconds(n: int, samples: int, holdout: int = 0) -> float:
    """About how long one bound estimate takes [s]: half its cost is per sample (the sampled
    and the hold-out configurations), half is the local searches.

    Args:
        n: degrees of freedom.
        samples: Sobol samples.
        holdout: fresh hold-out samples.

    Returns:
        The estimate [s].
    """
    per_sample = (samples + holdout) / _SAMPLES
    return SECONDS_PER_DOF3 * float(n) ** 3 * (1.0 + per_sample) / 2.0


def check_cost(n: int, samples: int, holdout: int = 0, what: str = "the bounds") -> None:
    """Refuse an estimate of ``what`` that would take longer than MAX_ESTIMATE_SECONDS.

    Args:
        n: degrees of freedom.
        samples: Sobol samples.
        holdout: fresh hold-out samples.
        what: what is estimated, for the message.

    Raises:
        InvalidArgumentError: with the estimate and the ways to shrink it.
    """
    t = estimate_seconds(n, samples, holdout)
    if t > MAX_ESTIMATE_SECONDS:
        extra = f" + {holdout} hold-out" if holdout else ""
        raise InvalidArgumentError(
            f"estimating {what} of this {n}-DOF arm ({samples}{extra} samples) would take "
            f"about {t / 60:.0f} min (it grows as n^3; the limit is "
            f"{MAX_ESTIMATE_SECONDS / 60:g} min): lock joints (--lock), take fewer samples, "
            "or give the bounds instead of estimating them")
