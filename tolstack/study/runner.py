"""Run a study in resumable chunks, locally or on Dask workers, into a results folder
(its layout and names are :mod:`tolstack.results.storage`').

Every file is written under a temporary name and renamed, so a killed run leaves only
whole files; the same command then runs only the chunks that are missing. A
realization's result depends on nothing but its own inputs and the study's step size,
so chunk size, order and scheduler do not change a bit of it.

What a run trusts of a folder it finds: an advisory lock (``.lock``) keeps a second run
out; the manifest is written first, before any sample, and a damaged, edited or foreign
one is refused, as is a ``samples.parquet`` of another study; every chunk is checked
against the manifest (study sha256, experiment, realization range, step size, columns)
and a damaged or foreign one is computed again, with a line saying so.
"""

from __future__ import annotations

import contextlib
import platform
import re
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
from tqdm import tqdm

from tolstack.dynamics.kernel.layout import JAMMED
from tolstack.dynamics.kernel_run import cuda_problem, is_cached, prepare, step_for
from tolstack.dynamics.simulate import simulate
from tolstack.dynamics.stepcheck import auto_steps, failure
from tolstack.results import storage
from tolstack.results.folder import open_results
from tolstack.results.storage import FolderError
from tolstack.study.classes import class_studies, next_batches
from tolstack.study.definition import Study
from tolstack.study.folder import (
    atomic_write,
    copy_study,
    folder_lock,
    make_folder,
    manifest_for,
    remove_temporaries,
    replace_changed_class,
    samples_of,
    say,
    write_manifest,
)

SCHEDULER = re.compile(r"(tcp|tls)://[^\s/:]+:\d{1,5}")


CONNECT_TIMEOUT = "10s"  # to reach a --scheduler address before the samples are drawn
GPU_BATCH = 2**16  # realizations a GPU launch at most: chunks run on the GPU in batches


def step_sizes(study: Study, samples: pd.DataFrame, checks: dict | None = None) -> dict:
    """The RK4 step [s] each experiment runs with for the whole study, so that chunking
    cannot change the results: ``[run] step`` (default the smallest stable step of all
    realizations), shortened to divide the output interval; with ``"auto"`` the one
    :func:`~tolstack.dynamics.stepcheck.auto_steps` chooses for all the realizations (the
    experiments checked side by side, each holding the outputs of it that a spec names,
    :func:`spec_gate`), each check put into ``checks`` under the experiment's name."""
    samples = study.simulated(samples)  # a jammed realization has no gap to step
    train = study.train_for(samples)
    if study.step != "auto":
        try:
            return {s.name: step_for(train, s.experiment, study.step) for s in study.experiments}
        except ValueError as exc:  # a sampled row stiffer than the nominal drive
            rule = str(exc).split(": ", 1)[1].rstrip(".")
            raise ValueError(
                f"{study.path}: `run.step` = {study.step!r}: {rule}, here that of the stiffest "
                "sampled realization."
            ) from None
    gaps = storage.half_gaps(samples)
    cases = [
        (train, s.experiment, gaps, study.gap_positions(s, samples), spec_gate(study, s.name))
        for s in study.experiments
    ]
    found = auto_steps(cases, study.step_tolerance, study.locate_events)
    if checks is not None:
        checks.update({s.name: c.as_dict() for s, c in zip(study.experiments, found, strict=True)})
    return {s.name: c.dt for s, c in zip(study.experiments, found, strict=True)}


def spec_gate(study: Study, name: str) -> list[str] | None:
    """The measures of experiment ``name`` that the study's specs name (as
    ``name.measure``), for its step check to hold; None where no spec names one (the
    check's default gate)."""
    outputs = (s.output.split(".", 1) for s in study.analyses.get("specs", []))
    held = [o[1] for o in outputs if len(o) == 2 and o[0] == name]
    return list(dict.fromkeys(held)) or None


def compute_chunk(study: Study, samples: pd.DataFrame, name: str, dt: float):
    """Simulate one chunk of realizations of experiment ``name``.

    Returns the metrics (one row per realization: the kernel's running metrics,
    ``status`` and the experiment's response measures) and the kept traces or None. A
    jammed realization (:meth:`Study.simulated`) is not simulated: its row has the status
    ``jammed`` and NaN metrics, its traces NaN.
    """
    running = study.simulated(samples)
    if len(running) == len(samples):
        return _simulate_chunk(study, samples, name, dt)
    index = samples.index
    if len(running):
        metrics, traces = _simulate_chunk(study, running, name, dt)
        metrics = metrics.reindex(index)
    else:
        columns = [*study.experiment(name).metrics(study.stages), "status"]
        metrics, traces = pd.DataFrame(np.nan, index=index, columns=columns), None
    metrics["status"] = metrics["status"].fillna(JAMMED).astype(np.int64)
    kept = index[index < study.trace_realizations].to_numpy()
    if len(kept) and study.traces:
        traces = _jammed_traces(study, name, kept) if traces is None else traces
        traces = traces.reindex(realization=kept)
    return metrics, traces


