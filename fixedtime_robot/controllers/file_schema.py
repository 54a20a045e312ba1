r"""The JSON Schema of a controller file (:mod:`.controller_file`): every key's type and
range, each section's own (the gains, the design's record, the arm as it was built). The
relations between keys (one length per joint, the band within the error bound, cut-offs below
Nyquist) are the loader's (:meth:`~.controller_file.ControllerFile.load`)."""

from __future__ import annotations

from ..bounds.container import BOUNDS_SCHEMA
from ..files.inputs import array_of, integer, nullable, number, one_of
from ..model.payload import PAYLOAD_SCHEMA

__all__ = ["FORMAT", "CONTROLLER_FILE_SCHEMA", "GAINS_SCHEMA", "DESIGN_SCHEMA",
           "FRICTION_SCHEMA", "OBSERVER_SCHEMA", "ENVELOPE_SCHEMA", "ARM_SCHEMA",
           "REPAIR_SCHEMA"]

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
    "description": "an object of viscous, coulomb [, velocity, adaptation, at]",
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
                                                     "one per joint")}}),
        "at": {"enum": ["reference", "surface"],
               "description": "'reference' or 'surface' (the velocity the model is taken at)"}}}
#: the disturbance observer a design adds (``{"gain"[, "lowpass"]}``): K_O >= 0 [1/s] and a
#: low-pass > 0 [Hz] (null: none), one or one per joint
OBSERVER_SCHEMA = {
    "type": "object", "additionalProperties": False, "required": ["gain"],
    "description": "an object of gain [, lowpass]",
    "properties": {
        "gain": _PER_JOINT,
        "lowpass": nullable(one_of("a cut-off > 0 [Hz], or a list of them, one per joint", _POS,
                                   array_of(nullable(_POS), "a list of cut-offs > 0 [Hz] or "
                                            "null", minItems=1)),
                            "null, a cut-off > 0 [Hz], or a list of them")}}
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
        "friction_compensation": FRICTION_SCHEMA, "disturbance_observer": OBSERVER_SCHEMA,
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
