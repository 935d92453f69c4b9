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

:mod:`tolstack.runner` writes it through the names below; :mod:`tolstack.analysis` and
:mod:`tolstack.report` read it through :class:`Results`. Nothing here imports numba.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from tolstack import labels
from tolstack.kernel.layout import STATUS

MANIFEST = "manifest.json"
STUDY = "study.toml"
SAMPLES = "samples.parquet"
RESULTS = "results.parquet"
CHUNKS = "chunks"

CASE = "case"  # a fixed case's name; None for a sampled realization
RETURN_DIFFERENCE = "return_difference_arcmin"  # the chain's, at the output shaft
# suffixes of the sampled inputs among the samples' columns
INPUT_SUFFIXES = ("thickness_um", "centre_distance_um", "_percent", "gap_position_fraction")


def traces_file(experiment: str) -> str:
    """File name of an experiment's assembled traces."""
    return f"traces_{experiment}.nc"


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


def write_results(path, results: pd.DataFrame, study) -> None:
    """Write a study's assembled metrics (one row per experiment and realization) to
    ``path`` as Parquet, each column's unit and long name in its field metadata
    (``unit``, ``long_name``): the kernel metrics' from :data:`tolstack.simulate.METRICS`,
    the response measures' from the ``RESPONSES`` of each of ``study.experiments``.
    :attr:`Results.units` reads them back."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from tolstack.simulate import METRICS

    units = {name: unit for name, (_, unit, _) in METRICS.items()}
    for spec in study.experiments:
        units |= spec.experiment.RESPONSES
    units["status"] = "1"
    table = pa.Table.from_pandas(results)
    fields = []
    for f in table.schema:
        if f.name in units:
            long_name = labels.describe(f.name)[0]
            f = f.with_metadata({"unit": units[f.name], "long_name": long_name})
        fields.append(f)
    schema = pa.schema(fields, metadata=table.schema.metadata)
    pq.write_table(table.cast(schema), path)


def column_units(path) -> dict[str, str]:
    """The ``unit`` of each column of a Parquet file that has one in its field metadata."""
    import pyarrow.parquet as pq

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
        self.path = Path(path)
        if not (self.path / MANIFEST).exists():
            raise ValueError(f"`path` = {str(path)!r}: no study results there (no {MANIFEST}).")
        self.manifest = json.loads((self.path / MANIFEST).read_text())

    @classmethod
    def from_frames(cls, samples: pd.DataFrame, metrics: pd.DataFrame, manifest=None) -> Results:
        """Results held in memory (``samples`` and ``metrics`` as :attr:`samples` and
        :attr:`metrics` would read them), for analyses of results made elsewhere."""
        results = cls.__new__(cls)
        results.path = None
        results.manifest = dict(manifest or {})
        results.__dict__.update(samples=samples, metrics=metrics, traces={})
        return results

    @cached_property
    def samples(self) -> pd.DataFrame:
        return pd.read_parquet(self.path / SAMPLES)

    @cached_property
    def metrics(self) -> pd.DataFrame:
        return pd.read_parquet(self.path / RESULTS)

    @cached_property
    def traces(self) -> dict[str, xr.Dataset]:
        return {
            p.stem.removeprefix("traces_"): xr.load_dataset(p)
            for p in sorted(self.path.glob(traces_file("*")))
        }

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
        return labels.label(name, self.units)

    @property
    def status(self) -> pd.DataFrame:
        return self.metrics["status"].map(dict(enumerate(STATUS))).unstack("experiment")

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
        experiment, metric = output.split(".", 1)
        table = self.metrics.xs(experiment, level="experiment").loc[index]
        return table[metric].to_numpy(), (table["status"] == 0).to_numpy()

    def table(self, experiment: str) -> pd.DataFrame:
        """Samples joined with one experiment's metrics: one row per realization."""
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
            ok = table[table["status"] == 0].drop(columns="status").dropna(axis=1, how="all")
            stats = ok.describe(percentiles=[0.05, 0.5, 0.95]).T
            stats["failed"] = int((table["status"] != 0).sum())
            rows[experiment] = stats
        return pd.concat(rows, names=["experiment", "quantity"])


def open_results(path) -> Results:
    """Open the results folder of ``tolstack run``."""
    return Results(path)
