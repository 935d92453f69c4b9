"""The step the accuracy needs (docs/model.md §6): the largest RK4 step below
``LIMIT_FRACTION`` of the exact stability limit at which every reported measure of an
experiment agrees with a run at half the step, checked on a few realizations that span
the sampled gaps before the run.

A measure ``a`` at step ``h`` agrees with ``b`` at ``h/2`` when
``|a - b| <= max(tolerance |b|, floor)`` on every checked realization; the absolute
floor, per unit, keeps a near-zero value from asking for an arbitrarily small step:

- ``m`` (mesh deflections): 1e-12 m, a picometre;
- ``N`` (peak mesh forces): 1e-6 N;
- ``rad``, ``rad/s``: 1e-9;
- ``%``: 1e-4 percentage points;
- ``s`` (times read off the decimated traces): one output interval of the experiment.

Counts (unit ``1``: contact losses, impacts, oscillations) are judged on their mean over
the checked realizations, within ``COUNT_TOLERANCE`` (1 %) of the half step's mean or
``COUNT_FLOOR`` (half an event): a count is whole, and the chatter of a barely
separating mesh adds or drops single events at every step, so a count's ensemble mean is
what a study reports of it and what a step can hold (on the default study,
``studies/tolerance.toml``, the mean stage-1 impacts of the checked realizations moved by
17 % between 6.49 µs and half of it and by 3 % between that and a quarter: a count
converges with the step, slowly).

The measures held (the *gate*) are the ones the caller names (a study: every output
its specs name of the experiment, :func:`tolstack.study.runner.step_sizes`), any of them,
counts and peak forces included; without names, every response measure and every
kernel metric but the counts and the peak mesh forces (:data:`UNGATED_PREFIXES`),
which a step affordable for the rest does not hold to 0.1 % (the default study's
stage-1 peak force moved by 11 % on one realization between 6.49 µs and half of it).
The largest relative difference of each measure not held is recorded beside the check
(``diagnostics``) and stated in the report, so that it is read as depending on the
step; the check also says which held measure set the step (``set_by``: the one that
failed at twice the chosen step; None where the first candidate passed and the
stability limit set it).

Candidates are ``output_dt / k`` for ``k = k0, 2 k0, 4 k0`` (``k0`` the smallest that
keeps the step below ``LIMIT_FRACTION`` of the limit), so that each candidate's
half-step run is the next candidate's run: the check costs the runs of the picked
realizations at the first candidate and at half of it when it passes, and stops at the
first that does. The picked realizations fill at most one chunk of ``LANES`` that the
kernel runs side by side, so a check run costs the wall time of one chunk (on one
thread), whatever the number picked: the check of an experiment costs three of its
chunks at the candidate when the first passes. The runs the checks need next (of every
experiment) run side by side, one a thread and the longest first, when numba's
threading layer takes calls from several threads at once (``omp``, ``tbb``; one at a
time under ``workqueue``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numba
import numpy as np
import pandas as pd

from tolstack import validation as check
from tolstack.dynamics.channels import kernel_metrics
from tolstack.dynamics.experiment import Experiment
from tolstack.dynamics.kernel.ensemble import LANES
from tolstack.dynamics.kernel_run import checked_gaps, gap_position_array, run
from tolstack.dynamics.train import DriveTrain

TOLERANCE = 1e-3  # relative, 0.1 %
LIMIT_FRACTION = 0.9  # of the exact RK4 stability limit
CANDIDATES = 3  # halvings tried before giving up
PICKS = LANES  # at most this many realizations checked: one chunk of the kernel
COUNT_TOLERANCE = 0.01  # relative, on the mean of a count over the checked realizations
COUNT_FLOOR = 0.5  # events, on that mean
FLOORS = {"m": 1e-12, "N": 1e-6, "rad": 1e-9, "rad/s": 1e-9, "%": 1e-4, "1": COUNT_FLOOR}
UNGATED_PREFIXES = ("contact_losses", "impacts", "force_peak")  # out of the default gate


@dataclass(frozen=True)
class StepCheck:
    """The outcome of :func:`auto_step`; ``as_dict`` is what a manifest records."""

    dt: float  # the chosen step [s]
    passed: bool  # False: no candidate agreed, ``dt`` is the smallest one run
    tolerance: float
    located: bool  # whether the runs located the mesh events inside the step
    limit: float  # exact RK4 stability limit [s]
    realizations: list  # the checked realizations (positions in the inputs)
    gate: list  # the measures held to the tolerance
    set_by: str | None  # the held measure that failed at twice the step (None: the limit)
    worst: str  # the held measure closest to its tolerance at the chosen step
    error: float  # its largest |a - b| over the checked realizations
    relative: float  # the same, relative to |b| (NaN where b = 0)
    allowed: float  # max(tolerance |b|, floor) there
    tried: list  # every candidate: {"dt", "worst", "ratio"} (ratio <= 1 passes)
    diagnostics: dict  # each measure not held: its largest relative difference there
    seconds: float  # wall time of the check

    def as_dict(self) -> dict:
        return asdict(self)


def default_gate(measures) -> list[str]:
    """The measures held without names: all of ``measures`` but the counts and peak
    forces of the kernel (module docstring)."""
    return [m for m in measures if not m.startswith(UNGATED_PREFIXES)]


def differences(coarse, fine, units: dict, floors, tolerance: float) -> pd.DataFrame:
    """Per measure (a column of ``coarse``, at the step, and ``fine``, at half of it; one
    row a realization): its largest ``|a - b|`` over what is allowed (``ratio``, at most 1
    agrees), and that ``|a - b|``, ``|b|`` and the allowed difference; a count's on its
    means (module docstring). NaN at both steps agrees (a measure undefined in the run);
    NaN at one step only does not (ratio inf)."""
    rows = {}
    for c in coarse.columns:
        a, b = coarse[c], fine[c]
        tol = tolerance
        if units[c] == "1":
            a, b, tol = pd.Series([a.mean()]), pd.Series([b.mean()]), COUNT_TOLERANCE
        allowed = (tol * b.abs()).clip(lower=floors[c])
        ratio = ((a - b).abs() / allowed).fillna(0.0)
        if (coarse[c].isna() != fine[c].isna()).any():
            ratio[:] = np.inf
        j = ratio.idxmax()
        rows[c] = (float(ratio[j]), float(abs(a[j] - b[j])), float(abs(b[j])), float(allowed[j]))
    return pd.DataFrame.from_dict(
        rows, orient="index", columns=["ratio", "error", "reference", "allowed"]
    )


def floor(unit: str, experiment: Experiment) -> float:
    """The absolute floor of a measure in ``unit`` (see the module docstring)."""
    return experiment.output_dt if unit == "s" else FLOORS.get(unit, 0.0)


def measures(experiment: Experiment, ds) -> pd.DataFrame:
    """The kernel's metrics and the experiment's response measures of a result, one row
    a realization (responses NaN where a realization failed)."""
    stages = ds.attrs["stages"]
    table = ds[list(kernel_metrics(stages))].to_dataframe()
    channel = experiment.response_channel(stages)
    if channel is None:
        return table
    return table.join(experiment.response_table(ds, channel))


def spanning_realizations(half_gaps, limits=None, most: int = PICKS) -> np.ndarray:
    """At most ``most`` realizations that span the sampled gaps: the smallest, the
    median and the largest half-gap of each stage, the realization with the smallest
    stability limit (``limits``, one a realization, if given: the stiffest), then, while
    there is room, the one farthest from those already picked in half-gaps scaled to
    their ranges."""
    gaps = np.asarray(half_gaps, dtype=float)
    n = gaps.shape[0]
    picks = []
    for s in range(gaps.shape[1]):
        order = np.argsort(gaps[:, s], kind="stable")
        picks += [int(order[i]) for i in (0, len(order) // 2, len(order) - 1)]
    if limits is not None:
        picks.append(int(np.argmin(limits)))
    picks = list(dict.fromkeys(picks))[:most]
    span = np.ptp(gaps, axis=0)
    scaled = gaps / np.where(span > 0, span, 1.0)
    distance = np.min(np.linalg.norm(scaled[:, None] - scaled[picks][None], axis=2), axis=1)
    while len(picks) < min(most, n) and distance.max() > 0:
        j = int(np.argmax(distance))
        picks.append(j)
        distance = np.minimum(distance, np.linalg.norm(scaled - scaled[j], axis=1))
    return np.array(sorted(picks))


def take_rows(train: DriveTrain, rows) -> DriveTrain:
    """The train with only the per-realization rows ``rows`` (one-value fields kept)."""
    n = train.realizations
    if n is None:
        return train
    changes = {}
    for f in dataclasses.fields(train):
        value = getattr(train, f.name)
        if isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[0] == n:
            changes[f.name] = value[rows]
    return train.replace(**changes)


def row_limits(train: DriveTrain, motor: str, n: int) -> np.ndarray | None:
    """Each realization's exact RK4 limit (None for a train without per-realization rows)."""
    if train.realizations is None:
        return None
    return np.array([take_rows(train, [i]).stability_limit(motor) for i in range(n)])