def _jammed_traces(study: Study, name: str, kept) -> xr.Dataset:
    """NaN traces of the kept realizations ``kept`` of a chunk where all of them jammed,
    on the experiment's output times (as the kernel's: ``output_points + 1`` of them)."""
    experiment = study.experiment(name).experiment
    time = np.arange(experiment.output_points + 1) * experiment.output_dt
    nan = np.full((len(kept), time.size), np.nan)
    return xr.Dataset(
        {channel: (("realization", "time"), nan) for channel in study.traces},
        coords={"realization": kept, "time": ("time", time, {"units": "s"})},
    )


def _simulate_chunk(study: Study, samples: pd.DataFrame, name: str, dt: float):
    """:func:`compute_chunk` of rows that all have a gap."""
    spec = study.experiment(name)
    experiment = spec.experiment
    index = samples.index.to_numpy()
    keep = index < study.trace_realizations
    channels = set(study.traces if keep.any() else ())
    response = experiment.response_channel(study.stages)
    if response is not None:
        channels.add(response)
    ds = simulate(
        study.train_for(samples),
        experiment,
        storage.half_gaps(samples),
        gap_position=study.gap_positions(spec, samples),
        dt=dt,
        channels=sorted(channels),
        progress=False,
        backend=study.backend,
        locate_events=study.locate_events,
    )
    ds = ds.assign_coords(realization=index)
    metrics = ds.drop_dims("time").to_dataframe()
    metrics = metrics.drop(columns=[v for v in metrics.columns if v.startswith("half_gap")])
    if response is not None:
        metrics = metrics.join(experiment.response_table(ds, response))
    traces = ds[list(study.traces)].isel(realization=np.nonzero(keep)[0]) if keep.any() else None
    return metrics, traces


class _Chunk:
    """One chunk of realizations ``lo .. hi - 1`` of one experiment, and its files."""

    def __init__(self, out: Path, study: Study, manifest: dict, name: str, lo: int, hi: int):
        self.name, self.lo, self.hi = name, lo, hi
        stem = storage.inside(out, storage.chunk_stem(name, lo, hi))
        self.metrics, self.traces = stem.with_suffix(".parquet"), stem.with_suffix(".nc")
        self.stamp = storage.stamp(
            manifest["digest"], lo, hi, experiment=name, dt=manifest["dt"][name]
        )
        self.columns = [*study.experiment(name).metrics(study.stages), "status"]
        kept = min(hi, study.trace_realizations)
        self.kept = list(range(lo, kept)) if study.traces and kept > lo else []
        self.channels = study.traces

    def problem(self) -> str | None:
        """Why the chunk's files cannot be used: None when they can, "" when they are
        not there yet, else what is wrong with them."""
        if not self.metrics.exists():
            return ""
        try:
            self.read()
            if self.kept:
                ds = storage.read_netcdf(self.traces, self.stamp, self.channels)
                if ds.realization.values.tolist() != self.kept:
                    raise FolderError(f"{self.traces}: damaged (other realizations).")
        except FolderError as exc:
            return str(exc)
        return None

    def read(self) -> pd.DataFrame:
        """The chunk's metrics, checked (:class:`~tolstack.results.storage.FolderError` if not
        this chunk's)."""
        table = storage.read_parquet(self.metrics, self.stamp, self.columns)
        if table.index.tolist() != list(range(self.lo, self.hi)):
            raise FolderError(f"{self.metrics}: damaged (other realizations).")
        return table

    def write(self, metrics: pd.DataFrame, traces) -> None:
        if traces is not None:
            atomic_write(self.traces, lambda p: storage.write_netcdf(p, traces, self.stamp))
        atomic_write(self.metrics, lambda p: storage.write_parquet(p, metrics, self.stamp))


