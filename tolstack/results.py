"""The results folder of a study: its file names, its column names, and :class:`Results`
to explore it in pandas, xarray and seaborn.

Layout of a results folder::

    manifest.json          study file hash, seed, package versions, step sizes, runs
    study.toml             the study file, as run
    samples.parquet        every realization's inputs, drawn once, written first
    chunks/<experiment>/<first>-<last>.parquet   one finished chunk of metrics
    chunks/<experiment>/<first>-<last>.nc        its kept traces, if any
    results.parquet        all metrics, one row per (experiment, realization)
    traces_<experiment>.nc the kept traces, assembled
    classes/<class>/       a candidate tolerance class's own realizations, a results
                           folder of its own (tolstack.classes)
    .lock                  the advisory lock of the run writing the folder

Every data file carries, in its own metadata (the Parquet schema's ``tolstack`` key, the
netCDF attribute ``tolstack``), the study file's sha256 and the realization range it
holds, so that a file from another run, another study or another place in the folder is
recognised as foreign (:func:`read_parquet`, :func:`read_netcdf`); the manifest carries
a checksum of what identifies the run (:func:`read_manifest`).

:mod:`tolstack.runner` writes it through the names below; :mod:`tolstack.analysis` and
:mod:`tolstack.report` read it through :class:`Results`. Nothing here imports numba.
"""

from __future__ import annotations

import hashlib
import json
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import xarray as xr

from tolstack import labels
from tolstack import validation as check
from tolstack.kernel.layout import STATUS

MANIFEST = "manifest.json"
STUDY = "study.toml"
SAMPLES = "samples.parquet"
RESULTS = "results.parquet"
CHUNKS = "chunks"
CLASSES = "classes"
LOCK = ".lock"
STAMP = "tolstack"  # key of each data file's own metadata
# the manifest's entries that identify a run; its checksum covers them
IDENTITY = ("name", "digest", "seed", "method", "realizations", "chunk", "created")
IDENTITY_LATER = ("dt", "samples_sha256")  # added once the samples are drawn

CASE = "case"  # a fixed case's name; None for a sampled realization
RETURN_DIFFERENCE = "return_difference_arcmin"  # the chain's, at the output shaft
# suffixes of the sampled inputs among the samples' columns
INPUT_SUFFIXES = ("thickness_um", "centre_distance_um", "_percent", "gap_position_fraction")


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


def _check_stamp(path: Path, found, expect: dict) -> None:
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


def _damaged(path: Path, exc: Exception) -> FolderError:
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
        raise _damaged(path, exc) from None
    _check_stamp(path, found, expect)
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
    """A netCDF file of a results folder, loaded and checked like :func:`read_parquet`."""
    path = Path(path)
    try:
        ds = xr.load_dataset(path, engine="netcdf4")
        found = json.loads(ds.attrs.get(STAMP, "null"))
    except Exception as exc:  # noqa: BLE001 - any failure to read is damage
        raise _damaged(path, exc) from None
    _check_stamp(path, found, expect)
    if variables is not None and set(ds.data_vars) != set(variables):
        raise FolderError(
            f"{path}: damaged (variables {sorted(ds.data_vars)}, expected {sorted(variables)})."
        )
    return ds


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
    """sha256 of the entries of a manifest that identify its run (:data:`IDENTITY`)."""
    identity = {k: manifest.get(k) for k in (*IDENTITY, *IDENTITY_LATER)}
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()


def read_manifest(path) -> dict:
    """The manifest at ``path``, refused (:class:`FolderError`) when it is missing, not
    JSON, not a manifest, or edited (its checksum does not match its entries)."""
    path = Path(path)
    try:
        manifest = json.loads(path.read_text())
    except Exception as exc:  # noqa: BLE001 - any failure to read is damage
        raise _damaged(path, exc) from None
    required = (*IDENTITY, "versions", "runs", "checksum")
    missing = [k for k in required if not isinstance(manifest, dict) or k not in manifest]
    runs = manifest.get("runs") if not missing else None
    if not missing and not (
        isinstance(runs, list) and all(isinstance(r, dict) and "seconds" in r for r in runs)
    ):
        missing = ["runs[].seconds"]
    if missing:
        raise FolderError(f"{path}: not a tolstack manifest (missing {', '.join(missing)}).")
    if manifest["checksum"] != manifest_checksum(manifest):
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