def auto_step(
    train: DriveTrain,
    experiment: Experiment,
    half_gaps,
    gap_position=None,
    tolerance: float = TOLERANCE,
    gate=None,
    located: bool = False,
) -> StepCheck:
    """Choose the step of ``experiment`` for the realizations ``half_gaps`` (and the
    train's rows) as the module docstring says, holding the measures ``gate`` (None:
    :func:`default_gate`), the runs' mesh events ``located`` inside the step or not
    (:func:`tolstack.dynamics.kernel_run.run`); :func:`auto_steps` for one experiment."""
    return auto_steps([(train, experiment, half_gaps, gap_position, gate)], tolerance, located)[0]


def auto_steps(cases, tolerance: float = TOLERANCE, located: bool = False) -> list:
    """:func:`auto_step` of several experiments, one :class:`StepCheck` each; ``cases``
    are ``(train, experiment, half_gaps, gap_position[, gate])``, every run ``located``
    or not. Each check's ``seconds`` is the wall time from the start until its last run
    finished (the runs of all the experiments share the threads)."""
    tolerance = check.between("tolerance", tolerance, 0.0, 1.0)
    check.instance("located", located, bool)
    for train, experiment, half_gaps, *_ in cases:
        checked_gaps(train, experiment, half_gaps)
    started = time.perf_counter()
    checks = [_Check(*case, tolerance=tolerance, located=located) for case in cases]
    seconds = [0.0] * len(checks)
    with ThreadPoolExecutor(max_workers=_workers()) as pool:
        while not all(c.done for c in checks):
            jobs = [(i, k) for i, c in enumerate(checks) for k in c.needed() if k not in c.runs]
            jobs.sort(key=lambda job: -checks[job[0]].cost(job[1]))
            futures = {job: pool.submit(_one_thread, checks[job[0]].job(job[1])) for job in jobs}
            for (i, k), future in futures.items():
                checks[i].runs[k], finished = future.result()
                seconds[i] = max(seconds[i], finished - started)
            for c in checks:
                c.evaluate()
    return [c.result(round(t, 3)) for c, t in zip(checks, seconds, strict=True)]


