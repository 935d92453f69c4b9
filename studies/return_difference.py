"""Return-difference study of the reference drive: closed form and Monte Carlo.

Writes into ``--out``: ``closed_form.csv`` and ``.md`` (per stage and the chain),
``contributions.csv``, ``summary.csv`` and ``return_difference.png``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

import tolstack as ts
from tolstack.plots import return_difference_histogram
from tolstack.reference import reference_chain

SAMPLES = 100_000
SEED = 1
SPEC_ARCMIN = 6.0


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    chain = reference_chain()
    start = time.perf_counter()
    tables = {
        f"stage {k + 1} (on its driven shaft)": ts.return_difference(s).table()
        for k, s in enumerate(chain.stages)
    }
    closed = chain.return_difference()
    tables["chain (on the output shaft)"] = closed.table()
    table = pd.concat(tables, names=["where", "quantity"])
    table.to_csv(out / "closed_form.csv")
    (out / "closed_form.md").write_text(table.round(3).to_markdown())
    closed.contributions.to_csv(out / "contributions.csv")
    samples = chain.sample(n=SAMPLES, seed=SEED, method="lhs")
    summary = ts.summarize(samples["return_difference_arcmin"], spec=SPEC_ARCMIN)
    summary.to_csv(out / "summary.csv")
    return_difference_histogram(
        samples["return_difference_arcmin"], closed, SPEC_ARCMIN, out / "return_difference.png"
    )
    print(table.round(3).to_string())
    print("\nvariance share [%]\n" + closed.contributions.round(2).to_string())
    print(f"\nMonte Carlo, {SAMPLES} LHS samples, seed {SEED}:\n" + summary.to_string())
    print(f"\nwrote {out}/ in {time.perf_counter() - start:.2f} s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("reports/return_difference"))
    main(parser.parse_args().out)
