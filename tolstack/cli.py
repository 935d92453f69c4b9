"""The ``tolstack`` command: run a study, show its results."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import pandas as pd
import typer

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Gear tolerances to return difference, dynamics and decisions.",
)


@app.command()
def run(
    study: Annotated[Path, typer.Argument(help="Study file (TOML).")],
    out: Annotated[
        Path | None, typer.Option(help="Results folder [default: reports/<file stem>].")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="'dask' for a local Dask cluster, or tcp://HOST:PORT of a running scheduler."
        ),
    ] = None,
    report: Annotated[bool, typer.Option(help="Write the report when the run is complete.")] = True,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
):
    """Run STUDY, resuming where an earlier run of the same file stopped."""
    from tolstack.runner import run_study
    from tolstack.studyfile import StudyError, load_study

    out = out or Path("reports") / study.stem
    try:
        run_study(load_study(study), out, scheduler=scheduler, progress=progress)
    except (StudyError, FileNotFoundError) as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    if report:
        from tolstack.report import write_report

        typer.echo(f"report: {write_report(out)}")


@app.command()
def show(results: Annotated[Path, typer.Argument(help="Results folder of `tolstack run`.")]):
    """Print the summary of a results folder."""
    from tolstack.results import open_results

    res = open_results(results)
    m = res.manifest
    typer.echo(
        f"{m['name']}: {m['realizations']} realizations, method {m['method']}, "
        f"seed {m['seed']}, study sha256 {m['digest'][:12]}"
    )
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        typer.echo(res.summary().to_string(float_format=lambda x: f"{x:.4g}"))


if __name__ == "__main__":
    app()
