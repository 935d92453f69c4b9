"""Sensitivity analysis and tolerance-class decisions on a study's results.

The ``[analyses]`` table of a study file::

    [analyses]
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

Policy for failed realizations (status other than ok): they are left out of the delta
and PAWN indices of that experiment's outputs, and the number left out is reported with
the index; an output with a failed realization gets no Sobol indices from a Saltelli
design (a missing row breaks it) and is named as skipped; no NaN ever reaches SALib. In
the decision table a failed realization counts as out of spec.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pandas as pd
from SALib.analyze import delta as salib_delta
from SALib.analyze import morris as salib_morris
from SALib.analyze import pawn as salib_pawn
from SALib.analyze import sobol as salib_sobol
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample
from scipy.spatial import cKDTree

from tolstack.gears import Chain
from tolstack.return_difference import evaluate_chain
from tolstack.summary import wilson_interval

ANALYSES_KEYS = ("outputs", "seed", "sobol_samples", "second_order", "specs", "classes")
RETURN_DIFFERENCE = "return_difference_arcmin"
DELTA_RESAMPLES = 50  # bootstrap resamples of Borgonovo's delta (plain bootstrap, "raw")
EXTRAPOLATION = 0.01  # a class with more of its samples outside the study's gaps is flagged
NEIGHBOURS = 5  # study realizations a class sample draws its dynamic outputs from
CLASS_SAMPLES = 20_000  # Monte Carlo samples per tolerance class
_EDGE = 1e-12


@dataclasses.dataclass(frozen=True)
class Spec:
    """A specification: ``output`` at most ``max`` (or at least ``min``) for ``level`` %
    of parts."""

    output: str
    limit: float
    upper: bool
    level: float

    def label(self) -> str:
        return f"{self.output} {'<=' if self.upper else '>='} {self.limit:g} at {self.level:g} %"

    def out_of_spec(self, values: np.ndarray) -> np.ndarray:
        """True where a value misses the spec; NaN (a failed realization) misses it."""
        ok = values <= self.limit if self.upper else values >= self.limit
        return ~(ok & np.isfinite(values))


@dataclasses.dataclass(frozen=True, eq=False)
class ToleranceClass:
    """A candidate tolerance class: the chain with its deviations, and a relative cost."""

    name: str
    cost: float
    chain: Chain


def parse_analyses(table, chain, experiments, errors) -> dict:
    """Validate ``[analyses]``; mistakes go to ``errors`` with their key paths."""
    from tolstack.study import _table, with_tolerances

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
                with_tolerances(chain, item, key, errors),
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


def _problem(chain: Chain) -> dict:
    names = chain.tolerance_names()
    return {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}


def _return_difference(chain: Chain, u: np.ndarray) -> np.ndarray:
    """The chain's return difference [arcmin] at plan points ``u`` (rows in the unit cube,
    mapped through each tolerance's inverse CDF)."""
    u = np.clip(u, _EDGE, 1.0 - _EDGE)
    deviations = {
        name: d.quantile(u[:, i])
        for i, (name, d) in enumerate(zip(chain.tolerance_names(), chain.deviations(), strict=True))
    }
    return evaluate_chain(chain, deviations)[RETURN_DIFFERENCE].to_numpy()


def _distinguishable(index, conf):
    return (np.asarray(index) - np.asarray(conf)) > 0.0


def sobol_return_difference(
    chain: Chain, n: int = 1024, seed: int = 0, second_order: bool = False
) -> pd.DataFrame:
    """First and total order Sobol indices of the chain's return difference.

    SALib ``sample.sobol`` (Saltelli's scheme, ``n`` a power of two: ``n (d + 2)`` or
    ``n (2d + 2)`` evaluations) over the tolerances' own distributions, ``analyze.sobol``
    with a seeded bootstrap. Returns one row per tolerance: ``S1, S1_conf, ST, ST_conf``
    and ``S1_distinguishable`` / ``ST_distinguishable`` (interval excludes zero); with
    ``second_order`` the ``S2`` matrix is in ``attrs["S2"]``.
    """
    problem = _problem(chain)
    u = sobol_sample.sample(problem, n, calc_second_order=second_order, seed=seed)
    result = salib_sobol.analyze(
        problem, _return_difference(chain, u), calc_second_order=second_order, seed=seed
    )
    table = pd.DataFrame(
        {k: result[k] for k in ("S1", "S1_conf", "ST", "ST_conf")},
        index=pd.Index(problem["names"], name="input"),
    )
    table["S1_distinguishable"] = _distinguishable(table.S1, table.S1_conf)
    table["ST_distinguishable"] = _distinguishable(table.ST, table.ST_conf)
    if second_order:
        table.attrs["S2"] = pd.DataFrame(result["S2"], index=table.index, columns=table.index)
    return table


