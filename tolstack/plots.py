"""Figures, drawn with seaborn on matplotlib's file-only Agg backend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import seaborn as sns  # noqa: E402
from scipy import stats  # noqa: E402

sns.set_theme(style="whitegrid", context="notebook")


def return_difference_histogram(
    values, closed_form, spec: float | None = None, path=None
) -> plt.Figure:
    """Histogram of sampled return difference [arcmin] over the closed-form normal.

    Parameters
    ----------
    values : array_like, shape (n,)
        Monte Carlo return difference [arcmin].
    closed_form : ReturnDifference
        Its mean and RSS range give the normal ``N(mean, (rss/3)^2)`` drawn on top.
    spec : float, optional
        Specification limit [arcmin], drawn as a vertical line.
    path : path-like, optional
        Where to save the PNG; the figure is closed after saving.
    """
    fig, ax = plt.subplots(figsize=(7, 4))
    sns.histplot(np.asarray(values), stat="density", bins=80, ax=ax, label="Monte Carlo")
    a = closed_form.angle
    x = np.linspace(a.worst_min, a.worst_max, 400)
    ax.plot(
        x,
        stats.norm.pdf(x, a.mean, a.rss / 3.0),
        color="C3",
        label="closed form, normal (±3σ = RSS)",
    )
    for edge in (a.probable_min, a.probable_max):
        ax.axvline(edge, color="C3", ls=":", lw=1)
    ax.axvline(a.worst_max, color="k", ls="--", lw=1, label="worst case")
    if spec is not None:
        ax.axvline(spec, color="C1", lw=2, label=f"spec {spec:g}'")
    ax.set_xlabel("return difference at the output shaft [arcmin]")
    ax.set_ylabel("density [1/arcmin]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def _save(fig, path):
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def pinion_speed(time, speed, points, motor_speed: float, path=None) -> plt.Figure:
    """Paper Fig. 2: first-stage pinion speed [rad/s] with its fluctuation points marked.

    ``points`` is the table of :func:`tolstack.response.fluctuation_points`.
    """
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(time, speed, lw=0.6, color="C0", label="gear 1 (pinion)")
    ax.axhline(motor_speed, color="k", lw=0.8, ls=":", label=f"motor {motor_speed:g} rad/s")
    marked = np.asarray(speed)[np.searchsorted(time, points["time"].to_numpy())]
    ax.plot(
        points["time"],
        marked,
        "o",
        mfc="none",
        color="C3",
        label="fluctuation points",
    )
    for k, (t, w) in enumerate(zip(points["time"], marked, strict=True), start=1):
        ax.annotate(
            str(k),
            (t, w),
            textcoords="offset points",
            xytext=(3, 6),
            fontsize=8,
            color="C3",
        )
    spread = 5 * np.abs(points["deviation"]).max() if len(points) else 0.01 * motor_speed
    ax.set_ylim(motor_speed - spread, motor_speed + spread)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("pinion speed [rad/s]")
    ax.legend(fontsize=8, loc="lower right")
    return _save(fig, path)


def load_speed(time, speeds: dict, mean_speed: float, path=None) -> plt.Figure:
    """Paper Fig. 3: load speed [rad/s], one line per labelled trace in ``speeds``."""
    fig, ax = plt.subplots(figsize=(9, 4))
    for k, (label, w) in enumerate(speeds.items()):
        ax.plot(time, w, lw=0.7, color=f"C{k}", label=label)
    ax.axhline(mean_speed, color="k", lw=0.8, ls=":", label=f"kinematic {mean_speed:.7f} rad/s")
    ax.set_ylim(0.0, 2.5 * mean_speed)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("load speed [rad/s]")
    ax.legend(fontsize=8)
    return _save(fig, path)


def load_response(time, angles: dict, release: float, path=None) -> plt.Figure:
    """Paper Fig. 4: load angle [mrad] after a torque pulse, with and without backlash."""
    fig, ax = plt.subplots(figsize=(9, 4))
    for k, (label, a) in enumerate(angles.items()):
        ax.plot(time, 1e3 * np.asarray(a), lw=0.8, color=f"C{k}", label=label)
    ax.axvline(release, color="k", lw=0.8, ls=":", label="torque released")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("load angle [mrad]")
    ax.legend(fontsize=8)
    return _save(fig, path)


def contribution_bars(shares, path=None) -> plt.Figure:
    """The chain's closed-form variance shares [%] per tolerance, largest first."""
    shares = shares.sort_values(ascending=True)
    fig, ax = plt.subplots(figsize=(7, 0.4 * len(shares) + 1.2))
    ax.barh(shares.index, shares.values, color="C0")
    for y, v in enumerate(shares.values):
        ax.text(v, y, f" {v:.1f} %", va="center", fontsize=8)
    ax.set_xlabel("share of the return difference's variance [%]")
    ax.set_xlim(0, max(100.0, shares.max() * 1.15))
    return _save(fig, path)


def index_bars(table, value: str, conf: str, title: str, path=None) -> plt.Figure:
    """Sensitivity indices with their confidence intervals; grey where the interval
    contains zero (not distinguishable from zero). ``table`` is indexed by input."""
    t = table.sort_values(value)
    fig, ax = plt.subplots(figsize=(7, 0.4 * len(t) + 1.2))
    clear = (t[value] - t[conf]) > 0
    ax.barh(
        t.index,
        t[value],
        xerr=t[conf],
        color=np.where(clear, "C0", "0.8"),
        capsize=3,
        error_kw={"lw": 1},
    )
    for y, ok in enumerate(clear):
        if not ok:
            ax.text(0, y, "  not distinguishable from 0", va="center", fontsize=7, color="0.3")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel(f"{value} (bars: {conf})")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def percentile_bands(
    time, traces, label: str, scale: float = 1.0, path=None, left_out: int = 0
) -> plt.Figure:
    """5-95 % and 25-75 % bands and the median of an ensemble of traces
    (``traces`` shape (realizations, time)), multiplied by ``scale`` for display;
    ``left_out`` failed realizations are not among them and are counted in the title."""
    x = np.asarray(traces) * scale
    q = np.percentile(x, [5, 25, 50, 75, 95], axis=0)
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.fill_between(time, q[0], q[4], color="C0", alpha=0.2, lw=0, label="5-95 %")
    ax.fill_between(time, q[1], q[3], color="C0", alpha=0.4, lw=0, label="25-75 %")
    ax.plot(time, q[2], color="C0", lw=0.8, label="median")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(label)
    failed = f", {left_out} failed left out" if left_out else ""
    ax.set_title(f"{x.shape[0]} sampled realizations{failed}", fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)
