"""tolstack: gear tolerances to return difference, backlash dynamics and decisions."""

from tolstack.gears import Chain, Stage
from tolstack.reference import reference_chain
from tolstack.return_difference import (
    EXACT_CONSTANT,
    PAPER_CONSTANT,
    ReturnDifference,
    Spread,
    return_difference,
)
from tolstack.summary import summarize, wilson_interval
from tolstack.tolerance import Deviation

__all__ = [
    "EXACT_CONSTANT",
    "PAPER_CONSTANT",
    "Chain",
    "Deviation",
    "ReturnDifference",
    "Spread",
    "Stage",
    "reference_chain",
    "return_difference",
    "summarize",
    "wilson_interval",
]
