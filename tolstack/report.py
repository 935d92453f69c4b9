"""The report of a study, from its results folder alone: ``index.html`` and ``report.md``
with their figures in ``figures/`` and tables in ``tables/`` (CSV with the numbers,
Markdown and HTML as shown).

It opens with its answer to the designer's two questions, which tolerance class to buy
(decision table) and which tolerance drives the lost motion and the dynamics
(sensitivity), and then shows the evidence. Every input and output is named by its
engineering label with its unit (:func:`tolstack.labels.label`); fractions are shown as
percentages and decisions as pass or fail.
"""

from __future__ import annotations

import html
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from tolstack import analysis, labels, plots, response
from tolstack.classes import OPTIMUM, candidates, class_results, optimum
from tolstack.experiment import SpeedStartup, TorquePulse
from tolstack.optimum import P9973, model_cost, pareto_front
from tolstack.progress import bar as progress_bar
from tolstack.results import (
    CASE,
    RESULTS,
    RETURN_DIFFERENCE,
    STUDY,
    FolderError,
    open_results,
)
from tolstack.return_difference import return_difference
from tolstack.simulate import trace_channels
from tolstack.stepcheck import describe
from tolstack.studyfile import load_study

MIN_SAMPLED = 20  # sampled realizations below which the per-output indices are not computed

STYLE = """
body{font-family:system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;color:#1d2733;
 max-width:980px;margin:2em auto;padding:0 1.2em;line-height:1.5;background:#fff}
h1{font-size:1.7em;margin-bottom:.2em}
h2{font-size:1.3em;margin-top:2em;border-bottom:2px solid #d5dde6;padding-bottom:.2em}
p.answer{background:#f2f6fa;border-left:4px solid #2b6cb0;padding:.8em 1em;font-size:1.05em}
p.meta{color:#556;font-size:.9em}
nav ol{columns:2;font-size:.92em}
table{border-collapse:collapse;font-size:13px;margin:.6em 0 1.2em}
th{background:#eef2f6;text-align:left;font-weight:600}
td,th{border-bottom:1px solid #dde3ea;padding:4px 10px;vertical-align:top}
tr:nth-child(even) td{background:#fafbfc}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.pass{color:#276749;font-weight:600}td.fail{color:#b7322c;font-weight:600}
figure{margin:1em 0 1.6em}figure img{max-width:100%;height:auto;border:1px solid #e3e8ee}
figcaption{font-size:.9em;color:#556;margin-top:.3em}
""".strip()

_NUMBER = re.compile(r"^[-+−]?(\d|\.\d)")


def _escape(text) -> str:
    """HTML of a text, with **bold** kept."""
    return re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", html.escape(str(text)))


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


class _Doc:
    """Markdown and HTML written side by side."""

    def __init__(self, title):
        self.title = title
        self.md = [f"# {title}\n"]
        self.html = []
        self.sections = []

    def heading(self, text):
        self.sections.append(text)
        self.md.append(f"\n## {text}\n")
        self.html.append(f"<h2 id='{_slug(text)}'>{html.escape(text)}</h2>")

    def text(self, text, kind=None):
        self.md.append(f"{text}\n")
        css = f" class='{kind}'" if kind else ""
        self.html.append(f"<p{css}>{_escape(text)}</p>")

    def figure(self, name, caption):
        self.md.append(f"![{caption}](figures/{name})\n")
        self.html.append(
            f"<figure><img src='figures/{name}' alt='{html.escape(caption)}' width='800'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )

    def table(self, frame: pd.DataFrame, digits=4):
        """A table of numbers (rounded to ``digits`` significant digits) or of texts
        already formatted (:func:`_formatted`)."""
        shown = _formatted(frame, digits)
        self.md.append(_markdown(shown) + "\n")
        self.html.append(_html(shown))

    def render(self) -> tuple[str, str]:
        """``(report.md, index.html)``."""
        nav = "".join(f"<li><a href='#{_slug(s)}'>{html.escape(s)}</a></li>" for s in self.sections)
        page = (
            f"<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html.escape(self.title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{html.escape(self.title)}</h1>"
        )
        body = "\n".join(self.html)
        first = body.find("<h2")
        contents = f"<nav><strong>Contents</strong><ol>{nav}</ol></nav>\n"
        body = body[:first] + contents + body[first:] if first >= 0 else body
        return "\n".join(self.md), page + body + "</body></html>"


def _cell(x, digits=4) -> str:
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, float | np.floating):
        return "–" if not np.isfinite(x) else f"{x:.{digits}g}"
    return "" if x is None else str(x)


