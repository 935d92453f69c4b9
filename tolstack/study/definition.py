"""A validated study and its sampled design: which train, which uncertain inputs, which
experiments, how many samples, what to keep and what to analyse.

:func:`tolstack.study.file.load.load_study` makes one from a study file.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from tolstack.columns import (
    CASE,
    OPERATING,
    gap_position_column,
    half_gap_column,
    parameter_column,
)
from tolstack.drive.gears import Chain
from tolstack.drive.operating import JAMMED, operating_table
from tolstack.dynamics.channels import kernel_metrics
from tolstack.dynamics.experiment import Experiment
from tolstack.dynamics.train import DriveTrain
from tolstack.tolerances.correlation import correlate, correlation_matrix
from tolstack.tolerances.deviation import quantiles
from tolstack.tolerances.return_difference import PAPER_CONSTANT, evaluate_chain
from tolstack.tolerances.sampling import saltelli_sample, unit_sample

CASE_TOLERANCES = ("centre", "zero")


def experiment_metrics(kind: type[Experiment], stages: int) -> list[str]:
    """What an experiment of class ``kind`` measures per realization on a train of
    ``stages`` stages: the kernel metrics and, where it has a response channel, its
    response measures."""
    responses = kind.RESPONSES if kind.response_quantity is not None else {}
    return [*kernel_metrics(stages), *responses]


@dataclass(frozen=True, eq=False)
class ExperimentSpec:
    """An experiment of a study, with the initial position of the teeth in the gaps."""

    name: str
    type: str
    experiment: Experiment
    gap_position: object = None  # None: centred (the back flank in the paper mode)

    def metrics(self, stages: int) -> list[str]:
        """What the experiment measures per realization on a train of ``stages``
        stages (:func:`experiment_metrics`)."""
        return experiment_metrics(type(self.experiment), stages)

    @property
    def sampled_gap_position(self) -> bool:
        """Whether the teeth start at a sampled place in each gap."""
        return isinstance(self.gap_position, str) and self.gap_position == "sampled"


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study (see :mod:`tolstack.study.file` for the file)."""

    path: Path
    digest: str  # sha256 of what the simulations depend on (study.file.load.simulation_digest)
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
    step: float | str | None = None  # RK4 step [s]; None: stable_dt; "auto": stepcheck
    step_tolerance: float = 1e-3  # "auto": relative agreement with half the step
    backend: str = "cpu"  # where the ensemble runs: "cpu" or "cuda" (not in the digest)
    locate_events: bool = False  # the mesh events located inside the RK4 step (simulate)
    traces: tuple = ()
    trace_realizations: int = 0
    analyses: dict = field(default_factory=dict)
    given: tuple = ()  # the drive's values given instead of derived (Gearbox.given, overrides)
    trailer: str = ""  # comment lines a derived study (a class run) adds to the file's text
    correlations: tuple = ()  # (column, column, Spearman rank) of [[sampling.correlation]]
    operating: tuple = ()  # ((name, Operating), ...): [[operating]], each spec judged in each
    by_operating_case: bool = False  # the realizations repeat in each case (class runs)

    def text(self) -> bytes:
        """The study file as run: the file's bytes, and the ``trailer`` of a derived
        study."""
        return self.path.read_bytes() + self.trailer.encode()

    def identities(self) -> set[str]:
        """The digests a results folder of this study carries in its manifest and its
        files' stamps: ``digest``, that of what its simulations depend on, or (a folder
        written before edits of ``[analyses]`` reused its realizations) the sha256 of
        :meth:`text`."""
        return {self.digest, hashlib.sha256(self.text()).hexdigest()}

    @property
    def data_files(self) -> dict[str, str]:
        """The measured-data files of the study's laws, relative to the study file, and
        the sha256 of each (what the manifest records)."""
        chains = [self.chain, *(c.chain for c in self.analyses.get("classes", []))]
        laws = [d.measured for c in chains for d in c.deviations()]
        laws += [d.measured for d in self.parameters.values()]
        return {law.source["path"]: law.source["sha256"] for law in laws if law and law.source}

    @property
    def stages(self) -> int:
        """Number of gear stages."""
        return len(self.chain.stages)

    @property
    def samples_gap_position(self) -> bool:
        """Whether an experiment starts the teeth at a sampled place in the gaps."""
        return any(s.sampled_gap_position for s in self.experiments)

    @property
    def dimensions(self) -> int:
        """Number of sampled inputs: tolerances, physical parameters, gap positions."""
        gap_positions = self.stages if self.samples_gap_position else 0
        return len(self.chain.tolerance_names()) + len(self.parameters) + gap_positions

    @property
    def realizations(self) -> int:
        """Cases first, then the sampled realizations."""
        d = self.dimensions
        sampled = {"cases": 0, "saltelli": self.n * (d + 2)}.get(self.method, self.n)
        return (len(self.cases) + sampled) * len(self.operating_blocks())

    def operating_blocks(self) -> tuple:
        """The operating cases the realizations repeat in, ``((name, Operating), ...)``:
        the study's ``operating`` cases for a run :attr:`by_operating_case` (a class run),
        else one block at the reference state, ``(None, None)``."""
        return self.operating if self.by_operating_case and self.operating else ((None, None),)

    def experiment(self, name: str) -> ExperimentSpec:
        """The experiment called ``name``."""
        return next(s for s in self.experiments if s.name == name)

    def parameter_columns(self) -> list[str]:
        """The sample columns of the sampled physical parameters, in plan order."""
        names = self.train.elements
        return [parameter_column(name, names[name][i]) for name, i in self.parameters]

    def samples(self) -> pd.DataFrame:
        """Every realization's inputs, drawn once from the seed: each tolerance
        ``<name>_um``, each physical parameter ``<field>.<element>_percent``, the
        return differences (:func:`~tolstack.tolerances.return_difference.evaluate_chain`), the
        line-of-action half-gaps ``stageK.half_gap_m``, where an experiment asks for it
        the initial place in each gap ``stageK.gap_position_fraction`` (uniform in
        [-1, 1]), and ``case`` (the case's name, None for a sampled realization). Cases
        come first: tolerances at their band centres (``"centre"``) or zero
        (``"zero"``), physical parameters nominal, teeth centred in the gaps.

        With bearing play, runout or operating cases, the backlash is the operating one
        and ``jammed`` flags a realization whose gap closes somewhere in its hunting
        cycle: its half-gaps are NaN and it is not simulated (the runner gives it the
        status ``"jammed"``). A run :attr:`by_operating_case` holds one block of these
        rows per operating case, the same draws in each, named in ``operating``."""
        names = self.chain.tolerance_names()
        deviations = self.chain.deviations()
        cases = len(self.cases)
        tolerances = np.array(
            [
                [0.0 if c["tolerances"] == "zero" else d.centre for d in deviations]
                for c in self.cases
            ]
        ).reshape(cases, len(names))
        physical = np.zeros((cases, len(self.parameters)))
        positions = np.zeros((cases, self.stages))
        if self.method != "cases":
            d = self.dimensions
            u = (
                saltelli_sample(self.n, d, self.seed)
                if self.method == "saltelli"
                else unit_sample(self.n, d, self.seed, self.method)
            )
            k = len(names) + len(self.parameters)
            if self.correlations:
                columns = [f"{n}_um" for n in names] + self.parameter_columns()
                u[:, :k] = correlate(u[:, :k], correlation_matrix(columns, self.correlations))
            x = quantiles([*deviations, *self.parameters.values()], u[:, :k])
            tolerances = np.r_[tolerances, x[:, : len(names)]]
            physical = np.r_[physical, x[:, len(names) :]]
            if self.samples_gap_position:
                positions = np.r_[positions, 2.0 * u[:, k:] - 1.0]
        drawn = evaluate_chain(self.chain, dict(zip(names, tolerances.T, strict=True)))
        blocks = []
        for case_name, case in self.operating_blocks():
            table = drawn
            if self.chain.operates(case):  # bearing play, runout, the case (model.md §9)
                table = operating_table(self.chain, drawn, case, self.seed, PAPER_CONSTANT)
            for j, column in enumerate(self.parameter_columns()):
                table[column] = physical[:, j]
            gaps = _half_gaps(self.chain, table)
            for s in range(self.stages):
                table[half_gap_column(s + 1)] = gaps[:, s]
            if self.samples_gap_position:
                for s in range(self.stages):
                    table[gap_position_column(s + 1)] = positions[:, s]
            table[CASE] = [c["name"] for c in self.cases] + [None] * (len(table) - cases)
            if case_name is not None:
                table[OPERATING] = case_name
            blocks.append(table)
        table = blocks[0] if len(blocks) == 1 else pd.concat(blocks, ignore_index=True)
        table.index.name = "realization"
        return table

    def simulated(self, samples: pd.DataFrame) -> pd.DataFrame:
        """The rows of ``samples`` that are simulated: all but the jammed ones."""
        if JAMMED not in samples.columns:
            return samples
        return samples[~samples[JAMMED].to_numpy(dtype=bool)]

    def gap_positions(self, spec: ExperimentSpec, samples: pd.DataFrame):
        """The initial place of the teeth in the gaps for ``samples`` under ``spec``: the
        sampled columns, or the experiment's fixed position."""
        if not spec.sampled_gap_position:
            return spec.gap_position
        return samples[[gap_position_column(s + 1) for s in range(self.stages)]].to_numpy()

    def train_for(self, samples: pd.DataFrame) -> DriveTrain:
        """The train with one row per sample for every sampled physical parameter, and
        with runout each gear's phase at t = 0 (``gearG.runout_phase_rad``, the moment
        whose backlash the sample holds, docs/model.md §9)."""
        changes = {}
        if self.train.eccentric:
            changes["runout_phase"] = self.chain.runout_phases(samples)
        for (name, index), column in zip(self.parameters, self.parameter_columns(), strict=True):
            if name not in changes:
                nominal = getattr(self.train, name)
                changes[name] = np.array(np.broadcast_to(nominal, (len(samples), nominal.size)))
            changes[name][:, index] *= 1.0 + samples[column].to_numpy() / 100.0
        return self.train.replace(**changes) if changes else self.train


def _half_gaps(chain: Chain, table: pd.DataFrame) -> np.ndarray:
    """The line-of-action half-gaps [m], shape (n, stages), of a study's rows; NaN in
    the rows of a jammed realization (column ``jammed``), which has no gap to simulate."""
    if JAMMED not in table.columns or not table[JAMMED].any():
        return chain.half_gaps(table)
    jammed = table[JAMMED].to_numpy(dtype=bool)
    gaps = np.full((len(table), len(chain.stages)), np.nan)
    gaps[~jammed] = chain.half_gaps(table[~jammed])
    return gaps
