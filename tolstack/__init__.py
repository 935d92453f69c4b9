"""tolstack: gear tolerances to return difference, backlash dynamics and decisions."""

from tolstack.experiment import Experiment, SpeedStartup, Step, TorquePulse
from tolstack.gears import Chain, Stage
from tolstack.reference import reference_chain
from tolstack.results import Results, open_results
from tolstack.return_difference import (
    EXACT_CONSTANT,
    PAPER_CONSTANT,
    ReturnDifference,
    Spread,
    return_difference,
)
from tolstack.runner import run_study
from tolstack.simulate import simulate
from tolstack.study import Study, StudyError, load_study
from tolstack.summary import summarize, wilson_interval
from tolstack.tolerance import Deviation
from tolstack.train import DriveTrain, reference_drive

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
    "DriveTrain",
    "Experiment",
    "SpeedStartup",
    "Step",
    "TorquePulse",
    "reference_drive",
    "simulate",
    "Results",
    "Study",
    "StudyError",
    "load_study",
    "open_results",
    "run_study",
]
