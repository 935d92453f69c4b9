"""Study files: every reader of the TOML study file, from the raw text to a validated
:class:`~tolstack.study.Study`.

:func:`load_study` validates the whole file before anything runs and reports every
mistake at once, each with the file, the key path, the value and the rule.

.. code-block:: toml

    name = "reference tolerances"
    [drive]
    name = "reference"                  # tolstack.reference_gearbox(); or describe one:
    # bearing_stiffness = 2e7           # N/m, every gear ([drive.bearings.gear3] per gear:
    #                                   #   stiffness, damping_ratio); bearing_damping_ratio
    # [[drive.stages]]                  # one per stage, driving end first (1 to 5)
    # module = 0.5                      # mm
    # teeth = [18, 60]
    # face_width = 5.0                  # mm
    # pressure_angle = 20.0             # deg (default)
    # materials = ["steel", "POM"]      # one, or [driving, driven]: a name of
    #                                   #   tolstack.MATERIALS or a table {name, density,
    #                                   #   youngs_modulus, poisson_ratio[, shear_modulus]}
    # thickness.driving = { upper = 30, lower = 10 }   # radial deviations, µm
    # thickness.driven = { upper = 40, lower = 15 }
    # centre_distance = { limit = 10 }  # µm: limit = f_a, or upper/lower
    # mesh_damping_ratio = 0.05
    # contact_ratio = 1.6               # given instead of derived (SI, as DriveTrain):
    #                                   #   mass, inertia, base_radius [driving, driven],
    #                                   #   mesh_stiffness_single/double, contact_ratio
    # [[drive.shafts]]                  # N + 1: motor-gear 1, between stages, output
    # diameter = 4.0                    # mm, with length = 20.0 (mm); or stiffness (N m/rad)
    # material = "steel"                #   damping_ratio = 0.02, or damping (N m s/rad)
    # [drive.motor]
    # inertia = 2e-6                    # kg m^2; viscous_friction, coulomb_friction
    # [drive.load]
    # inertia = 5.0                     # kg m^2
    # coulomb_friction = 0.005          # N m
    [drive.override]                    # any DriveTrain field
    backlash_model = "dead_zone"
    [inputs.thickness.gear2]            # a gear's radial tooth-thickness deviation, µm
    upper = 40
    lower = 15
    distribution = "uniform"
    [inputs.centre_distance.stage1]     # µm: limit = f_a, or upper/lower
    limit = 10
    [inputs.mesh_stiffness_double.stage2]   # a physical parameter, % of its nominal value
    upper = 10
    lower = -10
    [[experiments]]
    name = "pulse"
    type = "torque_pulse"               # torque_pulse | speed_startup | custom
    duration = 15.0
    gap_position = "drive"              # centred | drive | back | a number | sampled
    [sampling]
    method = "lhs"                      # random | lhs | sobol | saltelli | cases (only)
    n = 256
    seed = 1
    [[sampling.cases]]                  # fixed realizations run before the sampled ones
    name = "without backlash"
    tolerances = "zero"                 # zero | centre (every tolerance at its band centre)
    [run]
    chunk = 32                          # realizations per chunk
    step = "auto"                       # RK4 step: seconds, or "auto" (tolstack.stepcheck);
                                        # left out: the train's stable_dt
    step_tolerance = 1e-3               # "auto": relative agreement with half the step
    [outputs]
    traces = ["theta5"]                 # channels kept ...
    trace_realizations = 8              # ... for the first 8 realizations

    [analyses]                          # sensitivity and decisions (tolstack.analysis)
    seed = 7                    # SALib sampling and bootstrap seed
    sobol_samples = 1024        # SALib Sobol base sample (power of two), return difference
    second_order = false
    outputs = ["return_difference_arcmin", "pulse.overshoot_percent"]   # default: all
    class_realizations = 128    # each class's own realizations through the dynamic specs
    [[analyses.specs]]
    output = "return_difference_arcmin"
    max = 6.0                   # or min = ...
    level = 99.73               # % of parts that must meet it
    [[analyses.classes]]
    name = "fine"
    cost = 1.4                  # relative cost
    [analyses.classes.thickness.gear4]
    upper = 45
    lower = 25
    [analyses.costs.thickness.gear4]    # cost = a + b / band width (µm): the cheapest
    a = 0.05                            # bands that meet the specs run as the class
    b = 2.5                             # "optimum"
    band = [8, 80]              # narrowest, widest band in µm (default: 1 to 2x the study's)
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import math
import os
import re
import tomllib
from pathlib import Path

import numpy as np

from tolstack import validation as check
from tolstack.analysis import ANALYSES_KEYS, SALIB_SEEDS, Spec, ToleranceClass, class_samples
from tolstack.classes import CLASS_REALIZATIONS, OPTIMUM, dynamic_experiments
from tolstack.experiment import Experiment, SpeedStartup, Step, TorquePulse
from tolstack.gearbox import (
    BEARING_DAMPING_RATIO,
    Gearbox,
    Load,
    Motor,
    Shaft,
)
from tolstack.gears import (
    BASE_RADIUS_RTOL,
    GIVEN,
    SIGN_HINT,
    Chain,
    NegativeBacklash,
    Stage,
    least_backlash,
)
from tolstack.kernel.layout import MAX_STAGES
from tolstack.materials import MATERIALS, Material
from tolstack.optimum import Cost
from tolstack.reference import reference_drive, reference_gearbox
from tolstack.results import RETURN_DIFFERENCE
from tolstack.sampling import EDGE, METHODS
from tolstack.simulate import GAP_POSITIONS, step_for, trace_channels
from tolstack.study import CASE_TOLERANCES, ExperimentSpec, Study, experiment_metrics
from tolstack.tolerance import Deviation
from tolstack.train import DriveTrain, element_names
from tolstack.train import elements as elements_of

_DRIVE_KEYS = (
    "name",
    "override",
    "stages",
    "shafts",
    "motor",
    "load",
    "bearing_stiffness",
    "bearing_damping_ratio",
    "bearings",
)
_GEARBOX_KEYS = _DRIVE_KEYS[2:]  # the keys of a drive described by its stages
_STAGE_NEEDS = "module, teeth, face_width, thickness.driving/driven and centre_distance"
_PAIRS = ("teeth", "mass", "inertia", "base_radius")  # a stage's [driving, driven] pairs
_STAGE_KEYS = (
    "module",
    "teeth",
    "face_width",
    "pressure_angle",
    "materials",
    "thickness",
    "centre_distance",
    "mesh_damping_ratio",
    *GIVEN,
)
_END_KEYS = ("inertia", "viscous_friction", "coulomb_friction")
_PART_KEYS = {
    Stage: _STAGE_KEYS,
    Shaft: ("diameter", "length", "stiffness", "material", "damping_ratio", "damping"),
    Motor: _END_KEYS,
    Load: _END_KEYS,
}
_ENDS = {"motor": Motor, "load": Load}
_MATERIAL_TABLE = "{name, density, youngs_modulus, poisson_ratio}"
ZERO = Deviation(0.0, 0.0)
EXPERIMENT_TYPES = {
    "torque_pulse": TorquePulse,
    "speed_startup": SpeedStartup,
    "custom": Experiment,
}
_TOP = (
    "name",
    "description",
    "drive",
    "inputs",
    "experiments",
    "sampling",
    "run",
    "outputs",
    "analyses",
)
_DEVIATION_KEYS = ("upper", "lower", "limit", "distribution", "sigma_level", "mean_shift")
NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")  # experiment (they name files) and class names
# an experiment's keys that must be > 0, and the fields of SpeedStartup by the key a
# study gives them
_POSITIVE = ("duration", "output_dt")
_STUDY_KEYS = {"motor_speed": "omega", "load_torque_constant": "load_torque"}
MAX_REALIZATION_STEPS = 1e15  # about a year at the benchmark's 30 M realization-steps/s
MAX_BAND_UM = 1e4  # a cost model's widest band [µm], 10 mm: beyond any gear tolerance
MAX_SOBOL_SAMPLES = 2**20  # base samples: (d + 2) 2^20 chain evaluations, gigabytes
_POSITIONS = ", ".join((*GAP_POSITIONS, "sampled"))


class StudyError(ValueError):
    """Every mistake of a study file, one line each."""


def load_study(path) -> Study:
    """Read and validate a study file; raise :class:`StudyError` listing every mistake.

    Everything is checked before anything runs: types, ranges, names, the train's rules
    at the ends of each sampled band, the backlash the tolerances can give, the timing
    of the experiments, the outputs and specs, and the size of the run.
    """
    path = Path(check.path("path", path))
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise StudyError(f"{path}: a folder, not a study file.") from None
    except FileNotFoundError:
        raise StudyError(f"{path}: no such study file.") from None
    except OSError as exc:
        raise StudyError(f"{path}: cannot be read ({exc.strerror}).") from None
    errors = _Errors(path)
    try:
        doc = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: not a TOML file: {exc}") from None
    for key in doc:
        if key not in _TOP:
            errors.add(key, doc[key], f"unknown key; known: {', '.join(_TOP)}")
    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name.strip():
        errors.add("name", name, "must be a non-empty string")
    if not isinstance(doc.get("description", ""), str):
        errors.add("description", doc["description"], "must be a string")
    chain, train, drive_written, given = _drive(doc.get("drive", {}), errors)
    chain, parameters, written = _inputs(doc.get("inputs", {}), chain, train, drive_written, errors)
    experiments, measures = _experiments(doc.get("experiments", []), train, errors)
    sampling = _sampling(doc.get("sampling", {}), errors)
    run = _table(doc.get("run", {}), "run", ("chunk", "step", "step_tolerance"), errors)
    chunk = errors.integer("run.chunk", run.get("chunk", 32), 1)
    step, step_tolerance = _step(run, errors)
    outputs = _table(doc.get("outputs", {}), "outputs", ("traces", "trace_realizations"), errors)
    traces = errors.listof("outputs.traces", outputs.get("traces", []), 'channels, e.g. ["theta5"]')
    known = trace_channels(train.stages)
    for i, channel in enumerate(traces):
        if not isinstance(channel, str) or channel not in known:
            rule = f"must be a channel of the drive: {', '.join(known)}"
            errors.add(f"outputs.traces[{i}]", channel, rule)
    trace_realizations = errors.integer(
        "outputs.trace_realizations", outputs.get("trace_realizations", 0), 0
    )
    analyses, classes_written = _analyses(
        doc.get("analyses", {}), chain, written, measures, sampling["method"], errors
    )
    errors.raise_any()
    study = Study(
        path=path,
        digest=hashlib.sha256(raw).hexdigest(),
        name=name,
        chain=chain,
        train=train,
        parameters=parameters,
        experiments=tuple(experiments),
        chunk=chunk,
        step=step,
        step_tolerance=step_tolerance,
        traces=tuple(traces),
        trace_realizations=trace_realizations,
        analyses=analyses,
        given=given,
        **sampling,
    )
    _check_size(study, errors)
    errors.raise_any()
    _check_class_size(study, errors)
    _check_sampled_backlash(study, written, classes_written, errors)
    errors.raise_any()
    return study


def _step(run: dict, errors) -> tuple:
    """``[run] step`` (None when left out, "auto" or seconds) and ``step_tolerance``."""
    step = run.get("step")
    if step is not None and step != "auto":
        if isinstance(step, bool) or not isinstance(step, int | float) or not step > 0:
            errors.add("run.step", step, 'must be "auto" or a step in seconds > 0')
            step = None
        else:
            step = float(step)
    tolerance = run.get("step_tolerance", 1e-3)
    if "step_tolerance" in run and step != "auto":
        errors.add("run.step_tolerance", tolerance, 'is read only with step = "auto"')
    elif isinstance(tolerance, bool) or not isinstance(tolerance, int | float):
        errors.add("run.step_tolerance", tolerance, "must be a number in (0, 1)")
    elif not 0 < tolerance < 1:
        errors.add("run.step_tolerance", tolerance, "must be a number in (0, 1)")
    return step, float(tolerance) if isinstance(tolerance, int | float) else 1e-3


class _Errors:
    """Collects ``key.path = value: rule`` lines of one file."""

    def __init__(self, path):
        self.path = path
        self.lines = []

    def add(self, key, value, rule):
        self.lines.append(f"{self.path}: `{key}` = {value!r}: {rule}")

    def missing(self, key, rule):
        self.lines.append(f"{self.path}: `{key}`: {rule}")

    def wrap(self, key, exc: ValueError, rename=None):
        """A ValueError of a tolstack constructor (``"`field` = value: rule."``) with
        the key path put in front of its field (renamed by ``rename`` to the key the
        study file gives it)."""
        match = re.match(r"`(\w+(?:\[\d+\])?)`(.*)", str(exc), re.S)
        if match:
            field = (rename or {}).get(match[1], match[1])
            self.lines.append(f"{self.path}: `{key}.{field}`{match[2]}")
        else:
            self.lines.append(f"{self.path}: `{key}`: {exc}")

    def integer(self, key, value, minimum, maximum=None):
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.add(key, value, f"must be a whole number >= {minimum}")
            return minimum
        if maximum is not None and value > maximum:
            self.add(key, value, f"must be a whole number <= {maximum}")
            return minimum
        return value

    def number(self, key, value, positive=False):
        """``value`` as a float, or None after an error: a finite number (> 0 if
        ``positive``)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.add(key, value, "must be a number")
        elif not math.isfinite(value):
            self.add(key, value, "must be finite")
        elif positive and value <= 0:
            self.add(key, value, "must be > 0")
        else:
            return float(value)
        return None

    def numbers(self, key, value, count, rule):
        """``value`` as a list of ``count`` finite numbers, or None after an error."""
        if (
            isinstance(value, list)
            and len(value) == count
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            and all(math.isfinite(v) for v in value)
        ):
            return [float(v) for v in value]
        self.add(key, value, rule)
        return None

    def listof(self, key, value, what) -> list:
        """``value`` if it is a list, else one error (not one per character) and []."""
        if isinstance(value, list):
            return value
        self.add(key, value, f"must be a list of {what}")
        return []

    def name(self, key, value, why="") -> bool:
        """Whether ``value`` is an identifier (letters, digits, ``_`` and ``-``)."""
        if isinstance(value, str) and NAME.fullmatch(value):
            return True
        self.add(key, value, f"must be a name of 1 to 64 letters, digits, _ and -{why}")
        return False

    def raise_any(self):
        if self.lines:
            count = len(self.lines)
            raise StudyError(
                f"{count} mistake{'s' * (count > 1)} in the study file:\n" + "\n".join(self.lines)
            )