def run_study(study: Study, out, scheduler: str | None = None, progress: bool = True) -> dict:
    """Run (or resume) ``study`` into the folder ``out``, then each tolerance class its
    dynamic specs need into ``out/classes/<class>/`` (:mod:`tolstack.study.classes`) and,
    with ``[analyses] decide = "sequential"``, the batches each undecided class needs,
    look by look, into ``out/classes/<class>/batches/<k>/``; return the study's manifest.

    Parameters
    ----------
    study : Study
    out : path-like
        Results folder; created if needed. A folder holding results of a different
        study file, or a damaged or edited manifest, is refused
        (:class:`~tolstack.results.storage.FolderError`), as is a folder another run holds.
    scheduler : None, "dask" or "tcp://HOST:PORT"
        None runs the chunks here; "dask" on a ``dask.distributed.LocalCluster``; an
        address on that existing scheduler, connected before anything is drawn.
    progress : bool
        Show a progress bar with realizations per second and the time left.

    With ``[run] backend = "cuda"`` the chunks run on the GPU (here, or on each Dask
    worker's), refused before anything is written where it cannot run; the step check
    of ``step = "auto"`` runs on the CPU.
    """
    out = Path(out)
    check_scheduler(scheduler)
    if study.backend == "cuda" and (problem := cuda_problem()):
        raise ValueError(f"{study.path}: `run.backend` = 'cuda': {problem}.")
    for spec in study.experiments:  # before anything is written
        storage.inside(out, storage.chunk_stem(spec.name, 0, 1))
        storage.inside(out, storage.traces_file(spec.name))
    make_folder(out)
    with folder_lock(out):
        remove_temporaries(out)
        manifest = manifest_for(study, out)
        with _client(scheduler) as client:
            manifest = _run(study, out, manifest, client, scheduler, progress)
            for name, derived in class_studies(study).items():
                target = storage.inside(out, storage.class_folder(name))
                _run_class(derived, target, client, scheduler, progress, manifest["dt"])
            while batches := next_batches(open_results(out), study):
                for derived, target in batches:
                    _run_class(derived, target, client, scheduler, progress, manifest["dt"])
            return manifest


def _run_class(derived: Study, target: Path, client, scheduler, progress, steps) -> None:
    """Run (or resume) a tolerance class's realizations (:mod:`tolstack.study.classes`) into
    its folder ``target``, like the study itself: its own manifest, lock and chunks, at
    the study's ``steps`` (experiment -> s; a class shares the study's physical
    parameter draws, so the step the study checked serves it: no check of its own; a
    later batch of a sequential decision draws them anew from the same laws, and a
    realization the step did not hold would fail and count as out of spec)."""
    replace_changed_class(derived, target)
    make_folder(target)
    with folder_lock(target):
        remove_temporaries(target)
        steps = {s.name: steps[s.name] for s in derived.experiments}
        _run(derived, target, manifest_for(derived, target), client, scheduler, progress, steps)


def _run(study, out, manifest, client, scheduler, progress, steps=None) -> dict:
    """Run (or resume) ``study``'s chunks into ``out``; its steps are ``steps``
    (experiment -> s) when given, else :func:`step_sizes`' (checked first with
    ``[run] step = "auto"``)."""
    if progress:
        _prepare_dynamics(study)
    if not (out / storage.MANIFEST).exists():
        write_manifest(out, manifest)  # first, before any sample
    copy_study(study, out)
    samples = samples_of(study, out, manifest)
    if "dt" not in manifest:
        if progress and study.step == "auto" and steps is None:
            say(f"{study.name}: checking each experiment's step against half of it")
        checks = {}
        manifest["dt"] = step_sizes(study, samples, checks) if steps is None else steps
        if checks:
            manifest["step_check"] = checks
        for name, check in checks.items():
            warning = failure(name, check)
            if warning:
                say(f"{study.name}: warning: {warning}")
        manifest["samples_sha256"] = storage.frame_digest(samples)
        write_manifest(out, manifest)
    chunks = [
        _Chunk(out, study, manifest, spec.name, lo, min(lo + study.chunk, len(samples)))
        for spec in study.experiments
        for lo in range(0, len(samples), study.chunk)
    ]
    pending = []
    for chunk in chunks:
        problem = chunk.problem()
        if problem:
            say(f"{problem} Computing the chunk again.")
        if problem is not None:
            pending.append(chunk)
    ran = sum(c.hi - c.lo for c in pending)
    total = len(samples) * len(study.experiments)
    started = time.perf_counter()
    bar = tqdm(
        total=total,
        initial=total - ran,
        unit="realization",
        disable=not progress,
        desc=study.name,
        smoothing=0.1,
    )
    for chunk, (metrics, traces) in _execute(study, samples, manifest["dt"], pending, client):
        chunk.write(metrics, traces)
        bar.update(chunk.hi - chunk.lo)
    bar.close()
    seconds = time.perf_counter() - started
    results = _assemble(study, out, chunks, manifest["digest"])
    failed = int((results["status"] != 0).sum())
    manifest["runs"].append(
        {
            "finished": datetime.now(UTC).isoformat(timespec="seconds"),
            "seconds": round(seconds, 3),
            "realizations_run": ran,
            "scheduler": scheduler or "local",
            "backend": study.backend,
            "locate_events": study.locate_events,
            "host": platform.node(),
        }
    )
    manifest["failed_realizations"] = failed
    write_manifest(out, manifest)
    rate = f", {ran / seconds:.1f} realizations/s" if ran and seconds > 0 else ""
    experiments = len(study.experiments)
    print(
        f"{study.name}: {len(samples)} realizations x {experiments} "
        f"experiment{'s' * (experiments != 1)}, "
        f"{len(results) - failed} ok, {failed} failed; ran {ran} in {seconds:.1f} s{rate} "
        f"-> {out}"
    )
    return manifest


