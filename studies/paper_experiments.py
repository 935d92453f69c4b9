"""The paper's two simulated experiments on the reference drive (paper §3.2, MODEL.md §3).

Experiment 1: the motor turns at 1 rpm from rest for 50 s. Experiment 2: a 1 N m load
torque pulse on a fixed motor, released at 2 s, 15 s in all. Both with the reference
chain's mean backlash (centred in the gaps) and without backlash. Writes into ``--out``
the figures ``fig2_pinion_speed.png``, ``fig3_load_speed.png``, ``fig4_load_response.png``,
the point table ``table1_points.csv`` and ``numbers.csv``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

import tolstack as ts
from tolstack import plots, response

START_TRANSIENT = 10.0  # s: the start-up impacts are over by then


def mean_gaps(chain: ts.Chain) -> np.ndarray:
    """Line-of-action half-gaps [m] of the chain's mean backlash, shape (1, 2)."""
    return np.array([[s.half_gap(ts.return_difference(s).backlash.mean) for s in chain.stages]])


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    train, chain = ts.reference_drive(), ts.reference_chain()
    gaps = np.vstack([mean_gaps(chain), np.zeros((1, 2))])  # with, without backlash
    labels = ("with backlash", "without backlash")

    clock = time.perf_counter()
    startup = ts.SpeedStartup(output_dt=1e-4)  # paper: 1 rpm, 50 s; finer output for the peaks
    exp1 = ts.simulate(train, startup, gaps, channels=["theta1", "omega1", "omega5"])
    t1 = exp1.time.values
    points = response.fluctuation_points(
        t1, exp1.omega1.values[0], startup.motor_speed, START_TRANSIENT, relative_height=0.02
    )
    points = response.with_mesh_phase(points, t1, exp1.theta1.values[0], chain.stages[0].teeth[0])
    points.index = pd.RangeIndex(1, len(points) + 1, name="point")
    points.to_csv(out / "table1_points.csv")
    plots.pinion_speed(
        t1, exp1.omega1.values[0], points, startup.motor_speed, out / "fig2_pinion_speed.png"
    )
    ratio = chain.ratio
    plots.load_speed(
        t1,
        dict(zip(labels, exp1.omega5.values, strict=True)),
        startup.motor_speed / ratio,
        out / "fig3_load_speed.png",
    )
    load = [response.speed_fluctuation(t1, w, START_TRANSIENT) for w in exp1.omega5.values]

    pulse = ts.TorquePulse()
    exp2 = ts.simulate(train, pulse, gaps, channels=["theta5"])
    release = pulse.load_torque_steps[1].t1
    plots.load_response(
        exp2.time.values,
        dict(zip(labels, exp2.theta5.values, strict=True)),
        release,
        out / "fig4_load_response.png",
    )
    decay = [response.release_response(exp2.time.values, a, release) for a in exp2.theta5.values]
    elapsed = time.perf_counter() - clock

    mesh_period = 2 * math.pi / (chain.stages[0].teeth[0] * startup.motor_speed)
    numbers = pd.DataFrame(
        {
            "with backlash": [
                points["same_phase_interval"].mean(),
                mesh_period,
                load[0]["mean"],
                load[0]["above_mean_percent"],
                *decay[0].values,
            ],
            "without backlash": [
                np.nan,
                mesh_period,
                load[1]["mean"],
                load[1]["above_mean_percent"],
                *decay[1].values,
            ],
        },
        index=[
            "same-phase fluctuation point interval [s]",
            "stage-1 mesh period [s]",
            "load mean speed [rad/s]",
            "load speed above mean [%]",
            "overshoot after release [%]",
            "decay time after release [s]",
            "oscillations after release",
            "release amplitude [rad]",
        ],
    )
    numbers.to_csv(out / "numbers.csv")
    print("Table 1, fluctuation points of the pinion speed:\n" + points.round(4).to_string())
    print("\n" + numbers.to_string(float_format=lambda x: f"{x:.6g}"))
    print(
        f"\nwrote {out}/ in {elapsed:.1f} s (dt {exp1.attrs['dt']:.3g} s, "
        f"{exp1.attrs['steps'] + exp2.attrs['steps']:,} steps per realization)"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path("reports/paper"))
    main(parser.parse_args().out)
