"""The files of a results folder: their names, how each is written and read back
strictly, and the manifest.

Layout of a results folder::

    manifest.json          study file hash, seed, package versions, step sizes, runs
    study.toml             the study file, as run
    samples.parquet        every realization's inputs, drawn once, written first
    chunks/<experiment>/<first>-<last>.parquet   one finished chunk of metrics
    chunks/<experiment>/<first>-<last>.nc        its kept traces, if any
    results.parquet        all metrics, one row per (experiment, realization)
    traces_<experiment>.nc the kept traces, assembled
    classes/<class>/       a candidate tolerance class's own realizations, a results
                           folder of its own (tolstack.study.classes)
    .lock                  the advisory lock of the run writing the folder

Every data file carries, in its own metadata (the Parquet schema's ``tolstack`` key, the
netCDF attribute ``tolstack``), the study file's sha256 and the realization range it
holds, so that a file from another run, another study or another place in the folder is
recognised as foreign (:func:`read_parquet`, :func:`read_netcdf`); the manifest carries
a checksum of what identifies the run (:func:`read_manifest`).

:mod:`tolstack.study.runner` writes it through the names below; the decisions and the
report read it through :class:`~tolstack.results.folder.Results`. Nothing here imports
numba.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import xarray as xr

from tolstack.columns import CASE, half_gap_column
from tolstack.dynamics.channels import kernel_metrics
from tolstack.results import labels

MANIFEST = "manifest.json"
STUDY = "study.toml"
SAMPLES = "samples.parquet"
RESULTS = "results.parquet"
CHUNKS = "chunks"
CLASSES = "classes"
LOCK = ".lock"
STAMP = "tolstack"  # key of each data file's own metadata


# the manifest's entries that identify a run; its checksum covers them and every other
# entry but the checksum itself (runs, versions, study, ...)
IDENTITY = ("name", "digest", "seed", "method", "realizations", "chunk", "created")
IDENTITY_LATER = ("dt", "samples_sha256")  # added once the samples are drawn
CHECKSUM = "checksum"
# the type of each entry of a manifest's runs a reader trusts
RUN_ENTRIES = {
    "finished": str,
    "seconds": (int, float),
    "realizations_run": int,
    "scheduler": str,
    "host": str,
}


class FolderError(ValueError):
    """A results folder, or a file in it, that cannot be used as it is; the message
    names the file, what is wrong with it and what to do.

    ``foreign`` is True for a whole, readable file of another run (another study file,
    seed or realization range), False for a damaged or missing one.
    """

    def __init__(self, message: str, foreign: bool = False):
        super().__init__(message)
        self.foreign = foreign


def inside(out: Path, relative) -> Path:
    """``out / relative``, refused (:class:`FolderError`) unless it stays inside ``out``."""
    path = Path(out) / relative
    if not path.resolve().is_relative_to(Path(out).resolve()):
        raise FolderError(
            f"`{relative}`: leaves the results folder {out}; experiment names must be "
            "identifiers (letters, digits, _ and -)."
        )
    return path


def stamp(digest: str, lo: int, hi: int, **more) -> dict:
    """The metadata every data file carries: the study's sha256 and the realizations
    ``lo .. hi - 1`` it holds, plus ``more`` (experiment, step size)."""
    return {"digest": digest, "realizations": [int(lo), int(hi)], **more}


def check_stamp(path: Path, found, expect: dict) -> None:
    if not isinstance(found, dict):
        raise FolderError(
            f"{path}: carries no tolstack metadata: not written by this study's run.",
            foreign=True,
        )
    for key, value in expect.items():
        if found.get(key) != value:
            raise FolderError(
                f"{path}: belongs to another run ({key} {found.get(key)!r}, this run's {value!r}).",
                foreign=True,
            )


def damaged(path: Path, exc: Exception) -> FolderError:
    if isinstance(exc, FileNotFoundError):
        return FolderError(f"{path}: missing.")
    reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
    return FolderError(f"{path}: damaged (cannot be read: {reason}).")


def write_parquet(path, frame: pd.DataFrame, meta: dict, units: dict | None = None) -> None:
    """Write ``frame`` with ``meta`` in its schema metadata and page checksums; with
    ``units`` (column -> unit), each such column's unit and long name in its field
    metadata (``unit``, ``long_name``)."""
    table = pa.Table.from_pandas(frame)
    if units:
        fields = [
            f.with_metadata({"unit": units[f.name], "long_name": labels.describe(f.name)[0]})
            if f.name in units
            else f
            for f in table.schema
        ]
        table = table.cast(pa.schema(fields, metadata=table.schema.metadata))
    metadata = {**(table.schema.metadata or {}), STAMP.encode(): json.dumps(meta).encode()}
    pq.write_table(table.replace_schema_metadata(metadata), path, write_page_checksum=True)


def read_parquet(path, expect: dict, columns=None) -> pd.DataFrame:
    """A Parquet file of a results folder, checked: readable (page checksums), its
    metadata matching ``expect``, and with exactly ``columns`` (a set) if given;
    :class:`FolderError` naming the file otherwise."""
    path = Path(path)
    try:
        table = pq.read_table(path, page_checksum_verification=True)
        frame = table.to_pandas()
        found = json.loads((table.schema.metadata or {}).get(STAMP.encode(), b"null"))
    except Exception as exc:  # noqa: BLE001 - any failure to read is damage
        raise damaged(path, exc) from None
    check_stamp(path, found, expect)
    if columns is not None and set(frame.columns) != set(columns):
        missing = sorted(set(columns) - set(frame.columns))
        extra = sorted(set(frame.columns) - set(columns))
        raise FolderError(f"{path}: damaged (columns missing {missing}, unexpected {extra}).")
    return frame


def write_netcdf(path, ds: xr.Dataset, meta: dict) -> None:
    """Write ``ds`` with ``meta`` in its attributes and a Fletcher-32 checksum on
    every variable."""
    ds = ds.assign_attrs({STAMP: json.dumps(meta)})
    encoding = {v: {"fletcher32": True} for v in ds.data_vars}
    ds.to_netcdf(path, engine="netcdf4", encoding=encoding)


def read_netcdf(path, expect: dict, variables=None) -> xr.Dataset:
    """A netCDF file of a results folder, checked like :func:`read_parquet`: opened
    lazily, its declared size checked against the file's (:func:`check_declared`) and
    only then loaded."""
    path = Path(path)
    try:
        with xr.open_dataset(path, engine="netcdf4") as lazy:
            check_declared(path, lazy)
            ds = lazy.load()
        found = json.loads(ds.attrs.get(STAMP, "null"))
    except FolderError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure to read is damage
        raise damaged(path, exc) from None
    check_stamp(path, found, expect)
    if variables is not None and set(ds.data_vars) != set(variables):
        raise FolderError(
            f"{path}: damaged (variables {sorted(ds.data_vars)}, expected {sorted(variables)})."
        )
    return ds


def check_declared(path: Path, ds: xr.Dataset) -> None:
    """Refuse a lazily opened netCDF whose variables declare more bytes than the file
    could hold (tolstack writes them uncompressed: at most the file's size, plus the
    coordinates' and a MiB of slack), before any of them is read."""
    declared = sum(v.dtype.itemsize * v.size for v in ds.variables.values())
    held = path.stat().st_size
    if declared > 2 * held + 2**20:
        raise FolderError(
            f"{path}: damaged (its variables declare {declared / 2**30:.3g} GiB, the file "
            f"holds {held / 2**30:.3g} GiB)."
        )


def check_dtypes(path: Path, frame: pd.DataFrame, integer=(), text=(), boolean=()) -> None:
    """Refuse a table whose columns are not float64 (the columns ``integer``: integers;
    ``text``: strings or missing; ``boolean``: booleans)."""
    for column in frame.columns:
        values = frame[column]
        if column in boolean:
            ok = values.dtype == np.bool_
        elif column in integer:
            ok = values.dtype.kind in "iu"
        elif column in text:
            ok = pd.api.types.is_string_dtype(values) or bool(values.isna().all())
            ok = ok and all(isinstance(v, str) for v in values.dropna())
        else:
            ok = values.dtype == np.float64
        if not ok:
            raise FolderError(
                f"{path}: damaged (column {column!r} holds {values.dtype}, not "
                f"{_kind(column, integer, text, boolean)})."
            )


def _kind(column, integer, text, boolean) -> str:
    if column in boolean:
        return "booleans"
    return "integers" if column in integer else "text" if column in text else "float64"


def frame_digest(frame: pd.DataFrame) -> str:
    """sha256 of a table's index, column names and values, the same before and after a
    Parquet round trip."""
    h = hashlib.sha256(json.dumps([str(c) for c in frame.columns]).encode())
    h.update(np.asarray(frame.index, dtype=np.int64).tobytes())
    for column in frame.columns:
        values = frame[column]
        if pd.api.types.is_numeric_dtype(values) and not pd.api.types.is_bool_dtype(values):
            h.update(values.to_numpy(dtype=np.float64).tobytes())
        else:
            h.update(json.dumps([None if pd.isna(v) else str(v) for v in values]).encode())
    return h.hexdigest()


def manifest_checksum(manifest: dict) -> str:
    """sha256 of every entry of a manifest but its checksum (:data:`IDENTITY` and the
    rest: runs, versions, the study's path, ...)."""
    entries = {k: v for k, v in manifest.items() if k != CHECKSUM}
    return hashlib.sha256(json.dumps(entries, sort_keys=True).encode()).hexdigest()


def _bad_runs(runs) -> str | None:
    """What is wrong with a manifest's ``runs``, or None."""
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        return "runs must be a list of tables"
    for i, run in enumerate(runs):
        for key, kind in RUN_ENTRIES.items():
            value = run.get(key)
            if isinstance(value, bool) or not isinstance(value, kind):
                return f"runs[{i}].{key} = {value!r} is not a {getattr(kind, '__name__', 'number')}"
    return None


def read_manifest(path) -> dict:
    """The manifest at ``path``, refused (:class:`FolderError`) when it is missing, not
    JSON, not a manifest, or edited (its checksum does not match its entries)."""
    path = Path(path)
    try:
        manifest = json.loads(path.read_text())
    except Exception as exc:  # noqa: BLE001 - any failure to read is damage
        raise damaged(path, exc) from None
    required = (*IDENTITY, "versions", "runs", CHECKSUM)
    missing = [k for k in required if not isinstance(manifest, dict) or k not in manifest]
    if not missing and all("seconds" in r for r in manifest["runs"] if isinstance(r, dict)):
        bad = _bad_runs(manifest["runs"])
    else:
        missing, bad = missing or ["runs[].seconds"], None
    if missing:
        raise FolderError(f"{path}: not a tolstack manifest (missing {', '.join(missing)}).")
    if bad:
        raise FolderError(f"{path}: damaged ({bad}).")
    if manifest[CHECKSUM] != manifest_checksum(manifest):
        raise FolderError(
            f"{path}: edited or damaged (its checksum does not match its entries); the run "
            "it describes cannot be trusted."
        )
    return manifest


def traces_file(experiment: str) -> str:
    """File name of an experiment's assembled traces."""
    return f"traces_{experiment}.nc"


def class_folder(name: str) -> Path:
    """Path (relative to the folder) of the results of tolerance class ``name``."""
    return Path(CLASSES) / name


def chunk_stem(experiment: str, lo: int, hi: int) -> Path:
    """Path (relative to the folder, without suffix) of the chunk of realizations
    ``lo .. hi - 1`` of an experiment."""
    return Path(CHUNKS) / experiment / f"{lo:06d}-{hi - 1:06d}"


def half_gaps(samples: pd.DataFrame) -> np.ndarray:
    """Line-of-action half-gaps [m], shape (n, stages), of a study's samples."""
    stages = sum(c.endswith("half_gap_m") for c in samples.columns)
    return samples[[half_gap_column(k + 1) for k in range(stages)]].to_numpy()


def write_results(path, results: pd.DataFrame, study, meta: dict) -> None:
    """Write a study's assembled metrics (one row per experiment and realization) to
    ``path`` as Parquet (:func:`write_parquet` with the stamp ``meta``), each column's
    unit and long name in its field metadata: the kernel metrics' from
    :func:`tolstack.dynamics.channels.kernel_metrics`, the response measures' from the
    ``RESPONSES`` of each of ``study.experiments``. :attr:`Results.units` reads them
    back."""
    units = {name: unit for name, (_, unit, _) in kernel_metrics(study.stages).items()}
    for spec in study.experiments:
        units |= spec.experiment.RESPONSES
    units["status"] = "1"
    write_parquet(path, results, meta, units)


def column_units(path) -> dict[str, str]:
    """The ``unit`` of each column of a Parquet file that has one in its field metadata."""
    return {
        f.name: f.metadata[b"unit"].decode()
        for f in pq.read_schema(path)
        if f.metadata and b"unit" in f.metadata
    }


def sampled_rows(samples: pd.DataFrame) -> pd.DataFrame:
    """The sampled realizations of a study, without its fixed cases."""
    return samples[samples[CASE].isna()]


# what a drive with runout's realizations were simulated with (docs/model.md §2, "Runout")
RUNOUT_DYNAMICS = "the gap follows each gear's eccentricity"


def simulation_digest(doc: dict) -> str:
    """The sha256 of what a study's simulations depend on: the parsed study file without
    its ``[analyses]`` table and ``[[operating]]`` cases (specs, classes, costs, cases:
    they change the decisions and the class runs, whose own digests follow them, not the
    study's realizations), its ``[run] backend`` and a ``locate_events = false`` (the
    default), so that an edit there, or of a comment, reuses the results folder's
    realizations. A drive with runout adds
    :data:`RUNOUT_DYNAMICS`: its realizations simulated before the gap followed the gears'
    runout are not reused."""
    simulated = {k: v for k, v in doc.items() if k not in ("analyses", "operating")}
    if isinstance(simulated.get("run"), dict):
        # where the ensemble runs changes its numbers by round-off at most: a CPU run's
        # chunks serve a CUDA run of the same study and the other way round; and
        # `locate_events = false` is the default's kernel, bit for bit
        simulated["run"] = {
            k: v
            for k, v in simulated["run"].items()
            if k != "backend" and not (k == "locate_events" and v is False)
        }
    drive = doc.get("drive") if isinstance(doc.get("drive"), dict) else {}
    stages = drive.get("stages") if isinstance(drive.get("stages"), list) else []
    runouts = [s.get("runout") for s in stages if isinstance(s, dict)]
    if any(
        isinstance(r, dict) or (isinstance(r, list) and any(v != 0 for v in r)) for r in runouts
    ):
        simulated["runout dynamics"] = RUNOUT_DYNAMICS
    return hashlib.sha256(json.dumps(simulated, sort_keys=True, default=str).encode()).hexdigest()


def class_digest(study_digest: str, trailer: str) -> str:
    """The digest of a class run: that of its study's simulations and the comment lines
    its study.toml adds (:mod:`tolstack.study.classes`), so that only a class whose run
    changed runs again."""
    return hashlib.sha256((study_digest + trailer).encode()).hexdigest()


def study_digests(text: bytes) -> set[str]:
    """The digests a results folder of the study file ``text`` may carry: that of its
    simulations (:func:`simulation_digest`) and, for a folder written before edits of
    ``[analyses]`` reused its realizations, the file's sha256."""
    digests = {hashlib.sha256(text).hexdigest()}
    try:
        digests.add(simulation_digest(tomllib.loads(text.decode())))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        pass  # not a study file: only its bytes identify it
    return digests
