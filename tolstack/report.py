"""The report of a study, from its results folder alone: ``index.html`` and ``report.md``
with their figures in ``figures/`` and tables in ``tables/`` (CSV, Markdown, HTML).

It answers the designer's two questions: which tolerance drives the lost motion and the
dynamics (sensitivity), and which tolerance class to buy (decision table).
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import pandas as pd

from tolstack import analysis, plots, response
from tolstack.experiment import SpeedStartup, TorquePulse
from tolstack.results import CASE, RETURN_DIFFERENCE, STUDY, open_results
from tolstack.return_difference import return_difference
from tolstack.simulate import CHANNELS
from tolstack.studyfile import load_study
from tolstack.train import ELEMENTS


class _Doc:
    """Markdown and HTML written side by side."""

    def __init__(self, title):
        self.md = [f"# {title}\n"]
        self.html = [
            f"<!doctype html><html><head><meta charset='utf-8'><title>"
            f"{html.escape(title)}</title><style>body{{font-family:sans-serif;"
            f"max-width:1000px;margin:auto}} table{{border-collapse:collapse;"
            f"font-size:12px}} td,th{{border:1px solid #ccc;padding:2px 6px}}"
            f"</style></head><body><h1>{html.escape(title)}</h1>"
        ]

    def heading(self, text):
        self.md.append(f"\n## {text}\n")
        self.html.append(f"<h2>{html.escape(text)}</h2>")

    def text(self, text):
        self.md.append(f"{text}\n")
        self.html.append(f"<p>{html.escape(text)}</p>")

    def figure(self, name, caption):
        self.md.append(f"![{caption}](figures/{name})\n")
        self.html.append(
            f"<figure><img src='figures/{name}' width='800'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )

    def table(self, frame: pd.DataFrame, digits=4):
        shown = frame.round(digits) if len(frame) else frame
        self.md.append(shown.to_markdown() + "\n")
        self.html.append(shown.to_html(border=0))


def _save_table(out: Path, name: str, frame: pd.DataFrame) -> None:
    folder = out / "tables"
    folder.mkdir(exist_ok=True)
    frame.to_csv(folder / f"{name}.csv")
    (folder / f"{name}.md").write_text(frame.to_markdown())
    (folder / f"{name}.html").write_text(frame.to_html())


def write_report(out) -> Path:
    """Write the report of the results folder ``out``; return the path of index.html."""
    out = Path(out)
    res = open_results(out)
    study = load_study(out / STUDY)
    (out / "figures").mkdir(exist_ok=True)
    doc = _Doc(f"tolstack study: {study.name}")
    m = res.manifest
    seconds = sum(r["seconds"] for r in m["runs"])
    doc.text(
        f"{m['realizations']} realizations ({m['method']}, seed {m['seed']}), "
        f"{len(study.experiments)} experiments, {m.get('failed_realizations', 0)} failed "
        f"realization-experiments; computed in {seconds:.0f} s. Study file sha256 "
        f"{m['digest'][:16]}."
    )
    sampled = res.sampled
    _answer(doc, out, res, study, sampled)
    _return_difference(doc, out, study, sampled)
    _sensitivity(doc, out, res, study, sampled)
    _paper(doc, out, res, study)
    _bands(doc, out, res, study)
    _inputs(doc, out, res, study)
    (out / "report.md").write_text("\n".join(doc.md))
    (out / "index.html").write_text("\n".join(doc.html) + "</body></html>")
    return out / "index.html"


def _answer(doc, out, res, study, sampled):
    specs, classes = study.analyses.get("specs", []), study.analyses.get("classes", [])
    doc.heading("Which tolerance class to buy")
    if not (specs and classes and len(sampled)):
        doc.text("The study names no specs or tolerance classes ([analyses] specs, classes).")
        return
    table, cheapest = analysis.decision_table(
        res, specs, classes, seed=study.analyses.get("seed", 0)
    )
    _save_table(out, "decision", table)
    verdict = (
        f"The cheapest class that meets every spec is '{cheapest}'."
        if cheapest
        else "No candidate class meets every spec."
    )
    doc.text(
        verdict + " Fractions out of spec come with their 95 % Wilson interval; "
        "dynamic outputs of a class are predicted from the study realizations with the "
        "nearest half-gaps, and marked extrapolated where more than 1 % of the class "
        "lies outside the study's gaps. A failed realization counts as out of spec."
    )
    doc.table(table)


def _return_difference(doc, out, study, sampled):
    doc.heading("Return difference at the output shaft")
    closed = study.chain.return_difference()
    tables = {
        f"stage {k + 1}": return_difference(s).table() for k, s in enumerate(study.chain.stages)
    }
    tables["chain (output shaft)"] = closed.table()
    table = pd.concat(tables, names=["where", "quantity"])
    _save_table(out, "closed_form", table)
    doc.table(table, 3)
    if len(sampled):
        plots.return_difference_histogram(
            sampled["return_difference_arcmin"],
            closed,
            _spec_limit(study),
            out / "figures" / "histogram.png",
        )
        doc.figure("histogram.png", "Sampled return difference over the closed-form normal")
    plots.contribution_bars(closed.contributions, out / "figures" / "contributions.png")
    doc.figure("contributions.png", "Each tolerance's share of the variance (closed form)")


def _spec_limit(study):
    for spec in study.analyses.get("specs", []):
        if spec.output == RETURN_DIFFERENCE:
            return spec.limit
    return None


def _sensitivity(doc, out, res, study, sampled):
    doc.heading("Which tolerance matters")
    seed = study.analyses.get("seed", 0)
    sobol = analysis.sobol_return_difference(
        study.chain,
        study.analyses.get("sobol_samples", 1024),
        seed,
        study.analyses.get("second_order", False),
    )
    _save_table(out, "sobol_return_difference", sobol)
    plots.index_bars(
        sobol,
        "ST",
        "ST_conf",
        "Return difference: total-order Sobol index",
        out / "figures" / "sobol_return_difference.png",
    )
    doc.figure(
        "sobol_return_difference.png",
        "Sobol total-order indices of the return difference (SALib, 95 % bootstrap intervals)",
    )
    doc.table(sobol)
    morris = analysis.morris_return_difference(study.chain, seed=seed)
    _save_table(out, "morris_return_difference", morris)
    doc.text("Morris screening of the return difference:")
    doc.table(morris)
    if len(sampled) < 20:
        return
    outputs = study.analyses.get("outputs")
    if study.method == "saltelli":
        doc.text("Sobol indices of every output from the study's Saltelli design:")
        _per_output(
            doc,
            out,
            analysis.sobol_outputs(res, outputs, seed),
            "sobol",
            "ST",
            "Sobol total-order index",
        )
    doc.text(
        "Moment-independent delta and PAWN on the study's sample (no extra runs); "
        "failed realizations are left out and counted in 'left_out'."
    )
    _per_output(
        doc,
        out,
        analysis.moment_independent(res, outputs, seed),
        "delta",
        "delta",
        "Borgonovo delta",
    )


def _per_output(doc, out, indices, kind, value, label):
    """Save an (output, input) table of indices, name the skipped outputs and chart each
    output's ``value`` with its ``<value>_conf`` interval."""
    table = indices.set_index(["output", "input"]) if len(indices) else indices
    _save_table(out, f"{kind}_outputs", table)
    for output, why in indices.attrs["skipped"].items():
        doc.text(f"{output}: not analysed ({why}).")
    for output, part in indices.groupby("output", sort=False) if len(indices) else ():
        name = f"{kind}_{output.replace('.', '_')}.png"
        plots.index_bars(
            part.set_index("input"),
            value,
            f"{value}_conf",
            f"{output}: {label}",
            out / "figures" / name,
        )
        doc.figure(name, f"{label} of {output}")
    doc.table(table)


