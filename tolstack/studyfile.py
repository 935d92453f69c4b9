"""Study files: every reader of the TOML study file, from the raw text to a validated
:class:`~tolstack.study.Study`.

:func:`load_study` validates the whole file before anything runs and reports every
mistake at once, each with the file, the key path, the value and the rule.

.. code-block:: toml

    name = "reference tolerances"
    [drive]
    name = "reference"                  # tolstack.reference_drive()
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
    [outputs]
    traces = ["theta5"]                 # channels kept ...
    trace_realizations = 8              # ... for the first 8 realizations

    [analyses]                          # sensitivity and decisions (tolstack.analysis)
    seed = 7                    # SALib sampling and bootstrap seed
    sobol_samples = 1024        # SALib Sobol base sample (power of two), return difference
    second_order = false
    outputs = ["return_difference_arcmin", "pulse.overshoot_percent"]   # default: all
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
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import tomllib
from pathlib import Path

from tolstack.analysis import ANALYSES_KEYS, Spec, ToleranceClass
from tolstack.experiment import Experiment, SpeedStartup, Step, TorquePulse
from tolstack.gears import Chain, Stage
from tolstack.reference import reference_chain, reference_drive
from tolstack.results import RETURN_DIFFERENCE
from tolstack.sampling import METHODS
from tolstack.simulate import CHANNELS, GAP_POSITIONS
from tolstack.study import CASE_TOLERANCES, ExperimentSpec, Study
from tolstack.tolerance import Deviation
from tolstack.train import ELEMENTS, DriveTrain

_GEARS = ("gear1", "gear2", "gear3", "gear4")
_STAGES = ("stage1", "stage2")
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


class StudyError(ValueError):
    """Every mistake of a study file, one line each."""


def load_study(path) -> Study:
    """Read and validate a study file; raise :class:`StudyError` listing every mistake."""
    path = Path(path)
    raw = path.read_bytes()
    errors = _Errors(path)
    try:
        doc = tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{path}: not a TOML file: {exc}") from None
    for key in doc:
        if key not in _TOP:
            errors.add(key, doc[key], f"unknown key; known: {', '.join(_TOP)}")
    train = _drive(doc.get("drive", {}), errors)
    chain, parameters = _inputs(doc.get("inputs", {}), train, errors)
    experiments = _experiments(doc.get("experiments", []), errors)
    sampling = _sampling(doc.get("sampling", {}), errors)
    run = _table(doc.get("run", {}), "run", ("chunk",), errors)
    chunk = errors.integer("run.chunk", run.get("chunk", 32), 1)
    outputs = _table(doc.get("outputs", {}), "outputs", ("traces", "trace_realizations"), errors)
    traces = tuple(outputs.get("traces", ()))
    for i, name in enumerate(traces):
        if name not in CHANNELS:
            errors.add(f"outputs.traces[{i}]", name, f"must be a channel: {', '.join(CHANNELS)}")
    trace_realizations = errors.integer(
        "outputs.trace_realizations", outputs.get("trace_realizations", 0), 0
    )
    analyses = _analyses(doc.get("analyses", {}), chain, experiments, errors)
    errors.raise_any()
    return Study(
        path=path,
        digest=hashlib.sha256(raw).hexdigest(),
        name=str(doc.get("name", path.stem)),
        chain=chain,
        train=train,
        parameters=parameters,
        experiments=tuple(experiments),
        chunk=chunk,
        traces=traces,
        trace_realizations=trace_realizations,
        analyses=analyses,
        **sampling,
    )


class _Errors:
    """Collects ``key.path = value: rule`` lines of one file."""

    def __init__(self, path):
        self.path = path
        self.lines = []

    def add(self, key, value, rule):
        self.lines.append(f"{self.path}: `{key}` = {value!r}: {rule}")

    def wrap(self, key, exc: ValueError):
        """A ValueError of a tolstack constructor (``"`field` = value: rule."``) with
        the key path put in front of its field."""
        match = re.match(r"`(\w+)`(.*)", str(exc), re.S)
        if match:
            self.lines.append(f"{self.path}: `{key}.{match[1]}`{match[2]}")
        else:
            self.lines.append(f"{self.path}: `{key}`: {exc}")

    def integer(self, key, value, minimum):
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.add(key, value, f"must be a whole number >= {minimum}")
            return minimum
        return value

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


def _drive(table, errors) -> DriveTrain:
    table = _table(table, "drive", ("name", "override"), errors)
    name = table.get("name", "reference")
    if name != "reference":
        errors.add("drive.name", name, "must be 'reference' (tolstack.reference_drive())")
    train = reference_drive()
    known = [f.name for f in dataclasses.fields(DriveTrain)]
    for key, value in _table(table.get("override", {}), "drive.override", known, errors).items():
        try:
            train = train.replace(**{key: value})
        except (ValueError, TypeError) as exc:
            errors.wrap("drive.override", exc)
    return train


def _deviation(table, key, base: Deviation, errors) -> Deviation:
    table = _table(table, key, _DEVIATION_KEYS, errors)
    if "limit" in table:
        if "upper" in table or "lower" in table:
            errors.add(f"{key}.limit", table["limit"], "give either limit or upper/lower")
        limit = table.pop("limit")
        if isinstance(limit, int | float) and not isinstance(limit, bool):
            table["upper"], table["lower"] = limit, -limit
        else:
            errors.add(f"{key}.limit", limit, "must be a number")
    for k in ("upper", "lower", "sigma_level", "mean_shift"):
        if k in table and (isinstance(table[k], bool) or not isinstance(table[k], int | float)):
            errors.add(f"{key}.{k}", table.pop(k), "must be a number")
    try:
        return dataclasses.replace(base, **table)
    except ValueError as exc:
        errors.wrap(key, exc)
        return base


def _with_tolerances(chain: Chain, table: dict, key: str, errors) -> Chain:
    """``chain`` with the deviations of ``table``'s ``thickness.gearK`` and
    ``centre_distance.stageK`` tables put over its own (missing keys keep the chain's
    values); mistakes go to ``errors`` under ``key``."""
    stages = [
        dict(thickness=list(s.thickness), centre_distance=s.centre_distance) for s in chain.stages
    ]
    for gear, spec in _table(
        table.get("thickness", {}), f"{key}.thickness", _GEARS, errors
    ).items():
        g = _GEARS.index(gear)
        thickness = stages[g // 2]["thickness"]
        thickness[g % 2] = _deviation(spec, f"{key}.thickness.{gear}", thickness[g % 2], errors)
    for name, spec in _table(
        table.get("centre_distance", {}), f"{key}.centre_distance", _STAGES, errors
    ).items():
        stage = stages[_STAGES.index(name)]
        stage["centre_distance"] = _deviation(
            spec, f"{key}.centre_distance.{name}", stage["centre_distance"], errors
        )
    return Chain(
        [
            Stage(
                module=s.module,
                teeth=s.teeth,
                pressure_angle=s.pressure_angle,
                thickness=tuple(new["thickness"]),
                centre_distance=new["centre_distance"],
            )
            for s, new in zip(chain.stages, stages, strict=True)
        ]
    )


def _inputs(table, train, errors):
    table = _table(table, "inputs", ("thickness", "centre_distance", *ELEMENTS), errors)
    chain = _with_tolerances(reference_chain(), table, "inputs", errors)
    parameters = {}
    for name in ELEMENTS:
        for element, spec in _table(
            table.get(name, {}), f"inputs.{name}", ELEMENTS[name], errors
        ).items():
            key = f"inputs.{name}.{element}"
            if getattr(train, name).ndim != 1:
                errors.add(key, element, "the drive's value must be one row")
            deviation = _deviation(spec, key, Deviation(0.0, 0.0), errors)
            if deviation.lower <= -100.0:
                errors.add(f"{key}.lower", deviation.lower, "must be > -100 (% of nominal)")
            parameters[(name, ELEMENTS[name].index(element))] = deviation
    return chain, parameters


def _experiments(items, errors) -> list[ExperimentSpec]:
    if not isinstance(items, list) or not items:
        errors.add("experiments", items, "must be a non-empty array of tables [[experiments]]")
        return []
    specs, names = [], set()
    for i, item in enumerate(items):
        key = f"experiments[{i}]"
        if not isinstance(item, dict):
            errors.add(key, item, "must be a table")
            continue
        item = dict(item)
        name = item.pop("name", f"experiment{i + 1}")
        if name in names:
            errors.add(f"{key}.name", name, "must be unique")
        names.add(name)
        kind = item.pop("type", "custom")
        position = item.pop("gap_position", None)
        if isinstance(position, str) and position not in (*GAP_POSITIONS, "sampled"):
            errors.add(
                f"{key}.gap_position",
                position,
                f"must be one of {', '.join(GAP_POSITIONS)}, sampled, or a number in [-1, 1]",
            )
        if kind not in EXPERIMENT_TYPES:
            errors.add(f"{key}.type", kind, f"must be one of {', '.join(EXPERIMENT_TYPES)}")
            continue
        for steps in ("motor_torque_steps", "load_torque_steps"):
            if steps in item:
                try:
                    item[steps] = tuple(Step(*s) for s in item[steps])
                except (TypeError, ValueError) as exc:
                    errors.wrap(f"{key}.{steps}", exc)
                    item.pop(steps)
        for pair in ("on", "off"):
            if pair in item:
                item[pair] = tuple(item[pair])
        try:
            experiment = EXPERIMENT_TYPES[kind](**item)
        except TypeError as exc:
            errors.add(key, item, f"unknown or missing key for type {kind!r} ({exc})")
            continue
        except ValueError as exc:
            errors.wrap(key, exc)
            continue
        specs.append(ExperimentSpec(name, kind, experiment, position))
    return specs


def _sampling(table, errors) -> dict:
    table = _table(table, "sampling", ("method", "n", "seed", "cases"), errors)
    method = table.get("method", "lhs")
    plans = (*METHODS, "saltelli", "cases")
    if method not in plans:
        errors.add("sampling.method", method, f"must be one of {', '.join(plans)}")
    seed = errors.integer("sampling.seed", table.get("seed", 0), 0)
    cases = []
    items = table.get("cases", [])
    if method == "cases" and not items:
        errors.add("sampling.cases", items, "method 'cases' needs [[sampling.cases]] tables")
    for i, case in enumerate(items):
        case = _table(case, f"sampling.cases[{i}]", ("name", "tolerances"), errors)
        if case.get("tolerances", "centre") not in CASE_TOLERANCES:
            errors.add(
                f"sampling.cases[{i}].tolerances",
                case.get("tolerances"),
                f"must be one of {', '.join(CASE_TOLERANCES)}",
            )
        cases.append(
            {
                "name": str(case.get("name", f"case{i + 1}")),
                "tolerances": case.get("tolerances", "centre"),
            }
        )
    n = 0 if method == "cases" else errors.integer("sampling.n", table.get("n", 256), 2)
    if method == "saltelli" and n & (n - 1):
        errors.add(
            "sampling.n",
            n,
            "must be a power of two for method 'saltelli' "
            "(the base sample; the study runs n (d + 2) realizations)",
        )
    return {"method": method, "n": n, "seed": seed, "cases": tuple(cases)}


def _analyses(table, chain, experiments, errors) -> dict:
    """Validate ``[analyses]``; mistakes go to ``errors`` with their key paths."""
    table = _table(table, "analyses", ANALYSES_KEYS, errors)
    seed = errors.integer("analyses.seed", table.get("seed", 0), 0)
    n = errors.integer("analyses.sobol_samples", table.get("sobol_samples", 1024), 2)
    if n & (n - 1):
        errors.add("analyses.sobol_samples", n, "must be a power of two")
    second = table.get("second_order", False)
    if not isinstance(second, bool):
        errors.add("analyses.second_order", second, "must be true or false")
    outputs = table.get("outputs")
    names = {s.name for s in experiments}

    def check_output(key, output):
        if output != RETURN_DIFFERENCE and str(output).split(".")[0] not in names:
            errors.add(key, output, f"must be '{RETURN_DIFFERENCE}' or '<experiment>.<metric>'")

    for i, output in enumerate(outputs or ()):
        check_output(f"analyses.outputs[{i}]", output)
    specs = []
    for i, item in enumerate(table.get("specs", [])):
        key = f"analyses.specs[{i}]"
        item = _table(item, key, ("output", "max", "min", "level"), errors)
        output = item.get("output")
        check_output(f"{key}.output", output)
        if ("max" in item) == ("min" in item):
            errors.add(key, item, "give exactly one of max and min")
            continue
        level = item.get("level", 99.73)
        if not isinstance(level, int | float) or not 0 < level < 100:
            errors.add(f"{key}.level", level, "must be a percentage in (0, 100)")
        limit = item.get("max", item.get("min"))
        if isinstance(limit, bool) or not isinstance(limit, int | float):
            errors.add(key, limit, "max/min must be a number")
            continue
        specs.append(Spec(str(output), float(limit), "max" in item, float(level)))
    classes = []
    for i, item in enumerate(table.get("classes", [])):
        key = f"analyses.classes[{i}]"
        item = _table(item, key, ("name", "cost", "thickness", "centre_distance"), errors)
        cost = item.get("cost", 1.0)
        if isinstance(cost, bool) or not isinstance(cost, int | float) or cost < 0:
            errors.add(f"{key}.cost", cost, "must be a number >= 0")
        classes.append(
            ToleranceClass(
                str(item.get("name", f"class{i + 1}")),
                float(cost),
                _with_tolerances(chain, item, key, errors),
            )
        )
    return {
        "seed": seed,
        "sobol_samples": n,
        "second_order": bool(second),
        "outputs": list(outputs) if outputs else None,
        "specs": specs,
        "classes": classes,
    }
