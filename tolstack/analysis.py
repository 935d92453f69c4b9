"""The ``[analyses]`` table of a study: outputs to analyse, specifications, candidate
tolerance classes and seeds. Parsed and validated with the rest of the study file."""

from __future__ import annotations

ANALYSES_KEYS = ("outputs", "seed", "specs", "classes")


def parse_analyses(table, chain, experiments, errors) -> dict:
    """Validate ``[analyses]``; mistakes go to ``errors`` with their key paths."""
    if not isinstance(table, dict):
        errors.add("analyses", table, "must be a table")
        return {}
    for key in table:
        if key not in ANALYSES_KEYS:
            errors.add(
                f"analyses.{key}", table[key], f"unknown key; known: {', '.join(ANALYSES_KEYS)}"
            )
    return dict(table)
