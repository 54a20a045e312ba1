r"""Model bounds the controllers need, estimated by sampling.

- :mod:`.sampling`: the machinery every law shares (Sobol samples, the plant family of both
  modes, batched evaluation, L-BFGS-B refinement, running maxima, the hold-out check).
- :mod:`.paper`: the paper's law's m1, m2, c, b0, b2 (30)-(34) and the baselines' b's (69).
- :mod:`.passivity`: the passivity form's beta_M, beta_C, beta_g, beta_d, mu1, mu2, M_bar,
  M_d, nu.
- :mod:`.preconditioner`: the spread of M(q) and the diagonal preconditioner D.
- :mod:`.container`: :class:`Bounds` (and :class:`PassivityBounds`), which save, load and
  print themselves.
- :mod:`.estimate`: :func:`estimate_bounds` and :func:`verify_bounds` over all of them.
- :mod:`.convergence`: :func:`shortfalls`, whether an estimate is a bound yet (hold-out
  violations, rising running maxima) and the samples that would make it one.

>>> laws = ("fixed-tsmc", "fixed-tsmc-passivity")
>>> b = estimate_bounds(robot, nominal, laws=laws)  # doctest: +SKIP
"""

from __future__ import annotations

from .container import Bounds, PassivityBounds
from .convergence import Shortfall, shortfalls
from .estimate import PASSIVITY_LAWS, estimate_bounds, verify_bounds, with_passivity
from .passivity import estimate_passivity, verify_passivity
from .preconditioner import (
    InertiaSpread,
    choose_preconditioner,
    inertia_spread,
    sample_inverse_inertia,
)
from .sampling import holdout_size

__all__ = ["Bounds", "PassivityBounds", "estimate_bounds", "verify_bounds", "with_passivity",
           "estimate_passivity", "verify_passivity", "PASSIVITY_LAWS", "choose_preconditioner",
           "sample_inverse_inertia", "InertiaSpread", "inertia_spread", "Shortfall",
           "shortfalls", "holdout_size"]