def _workers() -> int:
    """Threads for the check's runs: one a run (each is one chunk, one thread's work)
    when the threading layer is safe for calls from several threads, else 1."""
    threads = numba.get_num_threads()  # also starts the threading layer, to be named
    return threads if numba.threading_layer() in ("omp", "tbb") else 1


def _one_thread(job: tuple):
    """:func:`_measure` of ``job`` with numba's threads of this thread set to one (its
    run is one chunk; the other threads run the other runs), and when it finished
    (``time.perf_counter``)."""
    numba.set_num_threads(1)
    return _measure(*job), time.perf_counter()


class _Check:
    """One experiment's check: its picked realizations, the runs done (by the number of
    steps per output interval) and the candidates evaluated."""

    def __init__(
        self, train, experiment, half_gaps, gap_position, gate=None, *, tolerance, located
    ):
        gaps = np.asarray(half_gaps, dtype=float)
        self.experiment, self.tolerance, self.located = experiment, tolerance, located
        self.limit = train.stability_limit(experiment.motor_boundary)
        motor = experiment.motor_boundary
        self.picks = spanning_realizations(gaps, row_limits(train, motor, len(gaps)))
        position = gap_position
        if position is not None and not isinstance(position, str):
            position = np.asarray(position, dtype=float)
            if position.ndim == 2 and position.shape[0] == gaps.shape[0]:
                position = position[self.picks]
        self.inputs = (take_rows(train, self.picks), experiment, gaps[self.picks], position)
        responses = experiment.RESPONSES if experiment.response_quantity is not None else {}
        metrics = kernel_metrics(train.stages)
        self.units = {name: unit for name, (_, unit, _) in metrics.items()} | responses
        self.floors = pd.Series({m: floor(u, experiment) for m, u in self.units.items()})
        self.gate = default_gate(self.units) if gate is None else list(gate)
        for name in self.gate:
            check.one_of("gate", name, tuple(self.units))
        self.k = math.ceil(experiment.output_dt / (LIMIT_FRACTION * self.limit) * (1 - 1e-12))
        self.runs, self.tried, self.done = {}, [], False

    def needed(self) -> tuple:
        return () if self.done else (self.k, 2 * self.k)

    def cost(self, k: int) -> float:
        """Steps of the run at ``output_dt / k`` (every check runs as many
        realizations), to run the longest first."""
        return self.experiment.duration / self.experiment.output_dt * k

    def job(self, k: int) -> tuple:
        return (*self.inputs, self.experiment.output_dt / k, list(self.units), self.located)

    def evaluate(self) -> None:
        """Compare the current candidate with its half; move on or finish."""
        if self.done:
            return
        (coarse, coarse_ok), (fine, fine_ok) = self.runs[self.k], self.runs[2 * self.k]
        table = differences(coarse, fine, self.units, self.floors, self.tolerance)
        held = table.loc[self.gate]
        worst = str(held.ratio.idxmax())
        self.passed = coarse_ok and fine_ok and bool((held.ratio <= 1.0).all())
        self.changed = {
            c: float(((coarse[c] - fine[c]).abs() / fine[c].abs().clip(lower=1e-300)).max())
            for c in table.index.difference(self.gate, sort=False)
        }
        error, b, self.allowed = table.loc[worst, ["error", "reference", "allowed"]]
        self.worst = (worst, float(error), float(error / b) if b > 0 else float("nan"))
        dt = self.experiment.output_dt / self.k
        self.tried.append({"dt": dt, "worst": worst, "ratio": float(held.ratio.max())})
        if self.passed:
            self.done = True
        elif len(self.tried) == CANDIDATES:
            self.done, self.k = True, 2 * self.k  # run at the finest step run
        else:
            self.k *= 2

    @property
    def set_by(self) -> str | None:
        """The held measure that failed at twice the chosen step (at the finest step run
        where none passed); None where the first candidate passed."""
        if self.passed:
            return self.tried[-2]["worst"] if len(self.tried) > 1 else None
        return self.tried[-1]["worst"]

    def result(self, seconds: float) -> StepCheck:
        worst, error, relative = self.worst
        return StepCheck(
            dt=self.experiment.output_dt / self.k,
            passed=self.passed,
            tolerance=self.tolerance,
            located=self.located,
            limit=self.limit,
            realizations=self.picks.tolist(),
            gate=self.gate,
            set_by=self.set_by,
            worst=worst,
            error=error,
            relative=relative,
            allowed=float(self.allowed),
            tried=self.tried,
            diagnostics=self.changed,
            seconds=seconds,
        )


