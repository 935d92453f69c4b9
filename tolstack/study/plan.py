"""What a study would run, without running it (``tolstack check``): each run's
realizations and experiments, the step, the realization-steps, the memory of its
samples, and a time estimate from a short timed probe of the kernel on this machine.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
from numba import get_num_threads

from tolstack.columns import CASE
from tolstack.dynamics.experiment import Experiment
from tolstack.dynamics.kernel.ensemble import LANES
from tolstack.dynamics.kernel_run import prepare, step_for
from tolstack.dynamics.simulate import simulate
from tolstack.results.storage import half_gaps
from tolstack.study.classes import class_studies
from tolstack.study.definition import Study
from tolstack.study.file.size import sample_bytes

PROBE_STEPS = 100_000  # RK4 steps of each probe realization: a few tenths of a second


def plan(study: Study) -> pd.DataFrame:
    """One row a run and experiment: ``run`` ("study" or "class NAME"),
    ``experiment``, ``realizations``, ``dt_s`` (:func:`study_step`), ``steps`` per
    realization, ``realization_steps`` and ``sample_bytes`` of the run's samples."""
    runs = {"study": study} | {f"class {n}": s for n, s in class_studies(study).items()}
    rows = []
    for run, derived in runs.items():
        for spec in derived.experiments:
            dt = study_step(derived, spec.experiment)
            steps = spec.experiment.output_points * round(spec.experiment.output_dt / dt)
            rows.append(
                {
                    "run": run,
                    "experiment": spec.name,
                    "realizations": derived.realizations,
                    "dt_s": dt,
                    "steps": steps,
                    "realization_steps": derived.realizations * steps,
                    "sample_bytes": sample_bytes(derived, derived.realizations),
                }
            )
    return pd.DataFrame(rows)


def probe_rate(study: Study) -> tuple[float, int, bool, float]:
    """Realization-steps per second of this machine's kernel on the study's first
    experiment: ``(rate, realizations, compiled, compile_seconds)``, from runs of one
    output interval and of about :data:`PROBE_STEPS` steps on a kernel chunk per thread
    of the study's own samples (the difference of the two, so that what a call costs
    besides its steps cancels), after the kernel is loaded (or compiled, ``compiled``,
    in ``compile_seconds``)."""
    started = time.perf_counter()
    compiled = prepare(study.stages, study.locate_events)
    compile_seconds = time.perf_counter() - started
    spec = study.experiments[0]
    samples = study.samples()
    sampled = samples[samples[CASE].isna()] if len(samples) > len(study.cases) else samples
    n = LANES * get_num_threads()
    picks = sampled.iloc[np.arange(n) % len(sampled)]
    experiment = spec.experiment
    dt = study_step(study, experiment)
    every = round(experiment.output_dt / dt)
    points = max(1, round(PROBE_STEPS / every))
    train = study.train_for(picks)
    gaps = half_gaps(picks)
    position = study.gap_positions(spec, picks)
    located = study.locate_events
    _timed(train, _shortened(experiment, 1), gaps, position, dt, located)  # warm-up, not timed
    one = _timed(train, _shortened(experiment, 1), gaps, position, dt, located)
    many = _timed(train, _shortened(experiment, points), gaps, position, dt, located)
    return n * (points - 1) * every / max(many - one, 1e-9), n, compiled, compile_seconds


def _timed(train, experiment, gaps, position, dt, located) -> float:
    started = time.perf_counter()
    simulate(
        train, experiment, gaps, position, dt=dt, channels=(), progress=False, locate_events=located
    )
    return time.perf_counter() - started


def study_step(study: Study, experiment: Experiment) -> float:
    """The step [s] ``experiment`` runs at in ``study``: the given one or the nominal
    train's ``stable_dt``, shortened to divide ``output_dt``; with ``step = "auto"`` the
    check's first candidate, 0.9 x the nominal train's RK4 limit (the check before the
    run may choose a shorter one)."""
    if study.step == "auto":
        limit, _ = study.train.step_limits(experiment.motor_boundary)
        return step_for(study.train, experiment, 0.9 * limit)
    return step_for(study.train, experiment, study.step)


def _shortened(experiment: Experiment, points: int) -> Experiment:
    """``experiment`` cut to ``points`` output intervals, keeping the torque steps that
    end within them: the same work a step as the whole run."""
    duration = points * experiment.output_dt
    return Experiment(
        duration=duration,
        output_dt=experiment.output_dt,
        motor=experiment.motor,
        motor_speed=experiment.motor_speed,
        motor_torque_constant=experiment.motor_torque_constant,
        motor_torque_steps=tuple(s for s in experiment.motor_torque_steps if s.t1 <= duration),
        load_torque_constant=experiment.load_torque_constant,
        load_torque_steps=tuple(s for s in experiment.load_torque_steps if s.t1 <= duration),
    )
