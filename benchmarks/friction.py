"""Coulomb friction's law of the step against the smoothed law it replaced (issue 29), as
ratios from one run.

The yardstick is the kernel as it was before the law of the step, kept verbatim in
``smoothed_friction/`` (``ensemble.py`` and ``friction.py``, compiled by
``kernel_ab.variant``): ``T_c tanh(w / w_s)`` with ``w_s = 1e-6 rad/s``, whose slope
``T_c / w_s`` sets its stability limit where a light shaft has friction. Each drive runs
one chunk (``LANES``) of realizations in this thread through the same arguments that
:func:`tolstack.simulate` gives the kernel, each law at its own step (the library's
``stable_dt``, or the study's step), the two sides in turn, ``PAIRS`` pairs:

- the default study (``studies/tolerance.toml``) and ``studies/three_stage.toml``: their
  sampled realizations through each experiment at the study's step, ``SHORT`` s of it
  (steps per realization are given for the whole experiment);
- a friction drive: the reference drive with a torque-driven 2e-6 kg m^2 motor under
  1e-3 N m of Coulomb friction, bearing friction on every gear shaft and the load's,
  backlash, a 10 mN m motor pulse, 10 ms.

It prints, per drive and experiment, each side's step and steps per realization, the
seconds of each call and the median ratio yardstick / law of the step (above 1: the law
of the step is faster), and for the friction drive the step ``dt="auto"`` takes (0.9 x
the limit where it passes) holding its mesh deflections.
"""

# isort: off
import tolstack as ts  # before numba: it sets numba's vectoriser and CPU options (__init__)

# isort: on
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from kernel_ab import (
    ECCENTRIC,
    LOCATED,
    Yardstick,
    bit_for_bit,
    pairs_of_calls,
    recorded_arguments,
    run_chunk,
    variant,
)

from tolstack.dynamics.kernel import ensemble
from tolstack.dynamics.stepcheck import auto_step
from tolstack.results import storage
from tolstack.study.file.load import load_study
from tolstack.study.runner import step_sizes

ROOT = Path(__file__).resolve().parent.parent
SMOOTHING = 1e-6  # rad/s, the smoothed law's default w_s before issue 29
PAIRS = 11
SHORT = {"pulse": 3.0, "startup": 5.0}  # s simulated of a study's experiments per call


def friction_drive():
    """The friction drive: its train, experiment and half-gaps."""
    train = ts.reference_drive().replace(coulomb_friction=[1e-3, 2e-5, 2e-4, 2e-5, 2e-4, 5e-3])
    experiment = ts.Experiment(
        duration=0.01,
        output_dt=1e-4,
        motor="torque",
        motor_torque_steps=(ts.Step(5e-4, 0.0, 1e-3, 0.01), ts.Step(2e-3, 0.0, 2.5e-3, -0.01)),
    )
    gaps = np.random.default_rng(0).uniform(5e-6, 25e-6, (ensemble.LANES, 2))
    return train, experiment, gaps


def compare(label, yardstick, new, old_side, new_side, full_steps, pairs=PAIRS, check=True):
    """Time the two sides (``(train, experiment, gaps, dt, position)`` each) in turn and
    print the line of one drive's experiment; with ``check``, whether the kernel under the
    smoothed law gives the yardstick's traces, metrics and status bit for bit."""
    calls = {
        "yardstick": (yardstick, recorded_arguments(*old_side)),
        "step law": (new, recorded_arguments(*new_side)),
    }
    _, seconds, _ = pairs_of_calls(calls, pairs)
    ratio = np.median(np.array(seconds["yardstick"]) / np.array(seconds["step law"]))
    # the smoothed law, asked for, runs today's code: the yardstick's numbers bit for bit
    smoothed = calls["yardstick"][1]
    same = (
        bit_for_bit(run_chunk(yardstick, smoothed)[1], run_chunk(new, smoothed)[1])
        if check
        else None
    )
    old_dt, new_dt = old_side[3], new_side[3]
    print(
        f"{label}: step {old_dt:.4g} s -> {new_dt:.4g} s, steps per realization "
        f"{full_steps(old_dt):,} -> {full_steps(new_dt):,} "
        f"({full_steps(old_dt) / full_steps(new_dt):.3g}x); seconds a chunk, yardstick "
        + " ".join(f"{s:.3f}" for s in seconds["yardstick"])
        + ", step law "
        + " ".join(f"{s:.3f}" for s in seconds["step law"])
        + f"; yardstick / step law {ratio:.3f} (median of {pairs})"
        + ("" if same is None else f"; smoothed law identical to the yardstick: {same}")
    )


