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