def morris_return_difference(chain: Chain, trajectories: int = 64, seed: int = 0) -> pd.DataFrame:
    """Morris elementary-effects screening of the return difference (SALib, 4 levels):
    ``mu_star`` [arcmin per unit of each input's probability scale], ``mu_star_conf``,
    ``sigma``, one row per tolerance."""
    problem = _problem(chain)
    x = morris_sample.sample(problem, trajectories, num_levels=4, seed=seed)
    result = salib_morris.analyze(problem, x, _return_difference(chain, x), num_levels=4, seed=seed)
    table = pd.DataFrame(
        {k: result[k] for k in ("mu_star", "mu_star_conf", "sigma")},
        index=pd.Index(problem["names"], name="input"),
    )
    table["distinguishable"] = _distinguishable(table.mu_star, table.mu_star_conf)
    return table


def input_columns(samples: pd.DataFrame) -> list[str]:
    """The sampled inputs among a study's sample columns: tooth thicknesses and centre
    distances [µm], physical parameters [% of nominal] and initial gap positions."""
    suffixes = ("thickness_um", "centre_distance_um", "_percent", "gap_position_fraction")
    return [c for c in samples.columns if c.endswith(suffixes)]


def study_outputs(results) -> list[str]:
    """Every analysable output of a study: the return difference and
    ``<experiment>.<metric>`` for each metric of each experiment."""
    names = [RETURN_DIFFERENCE]
    for experiment, table in results.metrics.groupby(level="experiment"):
        ok = table.drop(columns="status").dropna(axis=1, how="all")
        names += [f"{experiment}.{c}" for c in ok.columns if ok[c].nunique() > 1]
    return names


def output_values(results, output: str, sampled: pd.Index) -> tuple[np.ndarray, np.ndarray]:
    """Values of ``output`` for the realizations ``sampled`` and whether each is usable
    (its experiment ran ok)."""
    if output == RETURN_DIFFERENCE:
        return results.samples.loc[sampled, output].to_numpy(), np.ones(len(sampled), bool)
    experiment, metric = output.split(".", 1)
    table = results.metrics.xs(experiment, level="experiment").loc[sampled]
    return table[metric].to_numpy(), (table["status"] == 0).to_numpy()


def sobol_outputs(results, outputs=None, seed: int = 0) -> pd.DataFrame:
    """First and total order Sobol indices of every output of a study sampled with
    ``method = "saltelli"`` (its realizations after the cases are SALib's design, in
    order). An output with a failed realization is not analysed, since leaving a row
    out breaks the design: it is named in ``attrs["skipped"]``. One row per
    (output, input)."""
    samples = results.samples[results.samples["case"].isna()]
    inputs = input_columns(samples)
    problem = {"num_vars": len(inputs), "names": inputs, "bounds": [[0.0, 1.0]] * len(inputs)}
    rows, skipped = [], {}
    for output in outputs or study_outputs(results):
        y, usable = output_values(results, output, samples.index)
        usable = usable & np.isfinite(y)
        if not usable.all():
            skipped[output] = f"{int((~usable).sum())} failed realizations break the design"
            continue
        if np.ptp(y) == 0.0:
            continue
        result = salib_sobol.analyze(problem, y, calc_second_order=False, seed=seed)
        for j, name in enumerate(inputs):
            rows.append(
                {
                    "output": output,
                    "input": name,
                    **{k: result[k][j] for k in ("S1", "S1_conf", "ST", "ST_conf")},
                }
            )
    table = pd.DataFrame(rows)
    if len(table):
        table["ST_distinguishable"] = _distinguishable(table.ST, table.ST_conf)
    table.attrs["skipped"] = skipped
    return table


def moment_independent(results, outputs=None, seed: int = 0) -> pd.DataFrame:
    """Borgonovo's delta (SALib's plain-bootstrap ``delta_raw``, with the first-order
    index it estimates beside it) and PAWN
    of every output on the study's plain Monte Carlo sample: no extra runs.

    Failed realizations are left out (``left_out`` counts them); an output that is
    constant over the sample, or whose density cannot be estimated (a count taking a
    few values), is skipped and named in ``attrs["skipped"]``. One row per
    (output, input).
    """
    samples = results.samples[results.samples["case"].isna()]
    inputs = input_columns(samples)
    rows, skipped = [], {}
    for output in outputs or study_outputs(results):
        y, usable = output_values(results, output, samples.index)
        usable = usable & np.isfinite(y)
        if usable.sum() < 20 or np.ptp(y[usable]) == 0.0:
            continue
        x = samples[inputs].to_numpy()[usable]
        varying = [i for i in range(len(inputs)) if np.ptp(x[:, i]) > 0]
        problem = {
            "num_vars": len(varying),
            "names": [inputs[i] for i in varying],
            "bounds": [[x[:, i].min(), x[:, i].max()] for i in varying],
        }
        try:
            d, p = _delta_and_pawn(problem, x[:, varying], y[usable], seed)
        except (np.linalg.LinAlgError, ValueError) as exc:  # a degenerate output density
            skipped[output] = str(exc).splitlines()[0]
            continue
        for j, name in enumerate(problem["names"]):
            rows.append(
                {
                    "output": output,
                    "input": name,
                    "delta": d["delta_raw"][j],
                    "delta_conf": d["delta_raw_conf"][j],
                    "S1": d["S1"][j],
                    "S1_conf": d["S1_conf"][j],
                    "pawn_median": p["median"][j],
                    "left_out": int((~usable).sum()),
                }
            )
    table = pd.DataFrame(rows)
    if len(table):
        table["distinguishable"] = _distinguishable(table.delta, table.delta_conf)
    table.attrs["skipped"] = skipped
    return table