def shortened(experiment, duration):
    """``experiment``'s motor and load excitations over its first ``duration`` s."""
    fields = {f.name: getattr(experiment, f.name) for f in dataclasses.fields(ts.Experiment)}
    return ts.Experiment(**(fields | {"duration": duration}))


def study_rows(path: Path, yardstick):
    """The lines of a study's experiments: one chunk of its sampled realizations."""
    study = load_study(path)
    samples = study.simulated(study.samples())
    dt = step_sizes(study, samples)  # the study's own steps (checked where "auto")
    smoothed = study.train_for(samples).replace(friction_smoothing_speed=SMOOTHING)
    print(
        f"{path.name}: stability limit {study.train_for(samples).stability_limit():.6g} s "
        f"(smoothed law {smoothed.stability_limit():.6g} s); steps "
        + ", ".join(f"{k} {v:.4g} s" for k, v in dt.items())
    )
    chunk = samples.iloc[len(study.cases) :][: ensemble.LANES]
    train, gaps = study.train_for(chunk), storage.half_gaps(chunk)
    for spec in study.experiments:
        short = shortened(spec.experiment, SHORT[spec.name])
        position = study.gap_positions(spec, chunk)
        compare(
            f"{path.name} {spec.name}",
            yardstick,
            ensemble,
            (
                train.replace(friction_smoothing_speed=SMOOTHING),
                short,
                gaps,
                dt[spec.name],
                position,
            ),
            (train, short, gaps, dt[spec.name], position),
            lambda h, e=spec.experiment: round(e.duration / h),
        )


def main():
    start = time.perf_counter()
    yardstick = Yardstick(
        variant(Path(__file__).resolve().parent / "smoothed_friction"), (ECCENTRIC, LOCATED)
    )
    train, experiment, gaps = friction_drive()
    smoothed = train.replace(friction_smoothing_speed=SMOOTHING)
    free = "free"
    print(
        f"friction drive: stability limit {train.stability_limit(free):.4g} s, the smoothed "
        f"law's {smoothed.stability_limit(free):.4g} s, without Coulomb friction "
        f"{train.replace(coulomb_friction=np.zeros(6)).stability_limit(free):.4g} s"
    )
    compare(
        "friction drive",
        yardstick,
        ensemble,
        (smoothed, experiment, gaps, smoothed.stable_dt(free)),
        (train, experiment, gaps, train.stable_dt(free)),
        lambda h: math.ceil(experiment.duration / h * (1 - 1e-12)),
        pairs=1,
        check=False,  # another 10 s of the smoothed law's steps
    )
    check = auto_step(train, experiment, gaps, gate=["dte_peak1", "dte_rms1", "dte_rms2"])
    print(
        f"friction drive, dt='auto' holding its mesh deflections: {check.dt:.4g} s = "
        f"{check.dt / check.limit:.2f} x the limit (passed {check.passed}, set by "
        f"{check.set_by or 'the stability limit'}), "
        f"{math.ceil(experiment.duration / check.dt * (1 - 1e-12)):,} steps per realization"
    )
    for path in ("tolerance.toml", "three_stage.toml"):
        study_rows(ROOT / "studies" / path, yardstick)
    print(f"({time.perf_counter() - start:.0f} s in all, compilation of the yardstick included)")


if __name__ == "__main__":
    main()
