"""The registry of control laws: every law by its name, and the two ways to build one.

The bundled laws are listed here, one module each (as qpsolvers lists its solvers): a law's
module imports only the modules below it (:mod:`.base`, :mod:`.layer`, :mod:`.smc`,
:mod:`.functions`, :mod:`.theory`), never this registry. A law of your own joins with
:func:`register_controller` (recipe in ``docs/adding_a_controller.md``).
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Any

from ..exceptions import InvalidGainError, UnknownNameError
from ..model.dynamics import Dynamics
from .base import Controller
from .computed_torque import ComputedTorque
from .computed_torque_integral import ComputedTorqueIntegral
from .fixed_tsmc import FixedTSMC
from .fixed_tsmc_metric import FixedTSMCMetric
from .fixed_tsmc_passivity import FixedTSMCPassivity
from .ftsmc import FTSMC
from .terminal_metric import FTSMCMetric, TSMCMetric
from .tsmc import TSMC

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["CONTROLLERS", "register_controller", "make_controller", "make_controller_from_bounds"]

#: name -> controller class, in listing order: the bundled laws, then any registered later
CONTROLLERS: dict[str, type[Controller]] = {
    cls.name: cls
    for cls in (ComputedTorque, ComputedTorqueIntegral, FixedTSMC, FixedTSMCMetric,
                FixedTSMCPassivity, FTSMC, FTSMCMetric, TSMC, TSMCMetric)
}


def register_controller(cls: type[Controller]) -> type[Controller]:
    """Class decorator: register a law of your own under ``cls.name`` (the bundled laws are listed
    in :data:`CONTROLLERS` above; ``docs/adding_a_controller.md``).

    Args:
        cls: the controller class.

    Returns:
        ``cls``, unchanged.

    Raises:
        ValueError: if the name is taken by another class.
    """
    other = CONTROLLERS.get(cls.name)
    if other is not None and other is not cls:
        raise ValueError(f"controller name {cls.name!r} is already registered by {other}")
    CONTROLLERS[cls.name] = cls
    return cls


def make_controller(name: str, nominal: Dynamics, **gains: Any) -> Controller:
    """Build a registered controller.

    Args:
        name: registry name, e.g. ``"fixed-tsmc"``.
        nominal: the nominal model.
        **gains: the law's gains (see each class).

    Returns:
        The controller.

    Raises:
        UnknownNameError: unknown name.
        InvalidGainError: a gain out of range, or a gain the law does not take.
    """
    cls = _lookup(name)
    _check_names(name, gains, cls.gain_parameters())
    try:
        return cls(nominal, **gains)
    except TypeError as exc:
        raise _gain_error(name, exc, gains) from None


def make_controller_from_bounds(name: str, nominal: Dynamics, bounds: Bounds, *,
                                dt: float | None = None, **gains: Any) -> Controller:
    """Build a registered controller from a Bounds object (``Controller.from_bounds``).

    Args:
        name: registry name.
        nominal: the nominal model.
        bounds: the model bounds; the law reads what it needs.
        dt: control period [s].
        **gains: the law's gains; they override what the bounds give.

    Returns:
        The controller.

    Raises:
        UnknownNameError: unknown name.
        InvalidGainError: a gain out of range, or a gain the law does not take.
        InvalidBoundError: bounds the law cannot use.
    """
    cls = _lookup(name)
    _check_names(name, gains, cls.gain_parameters(),
                 inspect.signature(cls.from_bounds).parameters.values())
    try:
        return cls.from_bounds(nominal, bounds, dt=dt, **gains)
    except TypeError as exc:
        raise _gain_error(name, exc, gains) from None


def _gain_error(name: str, exc: TypeError, gains: dict[str, Any]) -> InvalidGainError:
    """A law's TypeError on its gains, naming the gains given as null (a controller file's
    ``null``, ``--gain r=none``) when there are any: most are numbers."""
    nulls = sorted(k for k, v in gains.items() if v is None)
    said = f"; given null: {', '.join(nulls)} (give a number)" if nulls else ""
    return InvalidGainError(f"{name}: {exc}{said}")


def _check_names(name: str, gains: dict[str, Any], *signatures: Any) -> None:
    """InvalidGainError naming the law's gains when ``gains`` has one none of ``signatures``
    (the constructor's :meth:`~.base.Controller.gain_parameters`, then ``from_bounds``'s)
    takes as a keyword."""
    known = {p.name for params in signatures for p in params
             if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    # from_bounds takes the model, the bounds and dt itself
    known -= {"self", "cls", "nominal"} | ({"bounds", "dt"} if len(signatures) > 1 else set())
    bad = sorted(set(gains) - known)
    if bad:
        raise InvalidGainError(
            f"{name} has no gain {', '.join(map(repr, bad))}; its gains are "
            f"{', '.join(sorted(known))} (`fixedtime-robot laws {name}` lists their defaults, "
            "units and ranges)")


def _lookup(name: str) -> type[Controller]:
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise UnknownNameError(
            f"unknown controller {name!r}; choose one of {', '.join(sorted(CONTROLLERS))}"
        ) from None