def _delta_and_pawn(problem, x, y, seed):
    """SALib's delta and PAWN; the notices SALib's delta prints on binning (it resets
    the warning filters itself) are recorded and dropped, and its warning format put back."""
    formatting = warnings.formatwarning
    with warnings.catch_warnings(record=True):
        d = salib_delta.analyze(problem, x, y, seed=seed, num_resamples=DELTA_RESAMPLES)
        p = salib_pawn.analyze(problem, x, y, S=10, seed=seed)
    warnings.formatwarning = formatting
    return d, p


def decision_table(results, specs, classes, seed: int = 0, confidence: float = 0.95):
    """For each tolerance class and spec: predicted mean, p95 and p99.73, the fraction
    out of spec with its Wilson interval, and pass or fail; plus the cheapest class
    that passes every spec.

    The return difference of a class is its own Monte Carlo (``CLASS_SAMPLES``). Dynamic
    outputs depend on the tolerances only through the two half-gaps, so each class
    sample takes the outputs of a study realization drawn at random among the
    ``NEIGHBOURS`` nearest in (normalised) half-gap space: the study's sampled spread of
    the other parameters is kept. A class with more than ``EXTRAPOLATION`` (1 %) of its
    samples outside the study's range of gaps is marked ``extrapolated``. A spec passes
    when the fraction out of spec is at most ``1 - level``; its Wilson interval shows how
    sure that is.

    Returns ``(table, cheapest)``: a DataFrame indexed by (class, spec), and the name of
    the cheapest passing class or None.
    """
    rng = np.random.default_rng(seed)
    study = results.samples[results.samples["case"].isna()]
    gaps = study[["stage1.half_gap_m", "stage2.half_gap_m"]].to_numpy()
    scale = gaps.std(axis=0) + 1e-30
    tree = cKDTree(gaps / scale)
    rows = []
    for cls in classes:
        mc = cls.chain.sample(n=CLASS_SAMPLES, seed=seed, method="lhs")
        class_gaps = cls.chain.half_gaps(mc)
        outside = ((class_gaps < gaps.min(axis=0)) | (class_gaps > gaps.max(axis=0))).any(axis=1)
        extrapolated = bool(outside.mean() > EXTRAPOLATION)
        _, near = tree.query(class_gaps / scale, k=min(NEIGHBOURS, len(gaps)))
        near = np.atleast_2d(near.T).T
        pick = study.index.to_numpy()[
            near[np.arange(len(near)), rng.integers(0, near.shape[1], len(near))]
        ]
        for spec in specs:
            if spec.output == RETURN_DIFFERENCE:
                values = mc[RETURN_DIFFERENCE].to_numpy()
            else:
                y, usable = output_values(results, spec.output, study.index)
                lookup = pd.Series(np.where(usable, y, np.nan), index=study.index)
                values = lookup.loc[pick].to_numpy()
            bad = spec.out_of_spec(values)
            failures, n = int(bad.sum()), len(values)
            low, high = wilson_interval(failures, n, confidence)
            finite = values[np.isfinite(values)]
            mean, p95, p9973 = (
                (finite.mean(), *np.percentile(finite, [95, 99.73]))
                if finite.size
                else (np.nan,) * 3
            )
            rows.append(
                {
                    "class": cls.name,
                    "spec": spec.label(),
                    "cost": cls.cost,
                    "mean": mean,
                    "p95": p95,
                    "p99.73": p9973,
                    "out_of_spec": failures / n,
                    "out_of_spec_low": low,
                    "out_of_spec_high": high,
                    "pass": failures / n <= 1.0 - spec.level / 100.0,
                    "extrapolated": extrapolated and spec.output != RETURN_DIFFERENCE,
                }
            )
    table = pd.DataFrame(rows).set_index(["class", "spec"])
    passing = table.groupby(level="class", sort=False)["pass"].all()
    costs = table.groupby(level="class", sort=False)["cost"].first()
    ok = costs[passing]
    cheapest = ok.idxmin() if len(ok) else None
    return table, cheapest
