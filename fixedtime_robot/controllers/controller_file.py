r"""One controller file: everything a run needs to rebuild the same tuned law on the same arm.

A controller file (JSON, written by ``fixedtime-robot design``) holds

- the law and its gains;
- the bounds and how they were estimated (the :class:`~fixedtime_robot.bounds.Bounds` record:
  mode, samples, seed, margin);
- the nominal model's description (``mass_scale``, or ``uncertainty`` and ``seed``) and the
  rotor inertia the arm was loaded with; with it, the payload range the bounds hold over
  (``nominal.payload``: ``low``, ``high`` [kg], ``frame``), when the design had one (the
  payload is in the true plant, not in the nominal model: the fingerprint does not see it);
- two fingerprints: the SHA-256 of the URDF's bytes, and the SHA-256 of the nominal model's
  inertias (mass, centre of mass, rotational inertia of every body) and armature.

:func:`~fixedtime_robot.sim.build.build_run` (``controller_file=``) reads it, rebuilds the
nominal model from the description, checks both fingerprints, and builds the law from the
file's bounds and gains. Every command (``bounds``, ``simulate``, ``compare``, ``campaign``,
``play``) goes through that one path, so the same file gives the same Theorem-1 T everywhere.

>>> cf = ControllerFile.load("controller.json")          # doctest: +SKIP
>>> run = build_run("panda", controller_file=cf)          # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..bounds import Bounds
from ..bounds.container import BOUNDS_SCHEMA
from ..exceptions import FixedTimeRobotError, InvalidArgumentError, ResultNotFoundError
from ..files.inputs import (
    array_of,
    check_document,
    integer,
    load_document,
    nullable,
    number,
    one_of,
)
from ..files.serialization import to_jsonable
from ..model.payload import PAYLOAD_SCHEMA, PayloadRange
from .registry import CONTROLLERS

__all__ = ["ControllerFile", "FingerprintMismatchError", "urdf_fingerprint",
           "model_fingerprint", "FORMAT", "CONTROLLER_FILE_SCHEMA", "GAINS_SCHEMA",
           "DESIGN_SCHEMA", "FRICTION_SCHEMA", "ARM_SCHEMA", "REPAIR_SCHEMA"]

#: the ``format`` field of a controller file
FORMAT = "fixedtime-robot controller v1"

_SHA = BOUNDS_SCHEMA["properties"]["nominal_sha256"]["anyOf"][1]
_STRING = {"type": "string", "description": "a string"}
_FRACTION = number("a number in [0, 1)", minimum=0, exclusiveMaximum=1)
#: a gain's value; its range is the law's to check (its constructor names gain and range)
_GAIN = one_of("a number, a list of numbers, \"auto\" or null",
               number("a finite number"),
               array_of(number("a finite number"), "a list of finite numbers", minItems=1),
               {"enum": ["auto", None]})
#: The gains of a law by name: numbers, lists of numbers, "auto" or null (``scaled`` a
#: boolean, ``tuning`` "given" or "arm"); their ranges are the law's.
GAINS_SCHEMA = {"type": "object", "description": "an object of gains",
                "properties": {"scaled": {"type": "boolean", "description": "true or false"},
                               "tuning": {"enum": ["given", "arm"],
                                          "description": "'given' or 'arm'"}},
                "additionalProperties": _GAIN}
_POS = number("a finite number > 0", exclusiveMinimum=0)
_NONNEG = number("a finite number >= 0", minimum=0)
_MAYBE = nullable(_NONNEG, "a finite number >= 0 or null (none, or infinite)")
_BOOL = {"type": "boolean", "description": "true or false"}
_OBJECT = {"type": "object", "description": "an object"}
_PER_JOINT = one_of("a finite number >= 0, or a list of them, one per joint", _NONNEG,
                    array_of(_NONNEG, "a list of finite numbers >= 0", minItems=1))
#: the friction compensation a design adds (``{"viscous", "coulomb"[, "velocity",
#: "adaptation"]}``): numbers >= 0 [N m s/rad, N m], one or one per joint
FRICTION_SCHEMA = {
    "type": "object", "additionalProperties": False, "required": ["viscous", "coulomb"],
    "description": "an object of viscous, coulomb [, velocity, adaptation]",
    "properties": {
        "viscous": _PER_JOINT, "coulomb": _PER_JOINT,
        "velocity": number("the smooth sign's width, a finite number > 0 [rad/s]",
                           exclusiveMinimum=0),
        "adaptation": one_of("null, false or an object of time, error, range, speeds",
                             {"enum": [None, False]},
                             {"type": "object", "additionalProperties": False,
                              "description": "an object of time, error, range, speeds",
                              "properties": {
                                  "time": _POS, "error": _POS,
                                  "range": number("a number in (0, 1]", exclusiveMinimum=0,
                                                  maximum=1),
                                  "speeds": array_of(_NONNEG, "a list of speeds >= 0 [rad/s], "
                                                     "one per joint")}})}}
_LIMITS = nullable(one_of("a number > 0, or a list of them, one per joint", _POS,
                          array_of(_POS, "a list of numbers > 0", minItems=1)),
                   "null, a number > 0, or a list of them, one per joint")
_MAYBE_POS = nullable(_POS, "a finite number > 0 or null (none)")
#: the envelope a design was verified inside (:class:`~fixedtime_robot.sim.envelope.Envelope`)
ENVELOPE_SCHEMA = {
    "type": "object", "additionalProperties": False,
    "description": "an envelope (an object of name, tau_max, torque_rate, ...)",
    "properties": {"name": _STRING, "tau_max": _LIMITS, "torque_rate": _LIMITS,
                   "joint_margin": _NONNEG, "velocity_scale": _MAYBE_POS,
                   "error_bound": _MAYBE_POS, "limit_time": _MAYBE_POS}}
#: Every key ``design`` writes in a controller file's ``design`` (an unknown one is refused).
DESIGN_SCHEMA = {
    "type": "object", "additionalProperties": False,
    "description": "an object (what `fixedtime-robot design` chose and why)",
    "properties": {
        "target_T": _POS, "max_initial_error": _POS, "kappa_h": _POS, "kappa_r": _POS,
        "reaching_amplification": _POS, "T_cert": _MAYBE, "T_cert_premise_held": _BOOL,
        "T_verified": number("a finite time > 0 [s] (or no key)", exclusiveMinimum=0),
        "verified_initial_conditions": integer("an integer >= 0", minimum=0),
        "verified_draws": integer("an integer >= 0", minimum=0),
        "epsilon": number("a number in [0, 1]", minimum=0, maximum=1),
        "beta": number("a number in (0, 1)", exclusiveMinimum=0, exclusiveMaximum=1),
        "verified_with_torque_limits": _BOOL, "torque_limits": _BOOL,
        "target_met_by": {"enum": ["T_cert", "T_verified"],
                          "description": "'T_cert' or 'T_verified'"},
        "verified_set": _OBJECT,
        "envelope": nullable(ENVELOPE_SCHEMA, "an envelope (an object) or null"),
        "horizon": _POS, "chattering": _MAYBE, "chattering_budget": _MAYBE,
        "peak_rate": _MAYBE, "verification": nullable(_OBJECT, "an object or null"),
        "attempts": array_of(_OBJECT, "a list of objects"), "effort_estimate": _MAYBE,
        "binding": array_of(_STRING, "a list of strings"),
        "usage": {"type": "object", "additionalProperties": _MAYBE,
                  "description": "an object of finite numbers >= 0"},
        "smallest_T": _MAYBE, "predicted_T": _MAYBE,
        "parts": {"type": "object", "additionalProperties": _MAYBE,
                  "description": "an object of times >= 0 [s]"},
        "bound_samples": integer("an integer >= 1", minimum=1), "summary": _STRING,
        "reference": one_of("a string or an object", _STRING, _OBJECT),
        "feasibility": _OBJECT, "realism": _OBJECT, "profile_disturbance": _OBJECT,
        "band": number("a band > 0 [rad]", exclusiveMinimum=0),
        "friction_compensation": FRICTION_SCHEMA,
        "velocity_filter": one_of(
            "a cut-off > 0 [Hz], or a list of them (null: unfiltered), one per joint", _POS,
            array_of(nullable(_POS), "a list of cut-offs > 0 [Hz] or null", minItems=1)),
    },
}
_MOMENTS = array_of(number("a finite number [kg m^2]"), "3 principal moments [kg m^2]",
                    minItems=3, maxItems=3)
#: One link's inertia repair (:class:`~fixedtime_robot.model.inertia_repair.InertiaRepair`).
REPAIR_SCHEMA = {
    "type": "object", "additionalProperties": False,
    "description": "an object of link, defect, before, after, change, relative, joint, mass",
    "required": ["link", "defect", "before", "after"],
    "properties": {
        "link": _STRING,
        "defect": {"enum": ["negative", "triangle", "massless"],
                   "description": "'negative', 'triangle' or 'massless'"},
        "before": _MOMENTS, "after": _MOMENTS, "change": _NONNEG,
        "relative": nullable(_NONNEG, "a finite number >= 0 or null"),
        "joint": nullable(_STRING, "a joint's name or null"), "mass": _NONNEG}}
#: How the arm was built (issue 32): a later command rebuilds it the same way unasked.
ARM_SCHEMA = {
    "type": "object", "additionalProperties": False,
    "description": "an object of source, joints, locked_joints, armature_source, "
                   "balance_inertia, inertia_repairs",
    "required": ["source", "joints", "locked_joints", "armature_source"],
    "properties": {
        "balance_inertia": _BOOL,
        "inertia_repairs": array_of(REPAIR_SCHEMA, "a list of inertia repairs (objects)"),
        "source": {"enum": ["fixedtime-robot", "example-robot-data", "path", "model"],
                   "description": "'fixedtime-robot', 'example-robot-data', 'path' or "
                                  "'model'"},
        "joints": array_of(_STRING, "the movable joints' names", minItems=1),
        "locked_joints": array_of(_STRING, "the locked joints' names", uniqueItems=True),
        "armature_source": {"enum": ["urdf", "argument", "none"],
                            "description": "'urdf', 'argument' or 'none'"}}}
#: The JSON Schema of a controller file: every key's type and range (the gains' ranges are the
#: law's, the bounds' relations the :class:`~fixedtime_robot.bounds.Bounds`'); an unknown key
#: is refused by name. Relations between keys (lengths per joint, the band within the error
#: bound, cut-offs below Nyquist) are checked by :meth:`ControllerFile.load`.
CONTROLLER_FILE_SCHEMA = {
    "type": "object", "additionalProperties": False,
    "description": "an object (a controller file written by `fixedtime-robot design`)",
    "required": ["format", "law", "gains", "bounds", "nominal", "robot", "scenario", "armature",
                 "urdf_sha256", "nominal_sha256"],
    "properties": {
        "format": {"const": FORMAT, "description": f"{FORMAT!r}"},
        "law": {"type": "string", "description": "a registered law's name"},
        "gains": GAINS_SCHEMA,
        "bounds": {**BOUNDS_SCHEMA, "additionalProperties": False},
        "nominal": {"type": "object", "additionalProperties": False,
                    "description": "an object of mass_scale, uncertainty, uncertainty_set, "
                                   "seed, payload",
                    "properties": {
                        "mass_scale": number("a finite number > 0", exclusiveMinimum=0),
                        "uncertainty": _FRACTION, "uncertainty_set": _FRACTION,
                        "seed": integer("an integer >= 0", minimum=0),
                        "payload": PAYLOAD_SCHEMA,
                        "given": {"type": "boolean", "description": "true or false"}}},
        "robot": _STRING, "scenario": _STRING, "source": _STRING,
        "armature": array_of(number("a finite number >= 0 [kg m^2]", minimum=0),
                             "a list of rotor inertias >= 0 [kg m^2], one per joint",
                             minItems=1),
        "urdf_sha256": nullable(_SHA, f"{_SHA['description']} (null only for an arm built "
                                "from a Pinocchio model)"),
        "nominal_sha256": _SHA,
        "dt": number("the control period, a finite number > 0 [s]", exclusiveMinimum=0),
        "theorem1": {"type": "object", "description": "an object of Ts, Te, T [s]",
                     "additionalProperties": False,
                     "properties": {k: nullable(number("a time >= 0 [s]", minimum=0))
                                    for k in ("Ts", "Te", "T")}},
        "design": DESIGN_SCHEMA,
        "package_dirs": array_of(_STRING, "a list of directories (strings)"),
        "arm": ARM_SCHEMA,
    },
}


def _relations(doc: dict[str, Any], where: str) -> None:
    """What the schema cannot say: one length per joint, the band within the design's error
    bound, the velocity filter below Nyquist, a null URDF fingerprint only for a model."""
    n = len(doc["armature"])
    arm, d = doc.get("arm") or {}, doc.get("design") or {}
    comp = d.get("friction_compensation") or {}
    lists = {"arm.joints": arm.get("joints"), "bounds.D": doc["bounds"].get("D"),
             "design.friction_compensation.viscous": comp.get("viscous"),
             "design.friction_compensation.coulomb": comp.get("coulomb"),
             "design.friction_compensation.adaptation.speeds":
                 (comp.get("adaptation") or {}).get("speeds"),
             "design.velocity_filter": d.get("velocity_filter")}
    for key, x in lists.items():
        if isinstance(x, list) and len(x) != n:
            raise InvalidArgumentError(f"{where}: {key} has {len(x)} values, armature {n} (one "
                                       "per joint); the lengths must agree")
    if doc["urdf_sha256"] is None and arm.get("source") != "model":
        raise InvalidArgumentError(f"{where}: urdf_sha256 must be the URDF's SHA-256 (64 hex "
                                   "digits), got null; a null fingerprint would skip the URDF "
                                   "check (it is for an arm built from a Pinocchio model)")
    if "band" in d:
        limits = {k: v for k, v in (("design.max_initial_error", d.get("max_initial_error")),
                                    ("design.envelope.error_bound",
                                     (d.get("envelope") or {}).get("error_bound")))
                  if isinstance(v, (int, float)) and not isinstance(v, bool)}
        if limits and d["band"] > min(limits.values()):
            name = min(limits, key=limits.__getitem__)
            raise InvalidArgumentError(f"{where}: design.band must be in (0, {limits[name]:g}] "
                                       f"rad (the error bound, {name}), got {d['band']:g}")
    nyquist = 0.5 / float(doc.get("dt", 1e-3))
    cut = d.get("velocity_filter")
    high = [c for c in (cut if isinstance(cut, list) else [cut]) if c is not None
            and c >= nyquist]
    if high:
        raise InvalidArgumentError(f"{where}: design.velocity_filter must be below Nyquist, "
                                   f"{nyquist:g} Hz at dt = {doc.get('dt', 1e-3):g} s, got "
                                   f"{high[0]:g} Hz")


class FingerprintMismatchError(FixedTimeRobotError, ValueError):
    """A controller file made for another arm or another nominal model."""


def urdf_fingerprint(path: str | os.PathLike[str]) -> str | None:
    """SHA-256 of the URDF file's bytes, or None for a model without a file.

    Args:
        path: the URDF.

    Returns:
        Hex digest, or None when ``path`` is not a readable file.
    """
    p = Path(path)
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        return None


def model_fingerprint(model: pin.Model) -> str:
    """SHA-256 of a model's inertias and armature, rounded to 12 significant digits.

    Args:
        model: a Pinocchio model (the nominal model).

    Returns:
        Hex digest.
    """
    parts = [np.array([I.mass, *np.asarray(I.lever), *np.asarray(I.inertia).ravel()])
             for I in model.inertias[1:]]
    parts.append(np.asarray(model.armature, float))
    x = np.concatenate(parts)
    text = ",".join(f"{v:.12g}" for v in x)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass
class ControllerFile:
    """A tuned controller for one arm and one nominal model.

    Attributes:
        law: registry name of the controller.
        gains: the law's gains (constructor keywords), JSON-ready.
        bounds: the bounds the law is built from (:meth:`Bounds.to_dict`, which records the
            mode, samples, seed and margin of the estimate).
        nominal: the nominal model's description: ``{"mass_scale": f}`` or
            ``{"uncertainty": a, "seed": s}``, and ``"payload"``: the payload range the bounds
            hold over (:meth:`PayloadRange.to_dict`), when there is one.
        robot: robot name, for the record.
        scenario: the scenario the file was designed on (its reference and initial offset).
        armature: rotor inertia [kg m^2] per joint the arm was loaded with.
        urdf_sha256: :func:`urdf_fingerprint` of the URDF, or None.
        nominal_sha256: :func:`model_fingerprint` of the nominal model.
        dt: control period the gains were designed for [s].
        theorem1: ``{"Ts", "Te", "T"}`` of the law with these gains and bounds [s].
        design: what ``design`` chose and why (target, binding constraints, effort).
        source: how to load the arm again: the bundled name, or the URDF's path.
        package_dirs: the directories ``package://`` mesh URIs were resolved against (a run
            from the file uses them unless given others, so its playback finds the meshes).
        arm: how the arm was built (:data:`ARM_SCHEMA`: its source, movable joints, locked
            joints, where its rotor inertia came from, and its inertia repairs), so a later
            command rebuilds it the same way without ``--lock``, ``--armature`` or
            ``--balance-inertia`` repeated (empty in a file written
            before it was kept). A ``nominal`` holding ``"arm"`` (the record
            :func:`~fixedtime_robot.sim.build.build_run` adds) gives it.
    """

    law: str
    gains: dict[str, Any]
    bounds: dict[str, Any]
    nominal: dict[str, Any]
    robot: str
    scenario: str
    armature: list[float]
    urdf_sha256: str | None
    nominal_sha256: str
    dt: float = 1e-3
    theorem1: dict[str, float] = field(default_factory=dict)
    design: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    package_dirs: list[str] = field(default_factory=list)
    arm: dict[str, Any] = field(default_factory=dict)
    format: str = FORMAT

    def __post_init__(self) -> None:
        if isinstance(self.nominal, dict) and "arm" in self.nominal:  # the run's record
            arm = self.nominal["arm"]
            self.nominal = {k: v for k, v in self.nominal.items() if k != "arm"}
            if not self.arm and isinstance(arm, dict):
                self.arm = {k: arm[k] for k in ARM_SCHEMA["properties"] if k in arm}

    @property
    def locked_joints(self) -> tuple[str, ...] | None:
        """The joints the design locked, or None for a file that does not say."""
        locks = (self.arm or {}).get("locked_joints")
        return None if locks is None else tuple(locks)

    @property
    def balance_inertia(self) -> bool:
        """Whether the design repaired the arm's inertias (``--balance-inertia``): a later
        command repairs them again unasked."""
        return (self.arm or {}).get("balance_inertia") is True

    @property
    def armature_given(self) -> list[float] | None:
        """The rotor inertia the design was given (``--armature``) [kg m^2], to give again;
        None when it was the URDF's own (or the file does not say)."""
        return list(self.armature) if (self.arm or {}).get("armature_source") == "argument" \
            else None

    @property
    def stated_time(self) -> tuple[float, str] | None:
        """The settling time the file stands for, and which one it is: Theorem 1's
        ``("T_cert")`` where its premise (no saturation) held on every verified trajectory,
        else the verified worst settling ``("T_verified")``; None for a file without either
        (a baseline's, whose bound is ``design.predicted_T``).
        """
        d = self.design or {}
        if "T_verified" in d and not d.get("T_cert_premise_held", True):
            return float(d["T_verified"]), "T_verified"
        if "T_verified" in d and d.get("target_met_by") == "T_verified":
            return float(d["T_verified"]), "T_verified"
        if "T" in (self.theorem1 or {}):
            return float(self.theorem1["T"]), "T_cert"
        return None

    @property
    def payload_range(self) -> PayloadRange | None:
        """The payload range the file was designed for (its bounds hold over it), or None."""
        doc = (self.nominal or {}).get("payload")
        return None if doc is None else PayloadRange.from_dict(doc)

    def bounds_object(self) -> Bounds:
        """The file's bounds as a :class:`~fixedtime_robot.bounds.Bounds`."""
        known = set(Bounds.__dataclass_fields__)
        return Bounds(**{k: v for k, v in self.bounds.items() if k in known})

    def check(self, urdf_path: str | os.PathLike[str], nominal: pin.Model) -> None:
        """Refuse an arm or a nominal model other than the file's.

        Args:
            urdf_path: the URDF of the arm about to run.
            nominal: the nominal model rebuilt from :attr:`nominal`.

        Raises:
            FingerprintMismatchError: a fingerprint differs.
        """
        self.check_urdf(urdf_path)
        got = model_fingerprint(nominal)
        if got != self.nominal_sha256:
            raise FingerprintMismatchError(
                f"this controller file was designed for another nominal model (nominal "
                f"{self.nominal}, rotor inertia {self.armature}; fingerprint "
                f"{self.nominal_sha256[:12]}..., this arm's {got[:12]}...): the URDF, the "
                "joints, the rotor inertia and the inertia repairs are the file's, so the "
                "file's nominal or nominal_sha256 was edited, or this version builds the model "
                "otherwise; run "
                "`fixedtime-robot design` again")

    def check_urdf(self, urdf_path: str | os.PathLike[str]) -> None:
        """Refuse a URDF other than the file's.

        Args:
            urdf_path: the URDF of the arm about to run.

        Raises:
            FingerprintMismatchError: the URDF's bytes differ.
        """
        urdf = urdf_fingerprint(urdf_path)
        if self.urdf_sha256 is not None and urdf != self.urdf_sha256:
            raise FingerprintMismatchError(
                f"this controller file was designed for another URDF ({self.robot}, sha256 "
                f"{self.urdf_sha256[:12]}...), not {urdf_path} (sha256 "
                f"{(urdf or 'none')[:12]}...); run `fixedtime-robot design` for this arm")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (without ``arm`` when the file does not know it)."""
        doc = to_jsonable(asdict(self))
        if not doc.get("arm"):
            doc.pop("arm", None)
        return doc

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the file atomically as JSON.

        Args:
            path: where.

        Returns:
            The path.
        """
        from ..files.outputs import atomic_write_text

        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(p, json.dumps(self.to_dict(), indent=2) + "\n")
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str] | ControllerFile) -> ControllerFile:
        """Read a controller file.

        Args:
            path: the JSON file (a :class:`ControllerFile` is returned as it is).

        Returns:
            The controller file.

        Raises:
            ResultNotFoundError: a missing file.
            InvalidArgumentError: not a regular file, too large, not JSON, too deep, not a
                controller file, or a key of the wrong type or out of range
                (:data:`CONTROLLER_FILE_SCHEMA`, the bounds' own checks).
        """
        if isinstance(path, ControllerFile):
            return path
        p = Path(path)
        doc = load_document(p, "controller file", missing=ResultNotFoundError)
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise InvalidArgumentError(f"{p}: not a controller file (written by "
                                       "`fixedtime-robot design`)")
        check_document(doc, CONTROLLER_FILE_SCHEMA, f"controller file {p}")
        _relations(doc, f"controller file {p}")
        if doc["law"] not in CONTROLLERS:  # read now: laws may be registered at run time
            raise InvalidArgumentError(f"controller file {p}: law must be one of "
                                       f"{', '.join(CONTROLLERS)}, got {doc['law']!r}")
        known = set(cls.__dataclass_fields__)
        cf = cls(**{k: v for k, v in doc.items() if k in known})
        try:
            cf.bounds_object()
        except FixedTimeRobotError as exc:
            raise InvalidArgumentError(f"controller file {p}: bounds: {exc}") from None
        try:
            _ = cf.payload_range  # validated on reading
        except FixedTimeRobotError as exc:
            raise InvalidArgumentError(f"controller file {p}: nominal.payload: {exc}") from None
        return cf