def _measure(train, experiment, gaps, position, dt, columns, located):
    """One run of a check, its events ``located`` or not: its measures (one row a picked
    realization) and whether every realization ran ok."""
    channel = experiment.response_channel(train.stages)
    channels = [] if channel is None else [channel]
    gaps = checked_gaps(train, experiment, gaps)
    n, stages = gaps.shape
    position = gap_position_array(position, train.backlash_model, n, stages)
    ds = run(train, experiment, gaps, position, dt, channels, progress=False, locate_events=located)
    ok = bool((ds.status.values == 0).all())
    return measures(experiment, ds)[columns].reset_index(drop=True), ok


def failure(name: str, check: dict) -> str | None:
    """The warning a run prints when ``check`` (``StepCheck.as_dict``) found no step that
    agrees with half of it; None when it passed."""
    if check["passed"]:
        return None
    return (
        f"the step check of {name} found no step within {check['tolerance']:.2g} of half of "
        f"it (the closest, {check['worst']}, off by {check['relative']:.2g} relative); it "
        f"runs at the finest step the check ran, {check['dt'] * 1e6:.4g} µs"
    )


def describe(name: str, check: dict) -> str:
    """One paragraph of a recorded check (``StepCheck.as_dict``), for the report."""
    tried = ", ".join(f"{t['dt'] * 1e6:.3g} µs ({t['ratio']:.2g})" for t in check["tried"])
    gate = check.get("gate")
    held = "its " + ", ".join(gate) if gate else "every response measure and the other metrics"
    plain = (
        f"{name}: converged. {held[0].upper() + held[1:]} agree with a run at half the "
        f"step within {check['tolerance']:.1%} (counts within {COUNT_TOLERANCE:.0%} of "
        "their mean or half an event)."
        if check["passed"]
        else f"{name}: not converged at any step tried: its results may depend on the "
        "step; it ran at the finest step tried."
    )
    set_by = check.get("set_by")
    if set_by is None and check["passed"]:
        reason = "The stability limit set the step: the first step tried agreed."
    elif set_by is None:
        reason = ""
    elif check["passed"]:
        reason = f"{set_by} set the step: it did not agree at twice the step."
    else:
        reason = f"{set_by} did not agree at the finest step tried."
    verdict = "agreed" if check["passed"] else "did not agree at any step tried; it ran"
    changed = max(check["diagnostics"].values(), default=None)
    ungated = (
        ""
        if changed is None
        else f" The measures not held ({', '.join(check['diagnostics'])}) changed by up to "
        f"{changed:.1%} between the step and its half: read them as depending on the step."
    )
    events = ", the mesh events located inside it" if check.get("located") else ""
    return (
        f"{plain} {reason} Step of {name}: {check['dt'] * 1e6:.4g} µs{events} "
        f"({check['dt'] / check['limit']:.2f} x the exact RK4 limit "
        f"{check['limit'] * 1e6:.4g} µs), checked before the run in "
        f"{check['seconds']:.0f} s on realizations "
        f"{', '.join(map(str, check['realizations']))} against half the step: {held} "
        f"{verdict} within {check['tolerance']:.2g} relative or their unit's floor; the "
        f"closest was {check['worst']}, off by {check['error']:.3g} "
        f"({check['relative']:.2g} relative, {check['allowed']:.3g} allowed). Steps tried "
        f"(largest difference / allowed): {tried}.{ungated}"
    )
