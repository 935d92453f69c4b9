"""Run a study in resumable chunks, locally or on Dask workers, into a results folder
(its layout and names are :mod:`tolstack.results`').

Every file is written under a temporary name and renamed, so a killed run leaves only
whole files; the same command then runs only the chunks that are missing. A
realization's result depends on nothing but its own inputs and the study's step size,
so chunk size, order and scheduler do not change a bit of it.
"""

from __future__ import annotations

import json
import os
import platform
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
from tqdm import tqdm

from tolstack import results as folder
from tolstack.simulate import simulate, step_for
from tolstack.study import Study
from tolstack.studyfile import StudyError

PACKAGES = ("tolstack", "numpy", "scipy", "numba", "pandas", "xarray", "pyarrow", "SALib")


def atomic_write(path: Path, write) -> None:
    """Call ``write(tmp)`` on a temporary name beside ``path``, then rename it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write(tmp)
    os.replace(tmp, path)


def step_sizes(study: Study, samples: pd.DataFrame) -> dict[str, float]:
    """The RK4 step [s] each experiment runs with for the whole study (the smallest
    stable step of all realizations, shortened to divide the output interval), so that
    chunking cannot change the results."""
    train = study.train_for(samples)
    return {spec.name: step_for(train, spec.experiment) for spec in study.experiments}


def compute_chunk(study: Study, samples: pd.DataFrame, name: str, dt: float):
    """Simulate one chunk of realizations of experiment ``name``.

    Returns the metrics (one row per realization: the kernel's running metrics,
    ``status`` and the experiment's response measures) and the kept traces or None.
    """
    spec = study.experiment(name)
    experiment = spec.experiment
    index = samples.index.to_numpy()
    keep = index < study.trace_realizations
    channels = set(study.traces if keep.any() else ())
    if experiment.response_channel is not None:
        channels.add(experiment.response_channel)
    ds = simulate(
        study.train_for(samples),
        experiment,
        folder.half_gaps(samples),
        gap_position=study.gap_positions(spec, samples),
        dt=dt,
        channels=sorted(channels),
        progress=False,
    )
    ds = ds.assign_coords(realization=index)
    metrics = ds.drop_dims("time").to_dataframe()
    metrics = metrics.drop(columns=[v for v in metrics.columns if v.startswith("half_gap")])
    if experiment.response_channel is not None:
        metrics = metrics.join(_responses(experiment, ds))
    traces = ds[list(study.traces)].isel(realization=np.nonzero(keep)[0]) if keep.any() else None
    return metrics, traces


def _responses(experiment, ds) -> pd.DataFrame:
    """The experiment's response measures per realization (NaN where it failed)."""
    t = ds.time.values
    trace = ds[experiment.response_channel].values
    nan = pd.Series(np.nan, index=list(experiment.RESPONSES))
    rows = [
        experiment.responses(t, trace[j]) if ok else nan
        for j, ok in enumerate(ds.status.values == 0)
    ]
    return pd.DataFrame(rows, index=ds.realization.to_index())


class _Chunk:
    def __init__(self, out: Path, name: str, lo: int, hi: int):
        self.name, self.lo, self.hi = name, lo, hi
        stem = out / folder.chunk_stem(name, lo, hi)
        self.metrics, self.traces = stem.with_suffix(".parquet"), stem.with_suffix(".nc")

    def done(self) -> bool:
        return self.metrics.exists()

    def write(self, metrics: pd.DataFrame, traces) -> None:
        if traces is not None:
            atomic_write(self.traces, traces.to_netcdf)
        atomic_write(self.metrics, metrics.to_parquet)


def run_study(study: Study, out, scheduler: str | None = None, progress: bool = True) -> dict:
    """Run (or resume) ``study`` into the folder ``out``; return the manifest.

    Parameters
    ----------
    study : Study
    out : path-like
        Results folder; created if needed. A folder holding results of a different
        study file is refused.
    scheduler : None, "dask" or "tcp://HOST:PORT"
        None runs the chunks here; "dask" on a ``dask.distributed.LocalCluster``; an
        address on that existing scheduler.
    progress : bool
        Show a progress bar with realizations per second and the time left.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = _manifest(study, out)
    if not (out / folder.STUDY).exists():
        atomic_write(out / folder.STUDY, lambda p: p.write_bytes(study.path.read_bytes()))
    samples_path = out / folder.SAMPLES
    if not samples_path.exists():
        atomic_write(samples_path, study.samples().to_parquet)
    samples = pd.read_parquet(samples_path)
    if "dt" not in manifest:
        manifest["dt"] = step_sizes(study, samples)
    dts = manifest["dt"]
    _write_manifest(out, manifest)

    chunks = [
        _Chunk(out, spec.name, lo, min(lo + study.chunk, len(samples)))
        for spec in study.experiments
        for lo in range(0, len(samples), study.chunk)
    ]
    pending = [c for c in chunks if not c.done()]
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
    for chunk, (metrics, traces) in _execute(study, samples, dts, pending, scheduler):
        chunk.write(metrics, traces)
        bar.update(chunk.hi - chunk.lo)
    bar.close()
    seconds = time.perf_counter() - started
    _assemble(study, out, chunks)
    results = pd.read_parquet(out / folder.RESULTS)
    failed = int((results["status"] != 0).sum())
    manifest["runs"].append(
        {
            "finished": datetime.now(UTC).isoformat(timespec="seconds"),
            "seconds": round(seconds, 3),
            "realizations_run": ran,
            "scheduler": scheduler or "local",
            "host": platform.node(),
        }
    )
    manifest["failed_realizations"] = failed
    _write_manifest(out, manifest)
    rate = f", {ran / seconds:.1f} realizations/s" if ran and seconds > 0 else ""
    print(
        f"{study.name}: {len(samples)} realizations x {len(study.experiments)} experiments, "
        f"{len(results) - failed} ok, {failed} failed; ran {ran} in {seconds:.1f} s{rate} "
        f"-> {out}"
    )
    return manifest


def _write_manifest(out: Path, manifest: dict) -> None:
    atomic_write(out / folder.MANIFEST, lambda p: p.write_text(json.dumps(manifest, indent=2)))


def _manifest(study: Study, out: Path) -> dict:
    path = out / folder.MANIFEST
    if path.exists():
        manifest = json.loads(path.read_text())
        if manifest["digest"] != study.digest:
            raise StudyError(
                f"{out} holds results of a different study file (sha256 {manifest['digest'][:12]}"
                f", this one {study.digest[:12]}); refusing to mix them: use another --out "
                "or remove the folder."
            )
        return manifest
    versions = {}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {
        "study": str(study.path),
        "name": study.name,
        "digest": study.digest,
        "seed": study.seed,
        "method": study.method,
        "realizations": study.realizations,
        "chunk": study.chunk,
        "versions": versions,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "runs": [],
    }


def _execute(study, samples, dts, pending, scheduler):
    """Yield ``(chunk, result)`` as chunks finish, here or on Dask workers."""
    if scheduler is None:
        for c in pending:
            yield c, compute_chunk(study, samples.iloc[c.lo : c.hi], c.name, dts[c.name])
        return
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        if scheduler == "dask"
        else None
    )
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            futures = {
                client.submit(
                    compute_chunk, study, samples.iloc[c.lo : c.hi], c.name, dts[c.name], pure=False
                ): c
                for c in pending
            }
            for future in as_completed(futures):
                yield futures[future], future.result()
    finally:
        if cluster is not None:
            cluster.close()


def _assemble(study: Study, out: Path, chunks) -> None:
    """Join the chunk files into ``results.parquet`` and ``traces_<experiment>.nc``."""
    frames = []
    for spec in study.experiments:
        mine = [c for c in chunks if c.name == spec.name]
        table = pd.concat([pd.read_parquet(c.metrics) for c in mine])
        frames.append(table.assign(experiment=spec.name).set_index("experiment", append=True))
        kept = [c.traces for c in mine if c.traces.exists()]
        if kept:
            traces = xr.concat([xr.load_dataset(p) for p in kept], dim="realization")
            atomic_write(out / folder.traces_file(spec.name), traces.to_netcdf)
    results = pd.concat(frames).reorder_levels(["experiment", "realization"]).sort_index()
    atomic_write(out / folder.RESULTS, lambda p: folder.write_results(p, results, study))