def _table(value, key, allowed, errors) -> dict:
    if not isinstance(value, dict):
        errors.add(key, value, "must be a table")
        return {}
    for k in value:
        if k not in allowed:
            errors.add(f"{key}.{k}", value[k], f"unknown key; known: {', '.join(allowed)}")
    return {k: v for k, v in value.items() if k in allowed}


def _fits(kind: str, value) -> str | None:
    """The rule a ``drive.override`` value of a DriveTrain field annotated ``kind``
    breaks, or None."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if kind.startswith("np.ndarray"):
        ok = isinstance(value, list) and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        )
        return None if ok else "must be a list of numbers, one per element"
    if kind == "int":
        return None if number and isinstance(value, int) else "must be a whole number"
    if kind == "float":
        return None if number else "must be a number"
    return None if isinstance(value, str) else "must be a string"


def _drive(table, errors):
    """The study's gearbox (``[drive]``) as its chain and train with the overrides, and
    the key paths of the tolerances its stages gave (see :func:`_with_tolerances`)."""
    table = _table(table, "drive", _DRIVE_KEYS, errors)
    box, written = _gearbox(table, errors)
    if box is None:  # its mistakes are listed; the reference stands in for the checks after
        box, written = reference_gearbox(), {}
    try:
        train = box.train()
    except ValueError as exc:
        errors.wrap("drive", exc)
        train = reference_drive()
    given = list(box.given)
    kinds = {f.name: f.type for f in dataclasses.fields(DriveTrain)}
    for key, value in _table(table.get("override", {}), "drive.override", kinds, errors).items():
        rule = _fits(kinds[key], value) or _against_geometry(key, value, train)
        if rule:
            errors.add(f"drive.override.{key}", value, rule)
            continue
        try:
            train = train.replace(**{key: value})
        except (ValueError, TypeError) as exc:
            errors.wrap("drive.override", exc)
        given.append(f"drive.override.{key}")
    return box.chain, train, written, tuple(given)


def _against_geometry(key, value, train) -> str | None:
    """The rule an override of ``pinion_teeth`` or ``base_radius`` breaks when it is
    not the stages' geometry (the return difference and the gaps come from that), or
    None."""
    derived = {"pinion_teeth": train.pinion_teeth, "base_radius": train.base_radius}.get(key)
    if derived is None or len(value) != derived.size:
        return None
    if np.allclose(value, derived, rtol=BASE_RADIUS_RTOL, atol=0.0):
        return None
    what = "pinion teeth" if key == "pinion_teeth" else "m z cos(alpha) / 2 [m]"
    return (
        f"must be the stages' {what}, {[float(f'{v:.6g}') for v in derived]}: the return "
        "difference and the gaps come from the stages' geometry; change it in "
        "[[drive.stages]] instead"
    )


def _gearbox(table, errors):
    """The gearbox of ``[drive]`` and the tolerances its stages gave; None after a
    mistake."""
    if "stages" not in table:
        name = table.get("name", "reference")
        if name != "reference":
            errors.add(
                "drive.name",
                name,
                "must be 'reference' (tolstack.reference_gearbox()), or "
                "describe the drive with [[drive.stages]]",
            )
        for key in _GEARBOX_KEYS:
            if key in table:
                errors.add(f"drive.{key}", table[key], "only with [[drive.stages]]")
        return reference_gearbox(), {}
    if "name" in table:
        errors.add("drive.name", table["name"], "give either name or [[drive.stages]], not both")
    mistakes = len(errors.lines)
    items = errors.listof("drive.stages", table["stages"], "tables [[drive.stages]]")
    if not 1 <= len(items) <= MAX_STAGES:
        errors.missing("drive.stages", f"{len(items)} stages: must be 1 to {MAX_STAGES}")
    stages, written = [], {}
    for k, item in enumerate(items):
        stage, written[k] = _stage(item, f"drive.stages[{k}]", errors)
        stages.append(stage)
    shafts = errors.listof("drive.shafts", table.get("shafts", []), "tables [[drive.shafts]]")
    if len(shafts) != len(items) + 1:
        errors.missing(
            "drive.shafts",
            f"{len(shafts)} [[drive.shafts]]: must be {len(items) + 1} for {len(items)} stages "
            "(motor to gear 1, between the stages, output)",
        )
    shafts = [_part(t, f"drive.shafts[{j}]", Shaft, errors) for j, t in enumerate(shafts)]
    ends = [_part(table.get(k), f"drive.{k}", kind, errors) for k, kind in _ENDS.items()]
    bearings = _bearings(table, len(items), errors)
    if len(errors.lines) > mistakes:
        return None, {}
    try:
        box = Gearbox(stages, shafts, *ends, **bearings)
    except ValueError as exc:
        errors.wrap("drive", exc)
        return None, {}
    return box, written


def _stage(item, key, errors):
    """A ``[[drive.stages]]`` table as a Stage (None after a mistake), and the key
    paths of its tolerances."""
    item = dict(_table(item, key, _STAGE_KEYS, errors))
    for k in ("module", "teeth", "face_width", "thickness", "centre_distance"):
        if k not in item:
            errors.missing(f"{key}.{k}", f"missing: a stage needs {_STAGE_NEEDS}")
            return None, {}
    mistakes = len(errors.lines)
    sides = _table(item.pop("thickness"), f"{key}.thickness", ("driving", "driven"), errors)
    written = {}
    for slot, side in enumerate(("driving", "driven")):
        if side not in sides:
            errors.missing(f"{key}.thickness.{side}", "missing: {upper, lower} µm")
            continue
        where = f"{key}.thickness.{side}"
        written[slot] = (where, sides[side], _deviation(sides[side], where, ZERO, errors))
    centre = item.pop("centre_distance")
    where = f"{key}.centre_distance"
    written[2] = (where, centre, _deviation(centre, where, ZERO, errors))
    if "materials" in item:
        item["materials"] = _materials(item["materials"], f"{key}.materials", errors)
    if len(errors.lines) > mistakes:
        return None, {}
    thickness = (written[0][2], written[1][2])
    alpha = item.get("pressure_angle", 20.0)
    least = least_backlash(alpha if _real(alpha) else 20.0, thickness, written[2][2])
    if least < 0:
        where, value = _stage_key(written, key)
        lows = ", ".join(f"{d.lower:g}" for *_, d in written.values())
        errors.add(
            where,
            value,
            f"the stage's lower limits ({lows} µm) give a backlash of {least:.3g} µm < 0: the "
            f"teeth would interfere. {SIGN_HINT} In a study file write the standards' "
            "upper = -20, lower = -45 as upper = 45, lower = 20.",
        )
        return None, {}
    stage = _part(item, key, Stage, errors, thickness=thickness, centre_distance=written[2][2])
    return stage, written


def _materials(value, key, errors):
    """A stage's ``materials``: one for both gears, or ``[driving, driven]``."""
    if isinstance(value, list):
        if len(value) != 2:
            errors.add(key, value, "must be one material, or two [driving, driven]")
            return None
        return tuple(_material(v, f"{key}[{i}]", errors) for i, v in enumerate(value))
    return _material(value, key, errors)


