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
from ..exceptions import FixedTimeRobotError, InvalidArgumentError, ResultNotFoundError
from ..files.inputs import check_document, load_document
from ..files.serialization import to_jsonable
from ..model.payload import PayloadRange
from .file_schema import (  # the file's schema, re-exported
    ARM_SCHEMA,
    CONTROLLER_FILE_SCHEMA,
    DESIGN_SCHEMA,
    FORMAT,
    FRICTION_SCHEMA,
    GAINS_SCHEMA,
    OBSERVER_SCHEMA,
    REPAIR_SCHEMA,
)
from .registry import CONTROLLERS

__all__ = ["ControllerFile", "FingerprintMismatchError", "urdf_fingerprint",
           "model_fingerprint", "FORMAT", "CONTROLLER_FILE_SCHEMA", "GAINS_SCHEMA",
           "DESIGN_SCHEMA", "FRICTION_SCHEMA", "OBSERVER_SCHEMA", "ARM_SCHEMA",
           "REPAIR_SCHEMA"]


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
             "design.velocity_filter": d.get("velocity_filter"),
             "design.disturbance_observer.gain": (d.get("disturbance_observer") or {}).get("gain"),
             "design.disturbance_observer.lowpass":
                 (d.get("disturbance_observer") or {}).get("lowpass")}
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
    for key, cut in (("design.velocity_filter", d.get("velocity_filter")),
                     ("design.disturbance_observer.lowpass", lists[
                         "design.disturbance_observer.lowpass"])):
        high = [c for c in (cut if isinstance(cut, list) else [cut]) if c is not None
                and c >= nyquist]
        if high:
            raise InvalidArgumentError(f"{where}: {key} must be below Nyquist, {nyquist:g} Hz "
                                       f"at dt = {doc.get('dt', 1e-3):g} s, got {high[0]:g} Hz")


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