def _formatted(frame: pd.DataFrame, digits=4) -> pd.DataFrame:
    """A table of texts: the index as columns (unless a plain row count), every value
    a text (numbers to ``digits`` significant digits, booleans yes/no, NaN '–')."""
    if not isinstance(frame.index, pd.RangeIndex):
        names = [n or "" for n in frame.index.names]
        frame = frame.copy()
        frame.index = frame.index.set_names([f"\0{k}" for k in range(len(names))])
        frame = frame.reset_index()
        frame.columns = [*names, *frame.columns[len(names) :]]
    return frame.map(lambda x: _cell(x, digits)) if len(frame) else frame.astype(str)


def _markdown(shown: pd.DataFrame) -> str:
    escaped = shown.map(lambda x: str(x).replace("|", "\\|")) if len(shown) else shown
    return escaped.to_markdown(index=False, disable_numparse=True)


def _html(shown: pd.DataFrame) -> str:
    """An HTML table of texts: a column of numbers is right-aligned, pass and fail
    coloured."""
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in shown.columns)
    numeric = [
        len(shown) > 0 and all(_NUMBER.match(str(v)) or str(v) in ("", "–") for v in shown[c])
        for c in shown.columns
    ]
    rows = []
    for row in shown.itertuples(index=False):
        cells = []
        for value, number in zip(row, numeric, strict=True):
            text = str(value)
            css = {"pass": "pass", "fail": "fail"}.get(text, "num" if number else "")
            attribute = f" class='{css}'" if css else ""
            cells.append(f"<td{attribute}>{html.escape(text)}</td>")
        rows.append(f"<tr>{''.join(cells)}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _save_table(out: Path, name: str, frame: pd.DataFrame, shown=None) -> None:
    """``tables/<name>.csv`` with the numbers, ``.md`` and ``.html`` as shown."""
    folder = out / "tables"
    folder.mkdir(exist_ok=True)
    frame.to_csv(folder / f"{name}.csv")
    shown = _formatted(frame) if shown is None else shown
    (folder / f"{name}.md").write_text(_markdown(shown) + "\n")
    (folder / f"{name}.html").write_text(_html(shown))


def percent(fraction: float) -> str:
    """A fraction as a percentage with about three significant digits: ``0.01`` ->
    ``'1.00 %'``, ``0.156`` -> ``'15.6 %'``, ``0`` -> ``'0 %'``."""
    p = 100.0 * fraction
    if not np.isfinite(p):
        return "–"
    if p == 0.0:
        return "0 %"
    decimals = int(min(3, max(0, 2 - math.floor(math.log10(abs(p))))))
    return f"{p:.{decimals}f} %"


def quantity(value: float, unit: str) -> str:
    """A value with its unit, to a precision engineers read: ``5.7186, 'arcmin'`` ->
    ``"5.72'"``, ``143.6, '%'`` -> ``'144 %'``."""
    if not np.isfinite(value):
        return "–"
    if unit == "arcmin":
        return f"{value:.2f}'"
    text = f"{value:.3g}"
    return text if unit in ("", "1") else f"{text} {unit}"


def _bound(x, conf) -> str:
    """``index ± half-interval``, two decimals (or two significant digits if small);
    '–' where the index could not be estimated."""
    if not (np.isfinite(x) and np.isfinite(conf)):
        return "–"
    if abs(x) >= 0.01 or x == 0:
        return f"{x:.2f} ± {conf:.2f}"
    return f"{x:.2g} ± {conf:.2g}"


def spec_text(spec, units=None) -> str:
    """A spec as a sentence part: ``return difference at the output shaft ≤ 5.5 arcmin
    at 99.73 %``."""
    name, unit = labels.describe(spec.output, units)
    limit = f"{spec.limit:g}'" if unit == "arcmin" else quantity(spec.limit, unit)
    return f"{name} {'≤' if spec.upper else '≥'} {limit} at {spec.level:g} %"


def write_report(out, progress: bool | None = None) -> Path:
    """Write the report of the results folder ``out``; return the path of index.html.

    ``progress``: a tqdm bar over the analyses and sections (None: on where stderr is a
    terminal or in a notebook).
    """
    out = Path(out)
    res = open_results(out)
    study = load_study(out / STUDY)
    if study.digest != res.manifest["digest"]:
        raise FolderError(
            f"{out / STUDY}: edited after the run (sha256 {study.digest[:16]}, the run's "
            f"{res.manifest['digest'][:16]}); run the edited study into a new folder."
        )
    if res.manifest["name"] != study.name:  # "<study>, class <name>": a class run
        raise FolderError(
            f"{out}: holds {res.manifest['name']!r}, one class's run of a study; its report "
            "is part of the report of the study's folder (the one with classes/ in it)."
        )
    measured = {m for spec in study.experiments for m in spec.metrics(study.stages)}
    missing = sorted(measured - set(res.metrics.columns))
    if missing:
        raise FolderError(f"{out / RESULTS}: damaged (columns missing {missing}).")
    (out / "figures").mkdir(exist_ok=True)
    sampled = res.sampled
    seed = study.analyses.get("seed", 0)
    outputs = _outputs(res, study) if len(sampled) >= MIN_SAMPLED else []
    bar = progress_bar(6 + len(outputs), "report", progress, unit="step")
    found = _Findings(*(_decide(res, study, sampled) or (None, None)))
    bar.update()
    found.sobol = analysis.sobol_return_difference(
        study.chain,
        study.analyses.get("sobol_samples", 1024),
        seed,
        study.analyses.get("second_order", False),
    )
    found.morris = analysis.morris_return_difference(study.chain, seed=seed)
    if outputs and study.method == "saltelli":
        found.saltelli = analysis.sobol_outputs(res, outputs, seed)
    bar.update()
    found.delta = _moment_independent(res, outputs, seed, bar)

    doc = _Doc(f"Tolerance study: {study.name}")
    doc.text(_answer_text(res, study, found), "answer")
    m = res.manifest
    seconds = sum(r["seconds"] for r in m["runs"])
    doc.text(
        f"{m['realizations']} realizations ({m['method']}, seed {m['seed']}), "
        f"{len(study.experiments)} experiments, {m.get('failed_realizations', 0)} failed "
        f"realization-experiments; computed in {seconds:.0f} s. Study file sha256 "
        f"{m['digest'][:16]}.",
        "meta",
    )
    _answer(doc, out, res, study, found.decision)
    _class_figures(doc, out, study, found.decision)
    _optimum(doc, out, res, study, found.optimum)
    _return_difference(doc, out, study, sampled)
    bar.update()
    _sensitivity(doc, out, res, study, found)
    bar.update()
    _paper(doc, out, res, study)
    bar.update()
    _bands(doc, out, res, study)
    _inputs(doc, out, res, study)
    bar.update()
    bar.close()
    markdown, page = doc.render()
    (out / "report.md").write_text(markdown)
    (out / "index.html").write_text(page)
    return out / "index.html"


class _Findings:
    """What the analyses found, for the answer and the sections."""

    def __init__(self, decision=None, optimum=None):
        self.decision = decision  # (table, cheapest) or None
        self.optimum = optimum  # the optimum's (table, cheapest), or None
        self.sobol = self.morris = self.saltelli = None
        self.delta = pd.DataFrame()


def _outputs(res, study):
    """The outputs whose indices the report shows: ``[analyses] outputs`` or every one."""
    return list(study.analyses.get("outputs") or res.outputs())


def _moment_independent(res, outputs, seed, bar):
    """Delta and PAWN of each output in turn (the report's longest step), one bar
    step each; the same table as one call of :func:`analysis.moment_independent`."""
    parts, skipped = [], {}
    for output in outputs:
        part = analysis.moment_independent(res, [output], seed)
        skipped |= part.attrs["skipped"]
        if len(part):
            parts.append(part)
        bar.update()
    table = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    table.attrs["skipped"] = skipped
    return table


def _decide(res, study, sampled):
    """The decision table of the listed classes and that of the optimum (None without
    costs), each ``(table, cheapest)``; None without specs or classes."""
    specs, classes = study.analyses.get("specs", []), study.analyses.get("classes", [])
    if not (specs and classes and len(sampled)):
        return None
    simulated = class_results(res, study)
    seed = study.analyses.get("seed", 0)
    listed = analysis.decision_table(specs, classes, simulated, seed)
    best = [c for c in candidates(study) if c.name == OPTIMUM]
    return listed, analysis.decision_table(specs, best, simulated, seed) if best else None


def _top(table, value, conf):
    """``(input, value, conf)`` of the largest index in ``table`` (indexed by input)
    whose interval excludes zero, or None."""
    clear = table[(table[value] - table[conf]) > 0]
    if clear.empty:
        return None
    name = clear[value].idxmax()
    return name, clear.loc[name, value], clear.loc[name, conf]


def _answer_text(res, study, found) -> str:
    """The report's opening paragraph: the class to buy, the classes that miss and why,
    and which input each analysed spec output depends on most."""
    parts = []
    if found.decision is None:
        parts.append("The study names no specs or tolerance classes to decide between.")
    else:
        table, cheapest = found.decision
        specs = {s.label(): s for s in study.analyses["specs"]}
        costs = table.groupby(level="class", sort=False)["cost"].first()
        if cheapest is None:
            parts.append("**No candidate tolerance class meets every spec.**")
        else:
            parts.append(
                f"**Buy '{cheapest}'** (relative cost {costs[cheapest]:g}): it is the "
                "cheapest tolerance class that meets every spec."
            )
        for name, cost in costs.items():
            if cheapest is not None and cost > costs[cheapest]:
                continue
            rows = table.xs(name, level="class")
            failed = rows[~rows["pass"]]
            if failed.empty:
                continue
            label, row = next(iter(failed.iterrows()))
            parts.append(
                f"'{name}' (cost {cost:g}) misses {spec_text(specs[label], res.units)}: "
                f"{percent(row['out_of_spec'])} out of spec."
            )
    if found.optimum is not None:
        parts.append(_optimum_text(study, found.optimum))
    if found.sobol is not None and (top := _top(found.sobol, "ST", "ST_conf")):
        name, st, conf = top
        name = labels.describe(name)[0]
        parts.append(
            f"{name[0].upper()}{name[1:]} carries {percent(st)} of the return difference's "
            f"variance (total Sobol index {_bound(st, conf)})."
        )
    dynamic = [s.output for s in study.analyses.get("specs", []) if s.output != RETURN_DIFFERENCE]
    if len(found.delta):
        for output in dict.fromkeys(dynamic or found.delta["output"].tolist()[:1]):
            rows = found.delta[found.delta["output"] == output].set_index("input")
            if rows.empty:
                continue
            top = _top(rows, "delta", "delta_conf")
            what = _output_phrase(output)
            parts.append(
                f"{what[0].upper()}{what[1:]} depends most on {labels.describe(top[0])[0]} "
                f"(Borgonovo delta {_bound(top[1], top[2])})."
                if top
                else f"No input is distinguishable from zero for {what}."
            )
    return " ".join(parts)


def _optimum_text(study, decision) -> str:
    """A sentence on the cheapest bands of the cost model and their simulated check."""
    best = optimum(study)
    costs = study.analyses["costs"]
    listed = ", ".join(
        f"'{c.name}' {model_cost(c.chain, costs):.3g}" for c in study.analyses["classes"]
    )
    table, cheapest = decision
    verdict = "meet every spec" if cheapest else "miss a spec"
    how = (
        f"when simulated ({int(table['n'].min())} realizations)"
        if (table["n"] < analysis.CLASS_SAMPLES).any()
        else "by Monte Carlo"
    )
    return (
        f"The cheapest bands of the cost model cost {best.cost:.3g} (listed classes: "
        f"{listed}) and {verdict} {how}."
    )


def _output_phrase(output: str) -> str:
    """``pulse.overshoot_percent`` -> ``'the overshoot after the release (pulse)'``."""
    if output != RETURN_DIFFERENCE and "." in output:
        experiment, metric = output.split(".", 1)
        return f"the {labels.describe(metric)[0]} ({experiment})"
    return f"the {labels.describe(output)[0]}"


def _answer(doc, out, res, study, decision):
    doc.heading("Which tolerance class to buy")
    if decision is None:
        doc.text("The study names no specs or tolerance classes ([analyses] specs, classes).")
        return
    table, cheapest = decision
    specs = {s.label(): s for s in study.analyses["specs"]}
    rows = [_decision_row(n, specs[label], row, res.units) for (n, label), row in table.iterrows()]
    shown = pd.DataFrame(rows)
    _save_table(out, "decision", table, shown)
    verdict = (
        f"The cheapest class that meets every spec is '{cheapest}'."
        if cheapest
        else "No candidate class meets every spec."
    )
    doc.text(verdict + " " + READING)
    doc.table(shown)


READING = (
    "Fractions out of spec come with their 95 % Wilson interval over the n realizations "
    "they come from: the return difference from each class's own Monte Carlo of the "
    "tolerance chain, a dynamic output from the realizations simulated for that class "
    "(the same points of the unit cube for every class, mapped through its laws). A "
    "spec passes when the fraction out of spec is at most 100 % less its level; a "
    "failed realization counts as out of spec."
)


def _decision_row(name, spec, row, units) -> dict:
    """One row of a decision table as shown."""
    unit = labels.unit(spec.output, units)
    interval = f" ({percent(row['out_of_spec_low'])} – {percent(row['out_of_spec_high'])})"
    return {
        "class": name,
        "spec": spec_text(spec, units),
        "cost": f"{row['cost']:g}",
        "mean": quantity(row["mean"], unit),
        "p95": quantity(row["p95"], unit),
        "p99.73": quantity(row["p99.73"], unit),
        "out of spec (95 % interval)": percent(row["out_of_spec"]) + interval,
        "n": f"{row['n']:d}",
        "pass": "pass" if row["pass"] else "fail",
    }


def _class_figures(doc, out, study, decision):
    """Each class's return difference against its spec, and cost against the fraction
    out of spec of every spec."""
    if decision is None:
        return
    table, _ = decision
    seed = study.analyses.get("seed", 0)
    samples = {
        c.name: analysis.class_samples(c.chain, seed)[RETURN_DIFFERENCE]
        for c in study.analyses["classes"]
    }
    plots.class_return_differences(
        samples, _spec_limit(study), out / "figures" / "class_return_difference.png"
    )
    doc.figure(
        "class_return_difference.png",
        f"Return difference of each class ({analysis.CLASS_SAMPLES} Monte Carlo samples) "
        "against the spec",
    )
    specs = study.analyses["specs"]
    allowed = {s.label(): 1.0 - s.level / 100.0 for s in specs}
    plots.cost_against_out_of_spec(table, allowed, out / "figures" / "class_cost.png")
    doc.figure(
        "class_cost.png",
        "Relative cost against the fraction out of spec of each class, with its 95 % "
        "interval; dashed: the fraction each spec allows",
    )


def _optimum(doc, out, res, study, decision):
    """The cheapest bands of the cost model: their table, how they fare against every
    spec, and the Pareto chart of cost against p99.73."""
    best = optimum(study)
    if best is None:
        return
    doc.heading("The cheapest tolerances")
    costs = study.analyses["costs"]
    if best.chain is None:
        doc.text("No bands within the allowed widths meet the return-difference specs.")
        return
    laws = dict(zip(study.chain.tolerance_names(), study.chain.deviations(), strict=True))
    found = dict(zip(best.chain.tolerance_names(), best.chain.deviations(), strict=True))
    bands = pd.DataFrame(
        {
            name: {
                "as studied lower": laws[name].lower,
                "as studied upper": laws[name].upper,
                "continuous band": best.widths[name],
                "lower": found[name].lower,
                "upper": found[name].upper,
                "band": found[name].band,
                "a": cost.a,
                "b": cost.b,
                "cost": float(cost(found[name].band)),
            }
            for name, cost in costs.items()
        }
    ).T.rename_axis("tolerance")
    _save_table(out, "optimum", bands)
    doc.text(
        f"The cost model a + b / band (µm) per tolerance, minimised with scipy.optimize "
        f"(SLSQP) over each band's allowed widths with every return-difference spec met "
        f"in closed form, the bands then rounded to whole µm and checked by Monte Carlo "
        f"({analysis.CLASS_SAMPLES} samples): total cost {best.cost:.4g}, which "
        f"{'meets' if best.meets else 'misses'} the return-difference specs. A thickness "
        "band keeps its lower limit, a centre-distance band its centre; the other "
        "tolerances keep the study's bands."
    )
    doc.table(_optimum_shown(bands))
    if decision is not None:
        table, cheapest = decision
        specs = {s.label(): s for s in study.analyses["specs"]}
        rows = [
            _decision_row(n, specs[label], row, res.units) for (n, label), row in table.iterrows()
        ]
        _save_table(out, "optimum_decision", table, pd.DataFrame(rows))
        verdict = "meet every spec" if cheapest else "miss a spec"
        doc.text(f"Simulated as one more class, the cheapest bands {verdict}:")
        doc.table(pd.DataFrame(rows))
    _pareto(doc, out, study, best)


def _optimum_shown(bands: pd.DataFrame) -> pd.DataFrame:
    """The optimum's bands as shown: each tolerance's label, bands as [lower, upper]."""
    return pd.DataFrame(
        {
            "tolerance": [labels.describe(n)[0] for n in bands.index],
            "as studied [µm]": [
                f"[{r['as studied lower']:g}, {r['as studied upper']:g}]"
                for _, r in bands.iterrows()
            ],
            "cheapest, continuous band [µm]": [f"{w:.1f}" for w in bands["continuous band"]],
            "cheapest, whole µm [µm]": [
                f"[{r['lower']:g}, {r['upper']:g}]" for _, r in bands.iterrows()
            ],
            "a": [f"{v:g}" for v in bands["a"]],
            "b [cost · µm]": [f"{v:g}" for v in bands["b"]],
            "cost": [f"{v:.3g}" for v in bands["cost"]],
        }
    )


def _pareto(doc, out, study, best):
    """The Pareto chart: least model cost against p99.73, the listed classes and the
    optimum marked at their Monte Carlo p99.73."""
    costs, seed = study.analyses["costs"], study.analyses.get("seed", 0)
    front = pareto_front(study.chain, costs)
    listed = pd.DataFrame(
        {
            c.name: {
                "p99.73": np.percentile(
                    analysis.class_samples(c.chain, seed)[RETURN_DIFFERENCE], P9973
                ),
                "cost": model_cost(c.chain, costs),
            }
            for c in study.analyses["classes"]
        }
    ).T
    point = (np.percentile(best.samples[RETURN_DIFFERENCE], P9973), best.cost)
    _save_table(out, "pareto", front)
    plots.pareto_chart(front, listed, point, _spec_limit(study), out / "figures" / "pareto.png")
    doc.figure(
        "pareto.png",
        "Cost against the return difference's p99.73: the least cost of the model for each "
        "p99.73 (closed form), the listed classes and the rounded optimum (Monte Carlo)",
    )


def _return_difference(doc, out, study, sampled):
    doc.heading("Return difference at the output shaft")
    closed = study.chain.return_difference()
    tables = {
        f"stage {k + 1}": return_difference(s).table() for k, s in enumerate(study.chain.stages)
    }
    tables["chain (output shaft)"] = closed.table()
    table = pd.concat(tables, names=["where", "quantity"])
    shown = _formatted(table.round(3).rename(columns=lambda c: c.replace("_", " ")), 6)
    _save_table(out, "closed_form", table, shown)
    doc.text(
        "Closed form (the paper's formula): the mean, the probable range (root sum of "
        "squares of the tolerances) and the worst case, per stage on its driven shaft "
        "and for the chain at the output shaft."
    )
    doc.table(shown)
    if len(sampled):
        plots.return_difference_histogram(
            sampled[RETURN_DIFFERENCE],
            closed,
            _spec_limit(study),
            out / "figures" / "histogram.png",
        )
        doc.figure(
            "histogram.png",
            f"Return difference of the {len(sampled)} sampled realizations over the "
            "closed-form normal (Freedman–Diaconis bins)",
        )
    plots.contribution_bars(closed.contributions, out / "figures" / "contributions.png")
    doc.figure("contributions.png", "Each tolerance's share of the variance (closed form)")


def _spec_limit(study):
    for spec in study.analyses.get("specs", []):
        if spec.output == RETURN_DIFFERENCE:
            return spec.limit
    return None


def _index_table(table, columns, distinguishable):
    """A table of indices as shown: the input's label, each ``(value, conf)`` as
    ``value ± conf``, whether ``distinguishable`` (a column) from zero."""
    rows = []
    for name, row in table.iterrows():
        shown = {"input": labels.label(name)}
        for header, (value, conf) in columns.items():
            shown[header] = _bound(row[value], row[conf])
        shown["distinguishable from 0"] = "yes" if row[distinguishable] else "no"
        rows.append(shown)
    return pd.DataFrame(rows)


def _sensitivity(doc, out, res, study, found):
    doc.heading("Which tolerance matters")
    sobol = found.sobol
    shown = _index_table(
        sobol,
        {"S1 (first order)": ("S1", "S1_conf"), "ST (total)": ("ST", "ST_conf")},
        "ST_distinguishable",
    )
    _save_table(out, "sobol_return_difference", sobol, shown)
    plots.index_bars(
        sobol,
        "ST",
        "ST_conf",
        "Return difference: total-order Sobol index",
        out / "figures" / "sobol_return_difference.png",
        name="total-order Sobol index ST",
    )
    doc.figure(
        "sobol_return_difference.png",
        "Sobol total-order indices of the return difference (SALib, 95 % bootstrap intervals)",
    )
    doc.table(shown)
    morris = found.morris
    shown = _index_table(
        morris.assign(sigma_conf=0.0),
        {"μ* [arcmin]": ("mu_star", "mu_star_conf")},
        "distinguishable",
    )
    shown.insert(2, "σ [arcmin]", [f"{s:.2f}" for s in morris["sigma"]])
    _save_table(out, "morris_return_difference", morris, shown)
    doc.text(
        "Morris screening of the return difference: μ* is the mean absolute change of "
        "the return difference per step across each input's range, σ its spread "
        "(interactions, nonlinearity)."
    )
    doc.table(shown)
    if len(res.sampled) < MIN_SAMPLED:
        doc.text(
            f"The per-output indices need at least {MIN_SAMPLED} sampled realizations; "
            f"this study has {len(res.sampled)}."
        )
        return
    if found.saltelli is not None:
        doc.text("Sobol indices of every output from the study's Saltelli design:")
        _per_output(doc, out, res, found.saltelli, "sobol", "ST", "Sobol total-order index")
    doc.text(
        "Moment-independent Borgonovo delta and PAWN on the study's sample (no extra "
        "runs); failed realizations are left out and counted in 'left out'."
    )
    _per_output(doc, out, res, found.delta, "delta", "delta", "Borgonovo delta")


def _per_output(doc, out, res, indices, kind, value, name):
    """Save an (output, input) table of indices, name the skipped outputs and chart each
    output's ``value`` with its ``<value>_conf`` interval."""
    table = indices.set_index(["output", "input"]) if len(indices) else indices
    for output, why in indices.attrs["skipped"].items():
        doc.text(f"{res.label(output)}: not analysed ({why}).")
    rows = []
    for output, part in indices.groupby("output", sort=False) if len(indices) else ():
        figure = f"{kind}_{output.replace('.', '_')}.png"
        title = res.label(output)
        plots.index_bars(
            part.set_index("input"),
            value,
            f"{value}_conf",
            title,
            out / "figures" / figure,
            name=name,
        )
        doc.figure(figure, f"{name} of {title}")
        for _, row in part.iterrows():
            shown = {"output": title, "input": labels.label(row["input"])}
            shown[name] = _bound(row[value], row[f"{value}_conf"])
            if "S1" in row:
                shown["S1 (first order)"] = _bound(row["S1"], row["S1_conf"])
            if "pawn_median" in row:
                shown["PAWN median"] = f"{row['pawn_median']:.2f}"
            if "left_out" in row:
                shown["left out"] = str(int(row["left_out"]))
            shown["distinguishable from 0"] = (
                "yes" if row[value] - row[f"{value}_conf"] > 0 else "no"
            )
            rows.append(shown)
    shown = pd.DataFrame(rows)
    _save_table(out, f"{kind}_outputs", table, shown)
    if rows:
        doc.table(shown)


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
            load = spec.experiment.response_channel(study.stages)
            if load in traces:
                speeds = {
                    "with backlash": traces[load].sel(realization=with_b).values,
                    "without backlash": traces[load].sel(realization=without).values,
                }
                plots.load_speed(
                    t, speeds, omega / study.chain.ratio, out / "figures" / "fig3_load_speed.png"
                )
                doc.figure("fig3_load_speed.png", "Fig. 3: load speed after start-up")
                rows = {k: spec.experiment.responses(t, w) for k, w in speeds.items()}
                table = pd.DataFrame(rows).T
                _save_table(out, "fig3_load_speed", table)
                doc.table(table, 7)
        load = spec.experiment.response_channel(study.stages)
        if isinstance(spec.experiment, TorquePulse) and load in traces:
            release = spec.experiment.release
            angles = {
                "with backlash": traces[load].sel(realization=with_b).values,
                "without backlash": traces[load].sel(realization=without).values,
            }
            plots.load_response(t, angles, release, out / "figures" / "fig4_load_response.png")
            doc.figure("fig4_load_response.png", "Fig. 4: load response to the torque pulse")
            doc.table(
                pd.DataFrame({k: spec.experiment.responses(t, a) for k, a in angles.items()}).T
            )


def _bands(doc, out, res, study):
    shown = False
    sampled_index = res.sampled.index
    for spec in study.experiments:
        traces = res.traces.get(spec.name)
        channel = spec.experiment.response_channel(study.stages)
        if traces is None or channel is None or channel not in traces:
            continue
        sampled = [r for r in traces.realization.values if r in sampled_index]
        ok = res.metrics.xs(spec.name, level="experiment")["status"] == 0
        keep = [r for r in sampled if ok[r]]
        failed = len(sampled) - len(keep)
        if len(keep) < 3:
            continue
        if not shown:
            doc.heading("Ensemble responses")
            shown = True
        name = f"bands_{spec.name}.png"
        _, units, long_name = trace_channels(study.stages)[channel]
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
        rows[f"{name}.{study.train.elements[name][index]}_percent"] = {
            "upper": d.upper,
            "lower": d.lower,
            "distribution": d.distribution,
            "sigma_level": d.sigma_level,
            "mean_shift": d.mean_shift,
            "unit": labels.NOMINAL,
        }
    inputs = pd.DataFrame(rows).T.rename_axis("input")
    shown = pd.DataFrame(
        {
            "input": [labels.describe(n)[0] for n in inputs.index],
            "lower": [f"{v:g}" for v in inputs["lower"]],
            "upper": [f"{v:g}" for v in inputs["upper"]],
            "unit": inputs["unit"].tolist(),
            "distribution": inputs["distribution"].tolist(),
            "band = ± σ level": [f"{v:g} σ" for v in inputs["sigma_level"]],
            "mean shift": [f"{v:g}" for v in inputs["mean_shift"]],
        }
    )
    _save_table(out, "inputs", inputs, shown)
    doc.text(
        "The uncertain inputs, each a process over its limit deviations (upper, lower; "
        "for a normal process the band is ± the σ level about its centre plus the mean "
        "shift):"
    )
    doc.table(shown)
    doc.text(
        "Experiments: "
        + "; ".join(
            f"{s.name} ({s.type}, {s.experiment.duration:g} s, "
            f"output every {s.experiment.output_dt:g} s)"
            for s in study.experiments
        )
        + "."
    )
    m = res.manifest
    manifest = {
        "study file": m["study"],
        "sha256": m["digest"],
        "seed": m["seed"],
        "method": m["method"],
        "realizations": m["realizations"],
        "realizations per chunk": m["chunk"],
        "created": m["created"],
        **{f"RK4 step, {k} [s]": f"{v:.4g}" for k, v in m["dt"].items()},
        **{f"version of {k}": v for k, v in m["versions"].items()},
    }
    doc.table(
        pd.DataFrame({"manifest": list(manifest), "value": list(map(str, manifest.values()))})
    )
    for name, check in m.get("step_check", {}).items():
        doc.text(describe(name, check))
    failed = res.status[(res.status != "ok").any(axis=1)]
    doc.text(
        f"Failed realizations: {len(failed)}"
        + ("" if failed.empty else f" ({', '.join(map(str, failed.index))})")
        + "."
    )