def _material(value, key, errors) -> Material | None:
    """A material by name (:data:`~tolstack.materials.MATERIALS`) or as a table."""
    if isinstance(value, str):
        if value in MATERIALS:
            return MATERIALS[value]
        known = ", ".join(MATERIALS)
        errors.add(key, value, f"unknown material; known: {known}, or a table {_MATERIAL_TABLE}")
        return None
    if not isinstance(value, dict):
        errors.add(key, value, f"must be a material's name or a table {_MATERIAL_TABLE}")
        return None
    for k in ("density", "youngs_modulus", "poisson_ratio", "shear_modulus"):
        if k in value and errors.number(f"{key}.{k}", value[k]) is None:
            return None
    try:
        return Material.from_table(value)
    except ValueError as exc:
        errors.wrap(key, exc)
        return None


def _part(item, key, kind, errors, **more):
    """The table ``item`` as a ``kind`` (Stage, Shaft, Motor or Load) with ``more``;
    None after a mistake, each named by its key path."""
    if item is None:
        errors.missing(key, f"missing: [{key}] with its inertia [kg m^2]")
        return None
    mistakes, values = len(errors.lines), {}
    for k, value in _table(item, key, _PART_KEYS[kind], errors).items():
        if kind is Stage and k in _PAIRS:
            rule = "must be a pair [driving, driven] of numbers"
            value = errors.numbers(f"{key}.{k}", value, 2, rule)
        elif k == "material":
            value = _material(value, f"{key}.{k}", errors)
        elif k != "materials":  # read by _materials
            value = errors.number(f"{key}.{k}", value)
        values[k] = value
    if len(errors.lines) > mistakes:
        return None
    try:
        return kind(**values, **more)
    except ValueError as exc:
        errors.wrap(key, exc)
        return None