def tolerance_column(name: str) -> str:
    """Column of a sampled tolerance ``stageK.gearG.thickness`` or
    ``stageK.centre_distance`` [µm]."""
    return f"{name}_um"


def backlash_column(stage: int) -> str:
    """Column of stage ``stage``'s (1-based) circumferential backlash ``j_t`` [µm]."""
    return f"stage{stage}.backlash_um"


def stage_return_difference_column(stage: int) -> str:
    """Column of a stage's return difference on its driven shaft [arcmin]."""
    return f"stage{stage}.return_difference_arcmin"


def half_gap_column(stage: int) -> str:
    """Column of a stage's line-of-action half-gap [m]."""
    return f"stage{stage}.half_gap_m"


def gap_position_column(stage: int) -> str:
    """Column of the sampled initial place of the teeth in a stage's gap, in [-1, 1]."""
    return f"stage{stage}.gap_position_fraction"


def parameter_column(field: str, element: str) -> str:
    """Column of a sampled physical parameter [% of its nominal value]."""
    return f"{field}.{element}_percent"


def input_columns(samples: pd.DataFrame) -> list[str]:
    """The sampled inputs among a study's sample columns: tooth thicknesses and centre
    distances [µm], physical parameters [% of nominal] and initial gap positions."""
    return [c for c in samples.columns if c.endswith(INPUT_SUFFIXES)]


def half_gaps(samples: pd.DataFrame) -> np.ndarray:
    """Line-of-action half-gaps [m], shape (n, stages), of a study's samples."""
    stages = sum(c.endswith("half_gap_m") for c in samples.columns)
    return samples[[half_gap_column(k + 1) for k in range(stages)]].to_numpy()


def write_results(path, results: pd.DataFrame, study, meta: dict) -> None:
    """Write a study's assembled metrics (one row per experiment and realization) to
    ``path`` as Parquet (:func:`write_parquet` with the stamp ``meta``), each column's
    unit and long name in its field metadata: the kernel metrics' from
    :func:`tolstack.simulate.kernel_metrics`, the response measures' from the
    ``RESPONSES`` of each of ``study.experiments``. :attr:`Results.units` reads them
    back."""
    from tolstack.simulate import kernel_metrics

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