def _prepare_dynamics(study: Study) -> None:
    """Load the kernel for the study's stage count, saying so where it compiles: a
    minute or so on a machine's first run, which would otherwise pass in silence."""
    if is_cached(study.stages, study.locate_events):
        prepare(study.stages, study.locate_events)
        return
    say(f"{study.name}: compiling the dynamics for {study.stages} stages (once; cached afterwards)")
    started = time.perf_counter()
    prepare(study.stages, study.locate_events)
    say(f"{study.name}: compiled in {time.perf_counter() - started:.0f} s")


def check_scheduler(scheduler) -> None:
    """Refuse a ``scheduler`` that is not None, "dask" or ``tcp://HOST:PORT``."""
    if scheduler is None or scheduler == "dask":
        return
    if not isinstance(scheduler, str) or not SCHEDULER.fullmatch(scheduler):
        raise ValueError(
            f"`scheduler` = {scheduler!r}: must be 'dask' (a local cluster) or the address "
            "tcp://HOST:PORT of a running `dask scheduler`."
        )


@contextlib.contextmanager
def _client(scheduler):
    """A Dask client of ``scheduler`` (None: no client), connected before the samples."""
    if scheduler is None:
        yield None
        return
    from dask.distributed import Client, LocalCluster

    if scheduler == "dask":
        cluster = LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        )
        with cluster, Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise ValueError(
            f"`scheduler` = {scheduler!r}: cannot connect within {CONNECT_TIMEOUT} "
            f"({type(exc).__name__}); is `dask scheduler` running there?"
        ) from None
    with client:
        yield client


def _execute(study, samples, dts, pending, client):
    """Yield ``(chunk, result)`` as chunks finish, here or on Dask workers; here on the
    GPU, in batches (:func:`_batches`)."""
    if client is None and study.backend == "cuda":
        for batch in _batches(pending):
            rows = np.concatenate([np.arange(c.lo, c.hi) for c in batch])
            name = batch[0].name
            metrics, traces = compute_chunk(study, samples.iloc[rows], name, dts[name])
            for c in batch:
                kept = traces is not None and c.kept
                yield (
                    c,
                    (
                        metrics.loc[range(c.lo, c.hi)],
                        traces.sel(realization=c.kept) if kept else None,
                    ),
                )
        return
    if client is None:
        for c in pending:
            yield c, compute_chunk(study, samples.iloc[c.lo : c.hi], c.name, dts[c.name])
        return
    from dask.distributed import as_completed

    futures = {
        client.submit(
            compute_chunk, study, samples.iloc[c.lo : c.hi], c.name, dts[c.name], pure=False
        ): c
        for c in pending
    }
    for future in as_completed(futures):
        yield futures[future], future.result()


def _batches(pending):
    """The pending chunks in batches of one experiment and at most :data:`GPU_BATCH`
    realizations, one GPU launch each: a chunk of a few dozen realizations would leave
    a GPU all but idle, and each realization is independent of the others, so a batch
    gives each chunk the numbers it would get alone. The chunks' files are written as
    their batch finishes, so memory stays bounded and a killed run resumes the same."""
    batch = []
    for chunk in pending:
        if batch and (
            chunk.name != batch[0].name
            or sum(c.hi - c.lo for c in batch) + chunk.hi - chunk.lo > GPU_BATCH
        ):
            yield batch
            batch = []
        batch.append(chunk)
    if batch:
        yield batch


def _assemble(study: Study, out: Path, chunks, digest: str) -> pd.DataFrame:
    """Join the chunk files into ``results.parquet`` and ``traces_<experiment>.nc``,
    stamped with the folder's ``digest``."""
    whole = study.realizations
    frames = []
    for spec in study.experiments:
        mine = [c for c in chunks if c.name == spec.name]
        table = pd.concat([c.read() for c in mine])
        frames.append(table.assign(experiment=spec.name).set_index("experiment", append=True))
        kept = [storage.read_netcdf(c.traces, c.stamp) for c in mine if c.kept]
        if kept:
            traces = xr.concat(kept, dim="realization")
            stamp = storage.stamp(digest, 0, whole, experiment=spec.name)
            path = storage.inside(out, storage.traces_file(spec.name))
            atomic_write(path, lambda p, t=traces, s=stamp: storage.write_netcdf(p, t, s))
    results = pd.concat(frames).reorder_levels(["experiment", "realization"]).sort_index()
    stamp = storage.stamp(digest, 0, whole)
    atomic_write(out / storage.RESULTS, lambda p: storage.write_results(p, results, study, stamp))
    return results
