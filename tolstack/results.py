"""Open a study's results folder for exploring in pandas, xarray and seaborn."""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import pandas as pd
import xarray as xr

from tolstack.simulate import STATUS


class Results:
    """A finished (or partly finished) study run; see :mod:`tolstack.runner` for the files.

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
    """

    def __init__(self, path):
        self.path = Path(path)
        if not (self.path / "manifest.json").exists():
            raise ValueError(f"`path` = {str(path)!r}: no study results there (no manifest.json).")
        self.manifest = json.loads((self.path / "manifest.json").read_text())

    @cached_property
    def samples(self) -> pd.DataFrame:
        return pd.read_parquet(self.path / "samples.parquet")

    @cached_property
    def metrics(self) -> pd.DataFrame:
        return pd.read_parquet(self.path / "results.parquet")

    @cached_property
    def traces(self) -> dict[str, xr.Dataset]:
        return {
            p.stem.removeprefix("traces_"): xr.load_dataset(p)
            for p in sorted(self.path.glob("traces_*.nc"))
        }

    @property
    def status(self) -> pd.DataFrame:
        return self.metrics["status"].map(dict(enumerate(STATUS))).unstack("experiment")

    def table(self, experiment: str) -> pd.DataFrame:
        """Samples joined with one experiment's metrics: one row per realization."""
        return self.samples.join(self.metrics.xs(experiment, level="experiment"))

    def tidy(self) -> pd.DataFrame:
        """Long form for seaborn: ``experiment, realization, quantity, value`` for every
        metric, with the sampled inputs as columns beside them."""
        long = (
            self.metrics.drop(columns="status")
            .reset_index()
            .melt(id_vars=["experiment", "realization"], var_name="quantity", value_name="value")
        )
        return long.dropna(subset=["value"]).merge(
            self.samples.select_dtypes("number"), left_on="realization", right_index=True
        )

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
