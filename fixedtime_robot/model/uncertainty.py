r"""The nominal model the controller knows: the plant's URDF with perturbed inertias.

Each rigid body's mass and rotational inertia about its centre of mass are scaled by one factor
:math:`\sigma` (a body of the same shape and a different density); its centre of mass stays put:

.. math:: m_0 = \sigma m, \qquad I_0 = \sigma I, \qquad c_0 = c.

Rotor inertia (``model.armature``) is not perturbed unless asked.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidArgumentError

__all__ = ["perturb_model", "body_names", "sample_factors"]


def body_names(model: pin.Model) -> dict[str, int]:
    """Map every name that identifies a rigid body to its joint index.

    A body is named by the joint that moves it or by any URDF link merged into it.

    Args:
        model: a Pinocchio model.

    Returns:
        ``{name: joint index}``.
    """
    names = {str(model.names[j]): j for j in range(1, model.njoints)}
    for f in model.frames:
        if f.type == pin.FrameType.BODY and f.parentJoint > 0:
            names.setdefault(str(f.name), int(f.parentJoint))
    return names


def sample_factors(n_bodies: int, uncertainty: float, seed: int | None) -> np.ndarray:
    """Random factors uniform in ``[1 - a, 1 + a]``, one per body.

    Args:
        n_bodies: number of bodies.
        uncertainty: the half-width ``a``, ``0 <= a < 1``.
        seed: seed of the generator.

    Returns:
        ``(n_bodies,)`` factors.

    Raises:
        InvalidArgumentError: ``a`` outside ``[0, 1)``.
    """
    if not 0.0 <= uncertainty < 1.0:
        raise InvalidArgumentError(f"mass uncertainty must be in [0, 1), got {uncertainty}")
    rng = np.random.default_rng(seed)
    return rng.uniform(1.0 - uncertainty, 1.0 + uncertainty, size=n_bodies)


def perturb_model(
    model: pin.Model,
    *,
    mass_scale: float | None = None,
    link_scales: Mapping[str, float] | None = None,
    uncertainty: float | None = None,
    seed: int | None = None,
    armature_scale: float = 1.0,
) -> pin.Model:
    """A new model with scaled body masses and inertias; the input is left untouched.

    Exactly one of ``mass_scale``, ``link_scales`` and ``uncertainty`` may be given (none
    returns an exact copy).

    Args:
        model: the true model.
        mass_scale: one factor > 0 for every body (the paper uses 0.8).
        link_scales: factors > 0 by body name (a joint name or a link name, see
            :func:`body_names`); bodies not named keep factor 1.
        uncertainty: random factors uniform in ``[1 - a, 1 + a]``, one per body.
        seed: seed for ``uncertainty``.
        armature_scale: factor on the rotor inertia (1 = not perturbed).

    Returns:
        The nominal model.

    Raises:
        InvalidArgumentError: more than one mode, a factor <= 0, or an unknown body name.
    """
    modes = [x is not None for x in (mass_scale, link_scales, uncertainty)]
    if sum(modes) > 1:
        raise InvalidArgumentError(
            "give only one of mass_scale, link_scales and uncertainty"
        )
    nb = model.njoints - 1
    factors = np.ones(nb)
    if mass_scale is not None:
        factors[:] = float(mass_scale)
    elif link_scales is not None:
        names = body_names(model)
        for key, value in link_scales.items():
            if key not in names:
                raise InvalidArgumentError(
                    f"unknown body '{key}' in link_scales; bodies are {sorted(names)}"
                )
            factors[names[key] - 1] = float(value)
    elif uncertainty is not None:
        factors = sample_factors(nb, float(uncertainty), seed)
    if np.any(factors <= 0) or not np.all(np.isfinite(factors)):
        raise InvalidArgumentError(f"mass factors must be > 0, got {factors.tolist()}")
    if armature_scale < 0:
        raise InvalidArgumentError(f"armature_scale must be >= 0, got {armature_scale}")

    nominal = pin.Model(model)
    for j in range(1, model.njoints):
        Y = model.inertias[j]
        sigma = factors[j - 1]
        nominal.inertias[j] = pin.Inertia(Y.mass * sigma, Y.lever.copy(), Y.inertia * sigma)
    nominal.armature = np.array(model.armature, dtype=float) * armature_scale
    return nominal