def _bearings(table, stages: int, errors) -> dict:
    """``bearing_stiffness`` and ``bearing_damping_ratio`` of each gear: those of
    ``[drive.bearings.gearK]`` where given, else the drive's (one for every gear)."""
    drive = {
        "stiffness": table.get("bearing_stiffness"),
        "damping_ratio": table.get("bearing_damping_ratio", BEARING_DAMPING_RATIO),
    }
    for k, value in drive.items():
        if value is not None:
            errors.number(f"drive.bearing_{k}", value, positive=k == "stiffness")
    gears = element_names(stages)["gear"]
    per_gear = _table(table.get("bearings", {}), "drive.bearings", gears, errors)
    values = {k: [] for k in drive}
    for gear in gears:
        spec = _table(per_gear.get(gear, {}), f"drive.bearings.{gear}", tuple(drive), errors)
        for k, value in drive.items():
            if k in spec:
                value = spec[k]
                errors.number(f"drive.bearings.{gear}.{k}", value, positive=k == "stiffness")
            values[k].append(value)
    if None in values["stiffness"]:
        errors.missing(
            "drive.bearing_stiffness",
            "missing: the bearings' stiffness [N/m], for every gear or per gear under "
            "[drive.bearings.gearK]",
        )
    return {f"bearing_{k}": v for k, v in values.items()}


def _side(spec: dict, side: str) -> str:
    """The key the study file gave a band's ``side`` ("upper" or "lower") with."""
    return "limit" if "limit" in spec else side


