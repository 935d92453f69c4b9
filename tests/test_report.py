"""The report: every figure exists and is a real image, the HTML links only to files
that exist, and the decision appears."""

import re

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from tests.test_study import TINY
from tolstack.report import write_report
from tolstack.results import read_manifest, stamp, write_parquet
from tolstack.runner import run_study
from tolstack.studyfile import load_study

EXTRA = """
[[sampling.cases]]
name = "with mean backlash"
tolerances = "centre"
[[sampling.cases]]
name = "without backlash"
tolerances = "zero"
[analyses]
seed = 2
sobol_samples = 256
outputs = ["return_difference_arcmin", "pulse.dte_peak2"]
[[analyses.specs]]
output = "return_difference_arcmin"
max = 6.0
level = 99.73
[[analyses.specs]]
output = "pulse.dte_peak2"
max = 1e-3
level = 95
[[analyses.classes]]
name = "as-drawn"
cost = 1.0
[[analyses.classes]]
name = "fine"
cost = 2.0
[analyses.classes.thickness.gear4]
upper = 45
lower = 25
"""


def test_report_figures_and_links(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(
        TINY.format(chunk=8, duration=0.02)
        .replace("n = 12", "n = 40")
        .replace(
            'traces = ["theta5", "delta2"]', 'traces = ["theta1", "omega1", "theta5", "omega5"]'
        )
        .replace("trace_realizations = 3", "trace_realizations = 8")
        + EXTRA
    )
    out = tmp_path / "out"
    run_study(load_study(path), out, progress=False)
    index = write_report(out)
    page = index.read_text()
    links = re.findall(r"(?:src|href)='([^']+)'", page)
    assert links and all((out / link).is_file() for link in links)
    markdown = (out / "report.md").read_text()
    for link in re.findall(r"\]\(([^)]+)\)", markdown):
        assert (out / link).is_file(), link
    figures = sorted((out / "figures").glob("*.png"))
    names = {f.name for f in figures}
    assert {
        "histogram.png",
        "contributions.png",
        "sobol_return_difference.png",
        "fig2_pinion_speed.png",
        "fig3_load_speed.png",
        "fig4_load_response.png",
        "bands_pulse.png",
    } <= names
    for figure in figures:
        image = np.asarray(Image.open(figure).convert("L"), dtype=float)
        assert image.shape[0] > 100 and image.shape[1] > 100
        assert image.std() > 5.0, figure.name  # not a blank canvas
    assert "The cheapest class that meets every spec is 'as-drawn'." in markdown
    for table in ("decision", "sobol_return_difference", "delta_outputs", "inputs"):
        for ext in ("csv", "md", "html"):
            assert (out / "tables" / f"{table}.{ext}").stat().st_size > 0
    # one fluctuation number everywhere: the Fig. 3 table shows the results' own measure
    fig3 = pd.read_csv(out / "tables" / "fig3_load_speed.csv", index_col=0)
    metrics = pd.read_parquet(out / "results.parquet").xs("startup", level="experiment")
    for case, realization in (("with backlash", 0), ("without backlash", 1)):
        for measure in ("steady_from", "load_speed_above_mean_percent"):
            assert fig3.loc[case, measure] == pytest.approx(
                metrics.loc[realization, measure], rel=1e-12
            )
    assert "over 6 sampled realizations (0 failed, left out)" in markdown
    # a failed realization is kept out of the band figures, and counted
    results = pd.read_parquet(out / "results.parquet")
    results.loc[("pulse", 3), "status"] = 2
    manifest = read_manifest(out / "manifest.json")  # rewritten as a run writes it
    stamped = stamp(manifest["digest"], 0, manifest["realizations"])
    write_parquet(out / "results.parquet", results, stamped)
    write_report(out)
    assert "over 5 sampled realizations (1 failed, left out)" in (out / "report.md").read_text()
