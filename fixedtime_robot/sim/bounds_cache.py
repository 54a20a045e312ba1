"""Estimated bounds kept in the package's cache, so the same estimate is made once per arm.

Estimating bounds samples thousands of configurations and refines the worst; every command
that builds a run on the same arm with the same options would otherwise repeat it. Here each
estimate is stored under ``cache_dir("bounds")`` (:func:`~fixedtime_robot.files.cache.cache_dir`:
``$FIXEDTIME_ROBOT_CACHE/bounds``, default ``~/.cache/fixedtime-robot/bounds``), keyed by

- the URDF's SHA-256 and the true plant's model as loaded (every joint's type and placement,
  every body's inertia, the limits, the rotor inertia, gravity: locked joints, ``--armature``
  and a scenario without gravity change it);
- the nominal model: its fingerprint
  (:func:`~fixedtime_robot.controllers.controller_file.model_fingerprint`) and its model as the
  plant's, or none in uncertainty-set mode;
- every option of the estimate (samples, seed, margin, refinement, hold-out, D, d_M, the
  uncertainty set, the payload range (low, high, frame; ``None`` without one, so an estimate
  without a payload is never reused for one with), whether the passivity quantities are
  needed);
- the package's version and the SHA-256 of the estimator's own source (``bounds/``,
  ``model/dynamics.py``), so a changed estimator never reads an old estimate.

A run built from the cache is the run built from a fresh estimate, bit for bit: a fresh
estimate, too, is returned as read back from its JSON document. Inside a command
(:func:`~fixedtime_robot.files.progress.reporting`) reuse is said in one line.

A cached entry is an input: it is read through the one size-capped reader, carries the digests
of its key and of its document (:func:`~fixedtime_robot.files.cache.read_cached`), and its
document is checked by the same schema code as a user's bounds file (:data:`BOUNDS_SCHEMA`,
no key beyond it, then :class:`~fixedtime_robot.bounds.Bounds`' own relations). An entry that
fails any of it is ignored, said in one line, and estimated again: never trusted.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Mapping
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..bounds import (
    PASSIVITY_LAWS,
    Bounds,
    InertiaSpread,
    PassivityBounds,
    estimate_bounds,
    inertia_spread,
    with_passivity,
)
from ..bounds.container import BOUNDS_SCHEMA
from ..controllers.controller_file import model_fingerprint, urdf_fingerprint
from ..exceptions import InvalidArgumentError
from ..files.cache import read_cached, write_cached
from ..files.inputs import array_of, check_document, integer, number
from ..files.progress import note
from ..files.serialization import to_jsonable
from ..model.payload import PayloadRange
from ..model.robots import Robot

__all__ = ["cached_estimate", "cached_passivity", "cached_spread", "cached", "model_key",
           "KIND"]

#: the cache's subdirectory
KIND = "bounds"
#: bump when the cached documents change their layout
_FORMAT = 1


@cache
def _code_version() -> dict[str, str]:
    """The package's version and a digest of the estimator's source files."""
    try:
        version = metadata.version("fixedtime-robot")
    except metadata.PackageNotFoundError:
        version = "0+unknown"
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted((root / "bounds").glob("*.py")) + [root / "model" / "dynamics.py"]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return {"package": version, "estimator": digest.hexdigest(), "format": str(_FORMAT)}


def model_key(model: pin.Model) -> str:
    """SHA-256 of everything in a model the bounds depend on: joint types and placements, body
    inertias, position and effort limits, rotor inertia and gravity (exact values).

    Args:
        model: a Pinocchio model.

    Returns:
        Hex digest.
    """
    digest = hashlib.sha256()
    for j in range(1, model.njoints):
        digest.update(model.joints[j].shortname().encode())
        digest.update(np.asarray(model.jointPlacements[j].homogeneous, float).tobytes())
        I = model.inertias[j]
        digest.update(np.array([I.mass, *np.asarray(I.lever),
                                *np.asarray(I.inertia).ravel()]).tobytes())
    for arr in (model.lowerPositionLimit, model.upperPositionLimit, model.effortLimit,
                model.armature, model.gravity.linear):
        digest.update(np.asarray(arr, float).tobytes())
    return digest.hexdigest()


def _key(what: str, plant: Robot, nominal: pin.Model | None,
         options: Mapping[str, Any]) -> dict[str, Any]:
    return {"what": what, "code": _code_version(), "robot": plant.name,
            "urdf_sha256": urdf_fingerprint(plant.urdf_path), "plant": model_key(plant.model),
            "nominal_sha256": None if nominal is None else model_fingerprint(nominal),
            "nominal": None if nominal is None else model_key(nominal),
            "options": dict(options)}


def _strict(schema: Mapping[str, Any]) -> dict[str, Any]:
    """``schema`` with no key beyond its properties."""
    return {**schema, "additionalProperties": False}


_POS = number("a finite number > 0", exclusiveMinimum=0)
#: the schema of a cached inertia spread (:class:`~fixedtime_robot.bounds.InertiaSpread`)
SPREAD_SCHEMA = {
    "type": "object", "description": "an inertia spread (an object)", "additionalProperties": False,
    "required": ["m1", "m2", "c_scalar", "D", "c_diagonal", "samples"],
    "properties": {"m1": _POS, "m2": _POS,
                   "c_scalar": number("a number in [0, 1]", minimum=0, maximum=1),
                   "c_diagonal": number("a number in [0, 1]", minimum=0, maximum=1),
                   "D": array_of(_POS, "a list of numbers > 0, one per joint", minItems=1),
                   "samples": integer("an integer >= 1", minimum=1)}}
#: the schema of each cached value, by what it is (the user's file's schema, strict)
VALUE_SCHEMAS: dict[str, Mapping[str, Any]] = {
    "bounds": _strict(BOUNDS_SCHEMA),
    "passivity bounds": _strict(BOUNDS_SCHEMA["properties"]["passivity"]["anyOf"][1]),
    "inertia spread": SPREAD_SCHEMA}


def _spread(v: dict[str, Any]) -> InertiaSpread:
    """A cached spread, which must be one: 0 < m1 <= m2 and c_scalar = (m2 - m1)/(m1 + m2)
    (its schema alone takes an inverted interval)."""
    m1, m2 = v["m1"], v["m2"]
    if not (0 < m1 <= m2 and abs(v["c_scalar"] - (m2 - m1) / (m1 + m2)) <= 1e-9):
        raise ValueError(f"need 0 < m1 <= m2 and c_scalar = (m2 - m1)/(m1 + m2), got m1 = "
                         f"{m1}, m2 = {m2}, c_scalar = {v['c_scalar']}")
    return InertiaSpread(**{**v, "D": tuple(v["D"])})


_BUILD: dict[str, Callable[[dict[str, Any]], Any]] = {
    "bounds": lambda v: Bounds(**v),
    "passivity bounds": lambda v: PassivityBounds(**v),
    "inertia spread": _spread,
}


def _entry_check(what: str) -> Callable[[Any], None]:
    """A check of a cached document ``{"value", "seconds"}``: the value's schema
    (:data:`VALUE_SCHEMAS`) and the object it makes."""
    schema = {"type": "object", "description": "an object of value and seconds",
              "additionalProperties": False, "required": ["value"],
              "properties": {"value": VALUE_SCHEMAS.get(what, {"type": "object",
                                                                "description": "an object"}),
                             "seconds": number("a time >= 0 [s]", minimum=0)}}

    def check(doc: Any) -> None:
        check_document(doc, schema, f"cached {what}")
        build = _BUILD.get(what)
        if build is not None:
            try:
                build(dict(doc["value"]))
            except (TypeError, ValueError) as exc:
                raise InvalidArgumentError(f"cached {what}: {exc}") from None

    return check


def cached(what: str, plant: Robot, nominal: pin.Model | None, options: Mapping[str, Any],
           compute: Callable[[], dict[str, Any]], *, say: bool = True) -> dict[str, Any]:
    """``compute()``'s document for this plant, nominal model and options: from the cache if
    it holds one (saying so inside a command), else computed and stored.

    Args:
        what: what is computed, e.g. ``"bounds"`` (part of the key and of the note).
        plant: the true plant (or the nominal model in uncertainty-set mode).
        nominal: the nominal model, or None.
        options: every option of the computation (JSON-ready).
        compute: returns the JSON-ready document.
        say: note the reuse (one line, inside a command).

    Returns:
        The document, as read back from JSON (the same whether cached or fresh).
    """
    key = _key(what, plant, nominal, options)
    hit = read_cached(KIND, key, _entry_check(what))
    if hit is not None:
        took = hit.doc.get("seconds")
        if say:
            note(f"{what} for {plant.name}: reused the estimate cached in {hit.path}"
                 + (f" (it took {took:.1f} s)" if isinstance(took, (int, float)) else "")
                 + "; delete the file to estimate again")
        return hit.doc["value"]
    started = time.perf_counter()
    value = compute()
    doc = {"value": value, "seconds": time.perf_counter() - started}
    stored = write_cached(KIND, key, doc)
    return (stored.doc if stored is not None else _roundtrip(doc))["value"]


def _payload_key(payload: PayloadRange | None) -> dict[str, Any] | None:
    """The payload range as the key holds it: its dict, None without one."""
    return None if payload is None else PayloadRange.from_dict(payload).to_dict() \
        if isinstance(payload, Mapping) else payload.to_dict()


def _roundtrip(doc: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(to_jsonable(doc)))


def cached_estimate(plant: Robot, nominal: pin.Model | None = None, **options: Any) -> Bounds:
    """:func:`~fixedtime_robot.bounds.estimate_bounds` through the cache (same arguments;
    ``threads`` is left out of the key: it does not change the values).

    Returns:
        The :class:`~fixedtime_robot.bounds.Bounds`.
    """
    threads = options.pop("threads", 2)
    laws = tuple(options.pop("laws", ("fixed-tsmc",)))
    key = {**options, "payload": _payload_key(options.get("payload")),
           "passivity": bool(PASSIVITY_LAWS.intersection(laws))}
    doc = cached("bounds", plant, nominal, key, lambda: estimate_bounds(
        plant, nominal, threads=threads, laws=laws, **options).to_dict())
    return Bounds(**doc)


def cached_passivity(bounds: Bounds, plant: Robot, nominal: pin.Model | None,
                     **options: Any) -> Bounds:
    """:func:`~fixedtime_robot.bounds.with_passivity` through the cache (same arguments).

    Returns:
        A new :class:`~fixedtime_robot.bounds.Bounds` with the passivity quantities.
    """
    key = {**options, "payload": _payload_key(options.get("payload"))}
    doc = cached("passivity bounds", plant, nominal, key, lambda: dataclasses.asdict(
        with_passivity(bounds, plant, nominal, **options).passivity))
    return dataclasses.replace(bounds, passivity=PassivityBounds(**doc))


def cached_spread(robot: Robot, *, samples: int, seed: int) -> InertiaSpread:
    """:func:`~fixedtime_robot.bounds.inertia_spread` through the cache (silently: ``info``
    says the bounds' own reuse, one line).

    Returns:
        The :class:`~fixedtime_robot.bounds.InertiaSpread`.
    """
    doc = cached("inertia spread", robot, None, {"samples": samples, "seed": seed},
                 lambda: dataclasses.asdict(inertia_spread(robot, samples=samples, seed=seed)),
                 say=False)
    return InertiaSpread(**{**doc, "D": tuple(doc["D"])})
