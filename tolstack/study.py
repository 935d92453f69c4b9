"""A study file: one TOML file that says which train, which uncertain inputs, which
experiments, how many samples, what to keep and what to analyse.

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
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from tolstack.experiment import Experiment, SpeedStartup, Step, TorquePulse
from tolstack.gears import Chain, Stage
from tolstack.reference import reference_chain
from tolstack.return_difference import evaluate_chain
from tolstack.sampling import METHODS, saltelli_sample, unit_sample
from tolstack.simulate import CHANNELS, GAP_POSITIONS
from tolstack.tolerance import Deviation
from tolstack.train import DriveTrain, reference_drive

_GEARS = ("gear1", "gear2", "gear3", "gear4")
_SHAFTS = ("motor", "gear1", "gear2", "gear3", "gear4", "load")
_STAGES = ("stage1", "stage2")
ELEMENTS = {
    "inertia": _SHAFTS,
    "mass": _GEARS,
    "base_radius": _GEARS,
    "shaft_stiffness": ("shaft1", "shaft2", "shaft3"),
    "shaft_damping": ("shaft1", "shaft2", "shaft3"),
    "bearing_stiffness": _GEARS,
    "bearing_damping": _GEARS,
    "mesh_stiffness_single": _STAGES,
    "mesh_stiffness_double": _STAGES,
    "contact_ratio": _STAGES,
    "mesh_damping_ratio": _STAGES,
    "viscous_friction": _SHAFTS,
    "coulomb_friction": _SHAFTS,
}
EXPERIMENT_TYPES = {
    "torque_pulse": TorquePulse,
    "speed_startup": SpeedStartup,
    "custom": Experiment,
}
CASE_TOLERANCES = ("centre", "zero")
GAP_POSITION_COLUMNS = ("stage1.gap_position_fraction", "stage2.gap_position_fraction")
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


@dataclass(frozen=True, eq=False)
class ExperimentSpec:
    """An experiment of a study, with the initial position of the teeth in the gaps."""

    name: str
    type: str
    experiment: Experiment
    gap_position: object = "centred"


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study; see the module docstring for the file."""

    path: Path
    digest: str
    name: str
    chain: Chain
    train: DriveTrain
    parameters: dict = field(default_factory=dict)  # (field, index) -> Deviation in %
    experiments: tuple = ()
    method: str = "lhs"
    n: int = 2
    seed: int = 0
    cases: tuple = ()
    chunk: int = 32
    traces: tuple = ()
    trace_realizations: int = 0
    analyses: dict = field(default_factory=dict)

    @property
    def samples_gap_position(self) -> bool:
        """Whether an experiment starts the teeth at a sampled place in the gaps."""
        return any(
            isinstance(s.gap_position, str) and s.gap_position == "sampled"
            for s in self.experiments
        )

    @property
    def dimensions(self) -> int:
        """Number of sampled inputs: tolerances, physical parameters, gap positions."""
        return (
            len(self.chain.tolerance_names()) + len(self.parameters) + 2 * self.samples_gap_position
        )

    @property
    def realizations(self) -> int:
        """Cases first, then the sampled realizations."""
        d = self.dimensions
        sampled = {"cases": 0, "saltelli": self.n * (d + 2)}.get(self.method, self.n)
        return len(self.cases) + sampled

    def samples(self) -> pd.DataFrame:
        """Every realization's inputs, drawn once from the seed: each tolerance
        ``<name>_um``, each physical parameter ``<field>.<element>_percent``, the
        return differences (:func:`~tolstack.return_difference.evaluate_chain`), the
        line-of-action half-gaps ``stageK.half_gap_m``, where an experiment asks for it
        the initial place in each gap ``stageK.gap_position_fraction`` (uniform in
        [-1, 1]), and ``case`` (the case's name, None for a sampled realization). Cases
        come first: tolerances at their band centres (``"centre"``) or zero
        (``"zero"``), physical parameters nominal, teeth centred in the gaps."""
        names = self.chain.tolerance_names()
        deviations = {
            n: np.array([0.0 if c["tolerances"] == "zero" else d.centre for c in self.cases])
            for n, d in zip(names, self.chain.deviations(), strict=True)
        }
        physical = {k: np.zeros(len(self.cases)) for k in self.parameters}
        positions = np.zeros((len(self.cases), 2))
        if self.method != "cases":
            d = self.dimensions
            u = (
                saltelli_sample(self.n, d, self.seed)
                if self.method == "saltelli"
                else unit_sample(self.n, d, self.seed, self.method)
            )
            for i, (n, d) in enumerate(zip(names, self.chain.deviations(), strict=True)):
                deviations[n] = np.r_[deviations[n], d.quantile(u[:, i])]
            for i, (k, d) in enumerate(self.parameters.items()):
                physical[k] = np.r_[physical[k], d.quantile(u[:, len(names) + i])]
            if self.samples_gap_position:
                positions = np.r_[positions, 2.0 * u[:, -2:] - 1.0]
        table = evaluate_chain(self.chain, deviations)
        for (name, index), x in physical.items():
            table[f"{name}.{ELEMENTS[name][index]}_percent"] = x
        gaps = self.chain.half_gaps(table)
        table["stage1.half_gap_m"], table["stage2.half_gap_m"] = gaps[:, 0], gaps[:, 1]
        if self.samples_gap_position:
            table[GAP_POSITION_COLUMNS[0]] = positions[:, 0]
            table[GAP_POSITION_COLUMNS[1]] = positions[:, 1]
        table["case"] = [c["name"] for c in self.cases] + [None] * (len(table) - len(self.cases))
        table.index.name = "realization"
        return table

    def train_for(self, samples: pd.DataFrame) -> DriveTrain:
        """The train with one row per sample for every sampled physical parameter."""
        changes = {}
        for name, index in self.parameters:
            if name not in changes:
                nominal = getattr(self.train, name)
                changes[name] = np.array(np.broadcast_to(nominal, (len(samples), nominal.size)))
            column = f"{name}.{ELEMENTS[name][index]}_percent"
            changes[name][:, index] *= 1.0 + samples[column].to_numpy() / 100.0
        return self.train.replace(**changes) if changes else self.train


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
    from tolstack.analysis import parse_analyses

    analyses = parse_analyses(doc.get("analyses", {}), chain, experiments, errors)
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


def with_tolerances(chain: Chain, table: dict, key: str, errors) -> Chain:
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
    chain = with_tolerances(reference_chain(), table, "inputs", errors)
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
        position = item.pop("gap_position", "centred")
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