def _deviation(table, key, base: Deviation, errors) -> Deviation:
    table = _table(table, key, _DEVIATION_KEYS, errors)
    rename = {}
    if "limit" in table:
        if "upper" in table or "lower" in table:
            errors.add(f"{key}.limit", table["limit"], "give either limit or upper/lower")
        limit = table.pop("limit")
        if isinstance(limit, bool) or not isinstance(limit, int | float):
            errors.add(f"{key}.limit", limit, "must be a number")
        elif not limit >= 0:
            errors.add(f"{key}.limit", limit, "must be >= 0 (the band is ±limit µm)")
        else:
            table["upper"], table["lower"] = limit, -limit
            rename = {"upper": "limit", "lower": "limit"}
    for k in ("upper", "lower", "sigma_level", "mean_shift"):
        if k in table and (isinstance(table[k], bool) or not isinstance(table[k], int | float)):
            errors.add(f"{key}.{k}", table.pop(k), "must be a number")
    if "distribution" in table and not isinstance(table["distribution"], str):
        errors.add(f"{key}.distribution", table.pop("distribution"), "must be a string")
    try:
        return dataclasses.replace(base, **table)
    except ValueError as exc:
        errors.wrap(key, exc, rename)
        return base


def _with_tolerances(chain: Chain, table: dict, key: str, errors, inherited=None):
    """``chain`` with the deviations of ``table``'s ``thickness.gearK`` and
    ``centre_distance.stageK`` tables put over its own (missing keys keep the chain's
    values); mistakes go to ``errors`` under ``key``.

    Returns the chain and, per stage (0-based) and deviation (0, 1: the gears' thickness,
    2: the centre distance), the ``(key path, table, deviation)`` the file gave it with
    (here, or in ``inherited`` where ``table`` keeps the chain's), to name in messages.
    """
    stages = [[*s.thickness, s.centre_distance] for s in chain.stages]
    written = {k: dict((inherited or {}).get(k, {})) for k in range(len(stages))}

    def put(k, slot, where, spec):
        stages[k][slot] = _deviation(spec, where, stages[k][slot], errors)
        written[k][slot] = (where, spec, stages[k][slot])

    names = element_names(len(stages))
    gears = names["gear"]
    for gear, spec in _table(table.get("thickness", {}), f"{key}.thickness", gears, errors).items():
        g = gears.index(gear)
        put(g // 2, g % 2, f"{key}.thickness.{gear}", spec)
    for name, spec in _table(
        table.get("centre_distance", {}), f"{key}.centre_distance", names["stage"], errors
    ).items():
        put(names["stage"].index(name), 2, f"{key}.centre_distance.{name}", spec)
    result = []
    for k, (s, (t1, t2, centre)) in enumerate(zip(chain.stages, stages, strict=True)):
        least = least_backlash(s.pressure_angle, (t1, t2), centre)
        if least < 0:
            lows = ", ".join(f"{d.lower:g}" for d in (t1, t2, centre))
            where, value = _stage_key(written[k], key)
            errors.add(
                where,
                value,
                f"stage {k + 1}'s lower limits ({lows} µm) give a backlash of {least:.3g} µm "
                f"< 0: the teeth would interfere. {SIGN_HINT} In a study file write the "
                "standards' upper = -20, lower = -45 as upper = 45, lower = 20.",
            )
            result.append(s)
            continue
        result.append(dataclasses.replace(s, thickness=(t1, t2), centre_distance=centre))
    return Chain(result), written


def _stage_key(written: dict, default: str):
    """The key path and value of a stage's deviation with the lowest lower limit, of
    those the study file gave (``default`` when it gave none)."""
    if not written:
        return default, None
    where, spec, _ = min(written.values(), key=lambda w: w[2].lower)
    side = _side(spec, "lower")
    return f"{where}.{side}", spec.get(side)


def _inputs(table, chain, train, drive_written, errors):
    """The study's tolerances over those of its drive's ``chain`` and its sampled
    physical parameters (``[inputs]``)."""
    elements = elements_of(len(chain.stages))
    table = _table(table, "inputs", ("thickness", "centre_distance", *elements), errors)
    chain, written = _with_tolerances(chain, table, "inputs", errors, drive_written)
    parameters, keys = {}, {}
    for name in elements:
        for element, spec in _table(
            table.get(name, {}), f"inputs.{name}", elements[name], errors
        ).items():
            key = f"inputs.{name}.{element}"
            if getattr(train, name).ndim != 1:
                errors.add(key, element, "the drive's value must be one row")
                continue
            mistakes = len(errors.lines)
            deviation = _deviation(spec, key, Deviation(0.0, 0.0), errors)
            index = (name, elements[name].index(element))
            if deviation.lower <= -100.0:
                side = _side(spec, "lower")
                errors.add(f"{key}.{side}", spec.get(side), "must be > -100 (% of nominal)")
            elif len(errors.lines) == mistakes:
                keys[index] = (key, spec)
            parameters[index] = deviation
    _check_ranges(train, parameters, keys, len(chain.stages), errors)
    return chain, parameters, written


def _break(train: DriveTrain, percents: dict) -> str | None:
    """The rule ``train`` breaks with the parameters ``(field, index)`` of ``percents``
    changed by that many % of nominal, or None."""
    changes = {}
    for (name, index), percent in percents.items():
        value = changes.setdefault(name, np.array(getattr(train, name), dtype=float))
        value[index] *= 1.0 + percent / 100.0
    try:
        train.replace(**changes)
    except ValueError as exc:
        return str(exc)
    return None


def _check_ranges(train, parameters, keys, stages, errors) -> None:
    """Each sampled physical parameter against the train's rules at both ends of its
    band (for an unbounded normal law, at the quantiles the plan can reach:
    :data:`tolstack.sampling.EDGE`), and each stage's single and double contact
    stiffness together at their opposite ends."""
    ends = {i: parameters[i].quantile(np.array([EDGE, 1.0 - EDGE])) for i in keys}

    def report(index, side, problem, given=""):
        key, spec = keys[index]
        d = parameters[index]
        at = ends[index][int(side == "upper")]
        where = f"at {at:+.4g} %"
        if d.distribution == "normal" and d.band:
            where = (
                f"the normal law reaches {at:+.4g} % at the plan's extreme quantile "
                "(tolstack.sampling.EDGE; distribution = 'truncated_normal' stays in the band)"
            )
        key_side = _side(spec, side)
        errors.add(f"{key}.{key_side}", spec.get(key_side), f"{where}{given}: {problem}")

    for index in keys:
        for side in ("lower", "upper"):
            at = ends[index][int(side == "upper")]
            problem = _break(train, {index: at})
            if problem:
                report(index, side, problem)
    for s in range(stages):
        single, double = ("mesh_stiffness_single", s), ("mesh_stiffness_double", s)
        if single in ends and double in ends:
            problem = _break(train, {single: ends[single][1], double: ends[double][0]})
            if problem:
                given = f", with `{keys[single][0]}` at {ends[single][1]:+.4g} %"
                report(double, "lower", problem, given)


def _gap_position(key, value, backlash_model, errors):
    """An experiment's ``gap_position``: None (left out: centred, or the back flank of
    the paper's backlash model), a name, "sampled" or a fraction in [-1, 1]."""
    if backlash_model == "paper" and value not in (None, "back"):
        errors.add(
            key,
            value,
            "must be 'back' (or left out) with drive.override.backlash_model 'paper', whose "
            "teeth start on the back flank",
        )
        return None
    if value is None or isinstance(value, str) and value in (*GAP_POSITIONS, "sampled"):
        return value
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if number and math.isfinite(value) and -1.0 <= value <= 1.0:
        return float(value)
    errors.add(key, value, f"must be one of {_POSITIONS}, or a number in [-1, 1]")
    return None


def _experiment_value(key, field, annotation, value, errors):
    """A study file's ``value`` of an experiment's ``field`` (annotated ``annotation``)
    as the constructor takes it, or None after an error under ``key``."""
    if annotation == "tuple[float, float]":
        pair = errors.numbers(key, value, 2, "must be [start, end] in s")
        if pair is None:
            return None
        if not pair[1] > pair[0]:
            errors.add(key, value, "must be [start, end] with end > start (s)")
            return None
        return tuple(pair)
    if annotation == "tuple[Step, ...]":
        steps = []
        for j, step in enumerate(errors.listof(key, value, "steps [t0, h0, t1, h1]")):
            four = errors.numbers(
                f"{key}[{j}]", step, 4, "must be [t0, h0, t1, h1] (s, N m, s, N m)"
            )
            if four is None:
                return None
            try:
                steps.append(Step(*four))
            except ValueError as exc:
                errors.wrap(f"{key}[{j}]", exc)
                return None
        return tuple(steps) if isinstance(value, list) else None
    if annotation == "str":
        if isinstance(value, str):
            return value
        errors.add(key, value, "must be a string")
        return None
    return errors.number(key, value, positive=field in _POSITIVE)


def _experiment(key, kind, item, errors) -> Experiment | None:
    """The experiment of type ``kind`` that the table ``item`` describes, or None."""
    fields = inspect.signature(EXPERIMENT_TYPES[kind]).parameters
    values, ok = {}, True
    for k, value in item.items():
        if k not in fields:
            known = ", ".join(("name", "type", "gap_position", *fields))
            errors.add(f"{key}.{k}", value, f"unknown key for type {kind!r}; known: {known}")
            ok = False
            continue
        values[k] = _experiment_value(f"{key}.{k}", k, fields[k].annotation, value, errors)
        ok = ok and values[k] is not None
    for k, field in fields.items():
        if field.default is inspect.Parameter.empty and k not in item:
            errors.missing(f"{key}.{k}", f"missing: type {kind!r} needs it")
            ok = False
    if not ok:
        return None
    try:
        return EXPERIMENT_TYPES[kind](**values)
    except ValueError as exc:
        errors.wrap(key, exc, _STUDY_KEYS)
        return None


def _experiments(items, train, errors):
    """The experiments, and what each one the file names measures (None where its type
    is unknown), valid or not, so that the outputs are not blamed for its mistakes."""
    specs, names, measures = [], set(), {}
    if not isinstance(items, list) or not items:
        errors.add("experiments", items, "must be a non-empty array of tables [[experiments]]")
        return specs, measures
    for i, item in enumerate(items):
        key = f"experiments[{i}]"
        if not isinstance(item, dict):
            errors.add(key, item, "must be a table")
            continue
        item = dict(item)
        name = item.pop("name", f"experiment{i + 1}")
        if errors.name(f"{key}.name", name, " (it names files)") and name in names:
            errors.add(f"{key}.name", name, "must be unique")
        names.add(str(name))
        kind = item.pop("type", "custom")
        position = _gap_position(
            f"{key}.gap_position", item.pop("gap_position", None), train.backlash_model, errors
        )
        if not isinstance(kind, str) or kind not in EXPERIMENT_TYPES:
            errors.add(f"{key}.type", kind, f"must be one of {', '.join(EXPERIMENT_TYPES)}")
            measures[str(name)] = None
            continue
        measures[str(name)] = experiment_metrics(EXPERIMENT_TYPES[kind], train.stages)
        experiment = _experiment(key, kind, item, errors)
        if experiment is not None:
            specs.append(ExperimentSpec(name, kind, experiment, position))
    return specs, measures


def _sampling(table, errors) -> dict:
    table = _table(table, "sampling", ("method", "n", "seed", "cases"), errors)
    method = table.get("method", "lhs")
    plans = (*METHODS, "saltelli", "cases")
    if method not in plans:
        errors.add("sampling.method", method, f"must be one of {', '.join(plans)}")
    seed = errors.integer("sampling.seed", table.get("seed", 0), 0)
    cases, names = [], set()
    items = errors.listof("sampling.cases", table.get("cases", []), "tables [[sampling.cases]]")
    if method == "cases" and not items:
        errors.add("sampling.cases", items, "method 'cases' needs [[sampling.cases]] tables")
    for i, case in enumerate(items):
        case = _table(case, f"sampling.cases[{i}]", ("name", "tolerances"), errors)
        name = case.get("name", f"case{i + 1}")
        if not isinstance(name, str) or not name.strip():
            errors.add(f"sampling.cases[{i}].name", name, "must be a non-empty string")
        elif name in names:
            errors.add(f"sampling.cases[{i}].name", name, "must be unique")
        names.add(str(name))
        if case.get("tolerances", "centre") not in CASE_TOLERANCES:
            errors.add(
                f"sampling.cases[{i}].tolerances",
                case.get("tolerances"),
                f"must be one of {', '.join(CASE_TOLERANCES)}",
            )
        cases.append({"name": str(name), "tolerances": case.get("tolerances", "centre")})
    n = 0 if method == "cases" else errors.integer("sampling.n", table.get("n", 256), 2)
    if method == "saltelli" and n & (n - 1):
        errors.add(
            "sampling.n",
            n,
            "must be a power of two for method 'saltelli' "
            "(the base sample; the study runs n (d + 2) realizations)",
        )
    if method == "sobol" and n & (n - 1):
        errors.add(
            "sampling.n", n, "must be a power of two for method 'sobol' (balanced only there)"
        )
    return {"method": method, "n": n, "seed": seed, "cases": tuple(cases)}


def _analyses(table, chain, written, metrics, method, errors):
    """Validate ``[analyses]``; mistakes go to ``errors`` with their key paths. Returns
    the analyses and, per class, the deviations it gave (see :func:`_with_tolerances`).
    ``method`` is the study's sampling method, which the class runs share."""
    table = _table(table, "analyses", ANALYSES_KEYS, errors)
    realizations = errors.integer(
        "analyses.class_realizations", table.get("class_realizations", CLASS_REALIZATIONS), 2
    )
    if method == "sobol" and realizations & (realizations - 1):
        errors.add(
            "analyses.class_realizations",
            realizations,
            "must be a power of two for sampling method 'sobol' (the class runs share it)",
        )
    costs = _costs(table.get("costs", {}), chain, errors)
    seed = errors.integer("analyses.seed", table.get("seed", 0), 0, SALIB_SEEDS - 1)
    n = errors.integer(
        "analyses.sobol_samples", table.get("sobol_samples", 1024), 2, MAX_SOBOL_SAMPLES
    )
    if n & (n - 1):
        errors.add("analyses.sobol_samples", n, "must be a power of two")
    second = table.get("second_order", False)
    if not isinstance(second, bool):
        errors.add("analyses.second_order", second, "must be true or false")

    def check_output(key, output):
        if output == RETURN_DIFFERENCE:
            return
        experiment, _, metric = str(output).partition(".")
        if not isinstance(output, str) or experiment not in metrics:
            known = ", ".join(metrics) or "none"
            errors.add(
                key,
                output,
                f"must be '{RETURN_DIFFERENCE}' or '<experiment>.<metric>' (experiments: {known})",
            )
        elif metrics[experiment] is not None and metric not in metrics[experiment]:
            known = ", ".join(metrics[experiment])
            errors.add(key, output, f"unknown metric of {experiment!r}; known: {known}")

    outputs = errors.listof("analyses.outputs", table.get("outputs", []), "output names")
    for i, output in enumerate(outputs):
        check_output(f"analyses.outputs[{i}]", output)
    specs = []
    for i, item in enumerate(errors.listof("analyses.specs", table.get("specs", []), "tables")):
        key = f"analyses.specs[{i}]"
        item = _table(item, key, ("output", "max", "min", "level"), errors)
        output = item.get("output")
        check_output(f"{key}.output", output)
        if ("max" in item) == ("min" in item):
            errors.add(key, item, "give exactly one of max and min")
            continue
        level = item.get("level", 99.73)
        bad_level = isinstance(level, bool) or not isinstance(level, int | float)
        if bad_level or not 0 < level < 100:
            errors.add(f"{key}.level", level, "must be a percentage in (0, 100)")
        side = "max" if "max" in item else "min"
        limit = errors.number(f"{key}.{side}", item[side])
        if limit is None or bad_level or not 0 < level < 100:
            continue
        specs.append(Spec(str(output), limit, side == "max", float(level)))
    classes, classes_written, names = [], [], set()
    for i, item in enumerate(errors.listof("analyses.classes", table.get("classes", []), "tables")):
        key = f"analyses.classes[{i}]"
        item = _table(item, key, ("name", "cost", "thickness", "centre_distance"), errors)
        name = item.get("name", f"class{i + 1}")
        if errors.name(f"{key}.name", name) and name in names:
            errors.add(f"{key}.name", name, "must be unique")
        elif costs and name == OPTIMUM:
            errors.add(f"{key}.name", name, "names the cheapest bands of [analyses.costs]")
        names.add(str(name))
        cost = item.get("cost", 1.0)
        if errors.number(f"{key}.cost", cost) is not None and cost < 0:
            errors.add(f"{key}.cost", cost, "must be a number >= 0")
        class_chain, given = _with_tolerances(chain, item, key, errors, written)
        cost = float(cost) if _real(cost) and cost >= 0 else 1.0  # 1 after an error, reported
        classes.append(ToleranceClass(str(name) or f"class{i + 1}", cost, class_chain))
        classes_written.append(given)
    analyses = {
        "seed": seed,
        "sobol_samples": n,
        "second_order": bool(second),
        "outputs": list(outputs) or None,
        "specs": specs,
        "classes": classes,
        "class_realizations": realizations,
        "costs": costs,
    }
    return analyses, classes_written


def _cost_keys(chain: Chain) -> dict[str, str]:
    """The study file's key of each tolerance (``thickness.gearK``,
    ``centre_distance.stageK``) -> its name in the chain."""
    keys = {}
    for name in chain.tolerance_names():
        parts = name.split(".")
        keys[f"thickness.{parts[1]}" if len(parts) == 3 else f"centre_distance.{parts[0]}"] = name
    return keys


def _costs(table, chain, errors) -> dict:
    """``[analyses.costs]``: tolerance name -> its :class:`~tolstack.optimum.Cost`, the
    model ``a + b / band`` (``a`` >= 0, ``b`` > 0) over the band widths ``band =
    [narrowest, widest]`` µm (default 1 µm to twice the study's band)."""
    keys = _cost_keys(chain)
    laws = dict(zip(chain.tolerance_names(), chain.deviations(), strict=True))
    costs = {}
    groups = _table(table, "analyses.costs", ("thickness", "centre_distance"), errors)
    for group, items in groups.items():
        known = [k.split(".", 1)[1] for k in keys if k.startswith(f"{group}.")]
        for item, spec in _table(items, f"analyses.costs.{group}", known, errors).items():
            key = f"analyses.costs.{group}.{item}"
            spec = _table(spec, key, ("a", "b", "band"), errors)
            name = keys[f"{group}.{item}"]
            cost = _cost(key, spec, laws[name], errors)
            if cost is not None:
                costs[name] = cost
    return {name: costs[name] for name in laws if name in costs}  # in the chain's order


def _cost(key, spec, deviation, errors) -> Cost | None:
    """One tolerance's cost model, or None after an error under ``key``."""
    values = {}
    for k, positive in (("a", False), ("b", True)):
        if k not in spec:
            errors.missing(f"{key}.{k}", "missing: the cost model a + b / band needs it")
            continue
        values[k] = errors.number(f"{key}.{k}", spec[k], positive=positive)
        if values[k] is not None and values[k] < 0:
            errors.add(f"{key}.{k}", spec[k], "must be a number >= 0")
            values[k] = None
    if "band" in spec:
        band = errors.numbers(
            f"{key}.band", spec["band"], 2, "must be [narrowest, widest] band width in µm"
        )
        if band is not None and not 1 <= band[0] <= band[1] <= MAX_BAND_UM:
            errors.add(
                f"{key}.band",
                spec["band"],
                f"must be [narrowest, widest] with 1 <= narrowest <= widest <= {MAX_BAND_UM:g} "
                "(µm; the optimum's bands are whole µm)",
            )
            band = None
    elif deviation.band > 0:
        band = [1.0, 2.0 * deviation.band]
    else:
        errors.missing(
            f"{key}.band", "the study's band is 0 µm: give band = [narrowest, widest] in µm"
        )
        band = None
    if band is None or None in (values.get("a"), values.get("b")):
        return None
    return Cost(values["a"], values["b"], band[0], band[1])


def _real(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return ""


def memory_bytes() -> int:
    """This machine's physical memory [bytes]."""
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _sample_bytes(study: Study, n: int) -> int:
    """Bytes of the sample table of ``n`` realizations: inputs, their deviations in µm
    and per stage the backlash, gaps and return differences."""
    return n * (2 * study.dimensions + 6 * study.stages + 2) * 8


def _steps(study: Study, experiment: Experiment) -> int:
    """RK4 steps of ``experiment`` at the study's step (``"auto"``: as ``stable_dt``,
    which the check can only lengthen); a step ``step_for`` refuses raises its error."""
    given = study.step if isinstance(study.step, float) else None
    dt = step_for(study.train, experiment, given)
    return experiment.output_points * round(experiment.output_dt / dt)


def _check_class_size(study: Study, errors) -> None:
    """Refuse class runs (``[analyses] class_realizations`` of each class through the
    dynamic specs' experiments) beyond the machine's memory or ``MAX_REALIZATION_STEPS``."""
    classes = len(study.analyses.get("classes", [])) + bool(study.analyses.get("costs"))
    names = dynamic_experiments(study)
    if not classes or not names:
        return
    n = study.analyses.get("class_realizations", CLASS_REALIZATIONS)
    work = sum(
        n * classes * _steps(study, s.experiment) for s in study.experiments if s.name in names
    )
    need = _sample_bytes(study, n)
    if need > memory_bytes() or work > MAX_REALIZATION_STEPS:
        errors.add(
            "analyses.class_realizations",
            n,
            f"{classes} class runs of {n:.3g} realizations need {work:.3g} realization-steps "
            f"and {_bytes(need)} of samples each, more than {MAX_REALIZATION_STEPS:.0e} or "
            f"this machine's {_bytes(memory_bytes())}: lower it",
        )


def _check_size(study: Study, errors) -> None:
    """Refuse a run that cannot fit: samples or one chunk's traces beyond this machine's
    memory, the kept traces beyond it, or more than ``MAX_REALIZATION_STEPS``."""
    memory = memory_bytes()
    realizations = study.realizations
    if _sample_bytes(study, realizations) > memory:
        errors.add(
            "sampling.n",
            study.n,
            f"{realizations:.3g} realizations need about "
            f"{_bytes(_sample_bytes(study, realizations))} "
            f"for their samples alone, more than this machine's {_bytes(memory)}: lower it",
        )
        return
    work, blame = 0, ("sampling.n", study.n, 0)
    for i, spec in enumerate(study.experiments):
        experiment, key = spec.experiment, f"experiments[{i}]"
        points = experiment.output_points + 1
        try:
            steps = _steps(study, experiment)
        except ValueError as exc:
            errors.add("run.step", study.step, str(exc).split(": ", 1)[1].rstrip("."))
            return
        channels = set(study.traces if study.trace_realizations else ())
        channels |= {experiment.response_channel(study.stages)} - {None}
        chunk = min(study.chunk, realizations) * len(channels) * points * 8
        kept = min(study.trace_realizations, realizations) * len(study.traces) * points * 8
        if chunk > memory:
            errors.add(
                f"{key}.duration",
                experiment.duration,
                f"one chunk's traces ({len(channels)} channels x {points:.3g} points x "
                f"{min(study.chunk, realizations)} realizations) need about {_bytes(chunk)}, "
                f"more than this machine's {_bytes(memory)}: shorten duration, raise "
                "output_dt or lower run.chunk",
            )
        elif kept > memory:
            errors.add(
                "outputs.trace_realizations",
                study.trace_realizations,
                f"the kept traces of {spec.name!r} need about {_bytes(kept)}, more than this "
                f"machine's {_bytes(memory)}: keep fewer, or fewer outputs.traces",
            )
        work += realizations * steps
        if steps > realizations and steps > blame[2]:
            blame = (f"{key}.duration", experiment.duration, steps)
    if work > MAX_REALIZATION_STEPS and not errors.lines:
        errors.add(
            blame[0],
            blame[1],
            f"the run needs {work:.3g} realization-steps ({realizations:.3g} realizations, "
            f"RK4 steps of the experiments), more than {MAX_REALIZATION_STEPS:.0e} (about a "
            "year at 30 M realization-steps/s): lower sampling.n or shorten the durations",
        )


def _check_sampled_backlash(study: Study, written, classes_written, errors) -> None:
    """Draw the study's samples and each class's Monte Carlo and refuse a negative
    backlash (normal tails reaching below zero), naming the stage's tolerance keys."""

    def report(exc: NegativeBacklash, given, default, what):
        where, value = _stage_key(given[exc.stage - 1], default)
        errors.add(
            where,
            value,
            f"{what} reaches a backlash of {exc.value:.3g} µm on stage {exc.stage} (sample "
            f"{exc.sample}): the tails of its normal laws pass zero backlash (the teeth would "
            "interfere); use distribution = 'truncated_normal', or a band further from zero",
        )

    try:
        study.samples()
    except NegativeBacklash as exc:
        report(exc, written, "inputs", "the study's sample")
        return  # the classes inherit the study's deviations: fix these first
    seed = study.analyses.get("seed", 0)
    for i, cls in enumerate(study.analyses.get("classes", [])):
        try:
            cls.chain.half_gaps(class_samples(cls.chain, seed))
        except NegativeBacklash as exc:
            report(exc, classes_written[i], f"analyses.classes[{i}]", f"class {cls.name!r}")