def _case(res, study, tolerances):
    for case in study.cases:
        if case["tolerances"] == tolerances:
            return int(res.samples.index[res.samples[CASE] == case["name"]][0])
    return None


def _paper(doc, out, res, study):
    with_b, without = _case(res, study, "centre"), _case(res, study, "zero")
    if with_b is None or without is None:
        return
    doc.heading("The paper's figures 2-4 (with the mean backlash and without)")
    for spec in study.experiments:
        traces = res.traces.get(spec.name)
        if traces is None:
            continue
        t = traces.time.values
        if isinstance(spec.experiment, SpeedStartup) and "omega1" in traces:
            omega = spec.experiment.motor_speed
            w1 = traces.omega1.sel(realization=with_b).values
            # the fluctuation points of the steady state, as the load's response measures
            steady = res.metrics.loc[(spec.name, with_b), "steady_from"]
            points = response.fluctuation_points(t, w1, omega, steady, relative_height=0.02)
            if "theta1" in traces:
                points = response.with_mesh_phase(
                    points,
                    t,
                    traces.theta1.sel(realization=with_b).values,
                    study.chain.stages[0].teeth[0],
                )
            points.index = pd.RangeIndex(1, len(points) + 1, name="point")
            _save_table(out, "table1_points", points)
            plots.pinion_speed(t, w1, points, omega, out / "figures" / "fig2_pinion_speed.png")
            period = 2 * math.pi / (study.chain.stages[0].teeth[0] * omega)
            doc.figure("fig2_pinion_speed.png", "Fig. 2: pinion speed and its fluctuation points")
            if "same_phase_interval" in points:
                doc.text(
                    f"Table 1: same-phase fluctuation points are "
                    f"{points['same_phase_interval'].mean():.3f} s apart (stage-1 mesh "
                    f"period {period:.3f} s; the paper: 3.334 s)."
                )
            doc.table(points)
            if "omega5" in traces:
                speeds = {
                    "with backlash": traces.omega5.sel(realization=with_b).values,
                    "without backlash": traces.omega5.sel(realization=without).values,
                }
                plots.load_speed(
                    t, speeds, omega / study.chain.ratio, out / "figures" / "fig3_load_speed.png"
                )
                doc.figure("fig3_load_speed.png", "Fig. 3: load speed after start-up")
                rows = {k: spec.experiment.responses(t, w) for k, w in speeds.items()}
                table = pd.DataFrame(rows).T
                _save_table(out, "fig3_load_speed", table)
                doc.table(table, 7)
        if isinstance(spec.experiment, TorquePulse) and "theta5" in traces:
            release = spec.experiment.release
            angles = {
                "with backlash": traces.theta5.sel(realization=with_b).values,
                "without backlash": traces.theta5.sel(realization=without).values,
            }
            plots.load_response(t, angles, release, out / "figures" / "fig4_load_response.png")
            doc.figure("fig4_load_response.png", "Fig. 4: load response to the torque pulse")
            doc.table(
                pd.DataFrame({k: spec.experiment.responses(t, a) for k, a in angles.items()}).T
            )