class Results:
    """A finished (or partly finished) study run.

    Attributes
    ----------
    manifest : dict
        Study file hash, seed, package versions, step sizes and runs.
    samples : pandas.DataFrame
        One row per realization: every sampled input and the return differences.
    metrics : pandas.DataFrame
        One row per (experiment, realization): kernel metrics, ``status`` and response
        measures.
    traces : dict of str to xarray.Dataset
        Kept traces per experiment (``realization``, ``time``).
    status : pandas.DataFrame
        Realization x experiment: ``"ok"``, ``"non-finite"`` or ``"diverged"``.
    units : dict of str to str
        The unit of every column of :attr:`samples` and :attr:`metrics`.
    """

    def __init__(self, path):
        self.path = Path(check.path("path", path))
        if not self.path.is_dir():
            what = "a file, not a folder" if self.path.exists() else "no such folder"
            raise FolderError(f"{path}: {what}.")
        if not (self.path / MANIFEST).exists():
            raise FolderError(f"{path}: no study results there (no {MANIFEST}).")
        self.manifest = read_manifest(self.path / MANIFEST)

    @classmethod
    def from_frames(cls, samples: pd.DataFrame, metrics: pd.DataFrame, manifest=None) -> Results:
        """Results held in memory (``samples`` and ``metrics`` as :attr:`samples` and
        :attr:`metrics` would read them), for analyses of results made elsewhere."""
        results = cls.__new__(cls)
        results.path = None
        results.manifest = dict(manifest or {})
        results.__dict__.update(samples=samples, metrics=metrics, traces={})
        return results

    def _stamp(self, **more) -> dict:
        return stamp(self.manifest["digest"], 0, self.manifest["realizations"], **more)

    @cached_property
    def samples(self) -> pd.DataFrame:
        path = self.path / SAMPLES
        frame = _indexed(read_parquet(path, self._stamp()), path)
        known = self.manifest.get("samples_sha256")
        if known is not None and frame_digest(frame) != known:
            raise FolderError(f"{path}: damaged (its sha256 differs from the manifest's).")
        return frame

    @cached_property
    def metrics(self) -> pd.DataFrame:
        if not (self.path / RESULTS).exists():
            raise FolderError(
                f"{self.path}: unfinished (no {RESULTS} yet); run the same `tolstack run` "
                "command again to finish it."
            )
        later = [k for k in IDENTITY_LATER if k not in self.manifest]
        if later:
            raise FolderError(
                f"{self.path / MANIFEST}: finished without {', '.join(later)}: written by another "
                "version of tolstack; run the study again into a new folder."
            )
        return _indexed(read_parquet(self.path / RESULTS, self._stamp()), self.path / RESULTS)

    @cached_property
    def traces(self) -> dict[str, xr.Dataset]:
        traces = {}
        for p in sorted(self.path.glob(traces_file("*"))):
            name = p.name.removeprefix("traces_").removesuffix(".nc")
            traces[name] = read_netcdf(p, self._stamp(experiment=name))
        return traces

    @cached_property
    def units(self) -> dict[str, str]:
        """Column -> unit of :attr:`samples` and :attr:`metrics`: the metrics' from the
        field metadata of ``results.parquet`` (:func:`write_results`), the samples' (and
        those of a folder written without them) from their names (:func:`labels.unit`)."""
        stored = {}
        if self.path is not None and (self.path / RESULTS).exists():
            stored = column_units(self.path / RESULTS)
        columns = [c for c in (*self.samples.columns, *self.metrics.columns) if c != CASE]
        return {c: stored[c] if c in stored else labels.unit(c) for c in columns}

    def label(self, name: str) -> str:
        """The engineering label of a column or an output, with its unit
        (:func:`tolstack.labels.label`): ``"gear 4 tooth thickness [µm]"``."""
        return labels.label(name, self.units, self.stages)

    @cached_property
    def classes(self) -> dict[str, Results]:
        """Class name -> the results of each simulated tolerance class in ``classes/``
        (:mod:`tolstack.classes`; :func:`tolstack.classes.class_results` checks them
        against the study)."""
        if self.path is None or not (self.path / CLASSES).is_dir():
            return {}
        folders = sorted(p for p in (self.path / CLASSES).iterdir() if (p / MANIFEST).exists())
        return {p.name: Results(p) for p in folders}

    @property
    def status(self) -> pd.DataFrame:
        return self.metrics["status"].map(dict(enumerate(STATUS))).unstack("experiment")

    @property
    def stages(self) -> int:
        """The drive's number of stages (its half-gap columns)."""
        return half_gaps(self.samples).shape[1]

    @property
    def sampled(self) -> pd.DataFrame:
        """:attr:`samples` without the fixed cases."""
        return sampled_rows(self.samples)

    @property
    def inputs(self) -> list[str]:
        """The columns of :attr:`samples` that were sampled (:func:`input_columns`)."""
        return input_columns(self.samples)

    def outputs(self) -> list[str]:
        """Every analysable output: the return difference and ``<experiment>.<metric>``
        for each metric of each experiment that varies."""
        names = [RETURN_DIFFERENCE]
        for experiment, table in self.metrics.groupby(level="experiment"):
            ok = table.drop(columns="status").dropna(axis=1, how="all")
            names += [f"{experiment}.{c}" for c in ok.columns if ok[c].nunique() > 1]
        return names

    def values(self, output: str, index: pd.Index) -> tuple[np.ndarray, np.ndarray]:
        """Values of ``output`` for the realizations ``index`` and whether each is usable
        (its experiment ran ok)."""
        if output == RETURN_DIFFERENCE:
            return self.samples.loc[index, output].to_numpy(), np.ones(len(index), bool)
        experiment, _, metric = str(output).partition(".")
        experiments = tuple(self.metrics.index.unique("experiment"))
        if experiment not in experiments or metric not in self.metrics.columns:
            raise ValueError(
                f"`output` = {output!r}: must be {RETURN_DIFFERENCE} or <experiment>.<metric> "
                f"of this study (its experiments: {', '.join(experiments)})."
            )
        table = self.metrics.xs(experiment, level="experiment").loc[index]
        return table[metric].to_numpy(), (table["status"] == 0).to_numpy()

    def table(self, experiment: str) -> pd.DataFrame:
        """Samples joined with one experiment's metrics: one row per realization."""
        check.one_of("experiment", experiment, tuple(self.metrics.index.unique("experiment")))
        return self.samples.join(self.metrics.xs(experiment, level="experiment"))

    def tidy(self) -> pd.DataFrame:
        """Long form for seaborn: ``experiment, realization, case, quantity, value, unit``
        for every metric (``case`` None for a sampled realization), with the numeric
        sample columns (inputs, return differences, gaps) beside them."""
        long = (
            self.metrics.drop(columns="status")
            .reset_index()
            .melt(id_vars=["experiment", "realization"], var_name="quantity", value_name="value")
            .dropna(subset=["value"])
        )
        long["unit"] = long["quantity"].map(self.units)
        numeric = self.samples.select_dtypes("number")
        long = long.merge(self.samples[[CASE]], left_on="realization", right_index=True)
        columns = ["experiment", "realization", CASE, "quantity", "value", "unit"]
        return long[columns].merge(numeric, left_on="realization", right_index=True)

    def to_excel(self, path) -> Path:
        """Write the results to an Excel workbook at ``path`` (needs openpyxl:
        ``pip install 'tolstack[excel]'``): one sheet per table (``samples``, the metrics
        of each experiment, ``status``, ``summary``) with engineering labels and units
        in the headers, and ``columns``: each header's id, long name and unit."""
        path = Path(check.path("path", path))
        if path.suffix != ".xlsx":
            raise ValueError(f"`path` = {str(path)!r}: must end in .xlsx (an Excel workbook).")
        try:
            import openpyxl  # noqa: F401
        except ImportError:
            raise ImportError(
                "Results.to_excel needs openpyxl: pip install 'tolstack[excel]'"
            ) from None
        sheets = {"samples": self.samples}
        for experiment, table in self.metrics.groupby(level="experiment", sort=False):
            sheets[f"metrics {experiment}"[:31]] = table.droplevel("experiment").dropna(
                axis=1, how="all"
            )
        sheets["status"] = self.status
        summary = self.summary().reset_index()
        summary.insert(2, "unit", summary["quantity"].map(self.units))
        sheets["summary"] = summary.set_index(["experiment", "quantity"])
        headers = {c: self.label(c) for c in self.units}
        sheets["columns"] = pd.DataFrame(
            {
                "long name": [labels.describe(c)[0] for c in headers],
                "unit": [self.units[c] for c in headers],
                "header": list(headers.values()),
            },
            index=pd.Index(list(headers), name="column"),
        )
        path = Path(path)
        with pd.ExcelWriter(path, engine="openpyxl") as writer:
            for name, frame in sheets.items():
                shown = (
                    frame
                    if name in ("columns", "summary", "status")
                    else frame.rename(columns=headers)
                )
                shown.to_excel(writer, sheet_name=name)
        return path

    def summary(self) -> pd.DataFrame:
        """Per experiment and metric: count, mean, std, percentiles and failed count."""
        rows = {}
        for experiment, table in self.metrics.groupby(level="experiment"):
            ok = table[table["status"] == 0].drop(columns="status")
            if len(ok):  # with every realization failed, keep the columns: count 0
                ok = ok.dropna(axis=1, how="all")
            stats = ok.describe(percentiles=[0.05, 0.5, 0.95]).T
            stats["failed"] = int((table["status"] != 0).sum())
            rows[experiment] = stats
        return pd.concat(rows, names=["experiment", "quantity"])


def open_results(path) -> Results:
    """Open the results folder of ``tolstack run``."""
    return Results(path)


_INDEX = {SAMPLES: ["realization"], RESULTS: ["experiment", "realization"]}


def _indexed(frame: pd.DataFrame, path: Path) -> pd.DataFrame:
    """``frame`` once its index is the one its file holds (a file copied over another of
    the same study has the same stamp)."""
    expected = _INDEX[path.name]
    if list(frame.index.names) != expected:
        raise FolderError(
            f"{path}: not a {path.name} (indexed by {list(frame.index.names)}, not {expected})."
        )
    if path.name == RESULTS and "status" not in frame.columns:
        raise FolderError(f"{path}: damaged (no status column).")
    return frame