def _bands(doc, out, res, study):
    shown = False
    for spec in study.experiments:
        traces = res.traces.get(spec.name)
        channel = spec.experiment.response_channel
        if traces is None or channel is None or channel not in traces:
            continue
        sampled = [r for r in traces.realization.values if r in res.sampled.index]
        ok = res.metrics.xs(spec.name, level="experiment")["status"] == 0
        keep = [r for r in sampled if ok[r]]
        failed = len(sampled) - len(keep)
        if len(keep) < 3:
            continue
        if not shown:
            doc.heading("Ensemble responses")
            shown = True
        name = f"bands_{spec.name}.png"
        _, units, long_name = CHANNELS[channel]
        label = f"{long_name} [m{units}]"
        plots.percentile_bands(
            traces.time.values,
            traces[channel].sel(realization=keep).values,
            label,
            1e3,
            out / "figures" / name,
            left_out=failed,
        )
        doc.figure(
            name,
            f"{spec.name}: percentile bands of the {label} over {len(keep)} sampled "
            f"realizations ({failed} failed, left out)",
        )


def _inputs(doc, out, res, study):
    doc.heading("Study inputs and manifest")
    rows = {
        name: {
            "upper": d.upper,
            "lower": d.lower,
            "distribution": d.distribution,
            "sigma_level": d.sigma_level,
            "mean_shift": d.mean_shift,
            "unit": "µm",
        }
        for name, d in zip(study.chain.tolerance_names(), study.chain.deviations(), strict=True)
    }
    for (name, index), d in study.parameters.items():
        rows[f"{name}.{ELEMENTS[name][index]}"] = {
            "upper": d.upper,
            "lower": d.lower,
            "distribution": d.distribution,
            "sigma_level": d.sigma_level,
            "mean_shift": d.mean_shift,
            "unit": "% of nominal",
        }
    inputs = pd.DataFrame(rows).T
    _save_table(out, "inputs", inputs)
    doc.table(inputs)
    doc.text(
        "Experiments: "
        + "; ".join(
            f"{s.name} ({s.type}, {s.experiment.duration:g} s, "
            f"output every {s.experiment.output_dt:g} s)"
            for s in study.experiments
        )
    )
    m = res.manifest
    manifest = pd.Series(
        {
            "study": m["study"],
            "sha256": m["digest"],
            "seed": m["seed"],
            "method": m["method"],
            "realizations": m["realizations"],
            "chunk": m["chunk"],
            "created": m["created"],
            **{f"dt {k} [s]": v for k, v in m["dt"].items()},
            **{f"version {k}": v for k, v in m["versions"].items()},
        },
        name="value",
    ).to_frame()
    doc.table(manifest)
    failed = res.status[(res.status != "ok").any(axis=1)]
    doc.text(
        f"Failed realizations: {len(failed)}"
        + ("" if failed.empty else f" ({', '.join(map(str, failed.index))})")
    )
