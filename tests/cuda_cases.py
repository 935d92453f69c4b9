"""The CUDA kernel against the CPU kernel, case by case, for tests/test_cuda.py.

Run as ``NUMBA_ENABLE_CUDASIM=1 python -m tests.cuda_cases`` (numba reads the flag when
it is imported, hence a process of its own): each case runs on both backends and it
prints a JSON object, for each case and every channel and metric the largest difference
between the two, the channel's largest magnitude and whether both have their NaN in the
same places; ``... cuda_cases study FOLDER`` does the same for a tiny study run on the
CPU, then resumed and run afresh with ``[run] backend = "cuda"`` (:func:`study`).
The simulator runs the GPU kernel as Python, one thread at a time, so the runs are a few
realizations and a few dozen steps.
"""

import contextlib
import json
import sys

import numpy as np

import tolstack as ts
from tests.test_stages import train_of
from tolstack.dynamics.kernel import cuda
from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.ensemble import integrate

GAPS = (0.0, 4e-6, 12e-6, 25e-6)  # m: none, below and above the reference drive's
DT = 1e-6  # s, the step from the random states


def with_friction(train, stages, smoothing=0.05):
    """``train`` with viscous and Coulomb friction on every rotation, the Coulomb one of
    each realization its own: the ``tanh`` law smoothed at a speed the start-up passes
    through, or with ``smoothing=None`` the law of the step."""
    rot = 2 * stages + 2
    coulomb = np.outer(1.0 + np.arange(len(GAPS)), np.linspace(1e-5, 4e-5, rot))
    coulomb[:, -1] = 5e-3  # N m, the load's
    return train.replace(
        viscous_friction=np.linspace(1e-5, 4e-5, rot),
        coulomb_friction=coulomb,
        friction_smoothing_speed=smoothing,
    )


def with_runout(train, stages):
    """``train`` with each gear's own eccentricity (2 to 6 µm) at its own phase and a
    20° working pressure angle per stage."""
    gears = 2 * stages
    return train.replace(
        eccentricity=np.linspace(2e-6, 6e-6, gears),
        runout_phase=np.linspace(0.3, 5.0, gears),
        pressure_angle=np.full(stages, np.radians(20.0)),
    )


def trains():
    """``(name, train, experiment, gap_position)`` of every case: N = 1, 2, 3; every
    mesh model, backlash model, motor mode and experiment class."""
    reference = with_friction(ts.reference_drive(), 2)
    pulse = ts.TorquePulse(
        torque=5.0, on=(0.0, 1e-5), off=(3e-5, 4e-5), duration=6e-5, output_dt=5e-6
    )
    startup = ts.SpeedStartup(omega=40.0, duration=6e-5, output_dt=5e-6, load_torque=0.01)
    torque = ts.Experiment(
        duration=6e-5,
        output_dt=5e-6,
        motor="torque",
        motor_torque_constant=0.02,
        motor_torque_steps=(ts.Step(0.0, 0.0, 2e-5, 2.0), ts.Step(3e-5, 0.0, 4e-5, -3.0)),
        load_torque_constant=0.01,
        load_torque_steps=(ts.Step(1e-5, 0.0, 5e-5, 0.5),),
    )
    return [
        ("N=1 rectangular dead_zone startup", with_friction(train_of(1), 1), startup, "drive"),
        (
            "N=1 fourier none torque",
            with_friction(train_of(1), 1).replace(
                mesh_stiffness_model="fourier", fourier_harmonics=6, backlash_model="none"
            ),
            torque,
            None,
        ),
        ("N=2 rectangular dead_zone pulse", reference, pulse, "centred"),
        (
            "N=2 fourier paper torque",
            reference.replace(
                mesh_stiffness_model="fourier", fourier_harmonics=5, backlash_model="paper"
            ),
            torque,
            None,
        ),
        (
            "N=2 constant dead_zone startup",
            reference.replace(mesh_stiffness_model="constant"),
            startup,
            "back",
        ),
        ("N=3 rectangular dead_zone torque", with_friction(train_of(3), 3), torque, "drive"),
        (
            "N=1 rectangular dead_zone startup runout step-law",
            with_runout(with_friction(train_of(1), 1, None), 1),
            startup,
            "drive",
        ),
        (
            "N=2 fourier none torque runout step-law",
            with_runout(with_friction(ts.reference_drive(), 2, None), 2).replace(
                mesh_stiffness_model="fourier", fourier_harmonics=5, backlash_model="none"
            ),
            torque,
            None,
        ),
        (
            "N=3 constant dead_zone pulse runout",
            with_runout(with_friction(train_of(3), 3), 3).replace(mesh_stiffness_model="constant"),
            pulse,
            "back",
        ),
        (
            "N=3 constant none pulse",
            with_friction(train_of(3), 3).replace(
                mesh_stiffness_model="constant", backlash_model="none"
            ),
            pulse,
            None,
        ),
    ]


def compared(a, b):
    """``{variable: [largest |a - b|, largest |a|, NaN in the same places]}``."""
    found = {}
    for name, left in a.items():
        x, y = np.asarray(left, float), np.asarray(b[name], float)
        same_nan = bool(np.array_equal(np.isnan(x), np.isnan(y)))
        both = ~np.isnan(x) & ~np.isnan(y)
        diff = float(np.max(np.abs(x[both] - y[both]), initial=0.0))
        found[name] = [diff, float(np.max(np.abs(x[both]), initial=0.0)), same_nan]
    return found


def simulated(name, train, experiment, position):
    stages = train.stages
    gaps = np.array([[g * (1 + 0.1 * s) for s in range(stages)] for g in GAPS])
    if train.eccentric:  # gaps the runout never closes (it swings them by 8.2 µm at most)
        gaps += 1e-5
    runs = [
        # under a progress bar on the GPU: its launches in groups (the study's are not)
        ts.simulate(train, experiment, gaps, position, progress=b == "cuda", backend=b)
        for b in ("cpu", "cuda")
    ]
    found = compared(*({v: ds[v].values for v in ds.data_vars} for ds in runs))
    return {name: found | {"steps": runs[0].attrs["steps"]}}


def random_states(stages, mesh, backlash, motor, eccentric, smoothing, seed):
    """Both kernels from random states (every component, velocities too) over a few
    steps, every output channel at every step, on the reference-like parameters of a
    train of ``stages`` stages with friction (the ``tanh`` law at ``smoothing``, or the
    law of the step for None) and, where ``eccentric``, runout; one realization
    diverges."""
    rng = np.random.default_rng(seed)
    n = len(GAPS)
    train = with_friction(train_of(stages), stages, smoothing)
    params = (with_runout(train, stages) if eccentric else train).parameters(n)
    P = L.parameters(stages)
    params[:, P.b : P.b + stages] = rng.uniform(0.0, 2e-6, (n, stages))
    x0 = np.empty((n, L.state_size(stages)))
    rot, dof = L.rotations(stages), L.degrees_of_freedom(stages)
    x0[:, :rot] = rng.normal(0.0, 2e-4, (n, rot))  # rad
    x0[:, rot:dof] = rng.normal(0.0, 1e-6, (n, dof - rot))  # m
    x0[:, dof : dof + rot] = rng.normal(0.0, 20.0, (n, rot))  # rad/s
    x0[: n // 2, dof : dof + rot] *= 1e-2  # some in the friction's tanh
    x0[:, dof + rot :] = rng.normal(0.0, 1e-3, (n, dof - rot))  # m/s
    x0[-1, 1] = 1.0  # a pinion a radian ahead: its mesh is beyond elastic at once
    codes = np.arange(L.channels(stages).size)
    steps = np.array([[0.0, 0.0, 2e-6, 1.0]])
    results = []
    for kernel in (integrate, cuda.integrate):
        out = np.empty((n, codes.size, 21))
        metrics = np.empty((n, L.metrics(stages).size))
        status = np.empty(n, np.int8)
        kernel(
            tuple(range(stages)),
            x0,
            params,
            mesh,
            4,
            backlash,
            motor,
            (1,) if eccentric else (),
            (),  # the GPU kernel does not locate the events
            0.01,
            steps,
            0.02,
            steps,
            DT,
            20,
            1,
            codes,
            out,
            metrics,
            status,
        )
        found = {f"channel {c}": out[:, c] for c in codes}
        found |= {f"metric {k}": metrics[:, k] for k in range(metrics.shape[1])}
        results.append(found | {"status": status})
    name = f"random states N={stages} mesh={mesh} backlash={backlash} motor={motor}"
    name += f" runout={eccentric} smoothing={smoothing}"
    return {name: compared(*results)}


STUDY = """
name = "tiny on the GPU"
[inputs.thickness.gear4]
distribution = "uniform"
[[experiments]]
name = "pulse"
type = "torque_pulse"
on = [0.0, 2e-5]
off = [6e-5, 8e-5]
duration = 1e-4
output_dt = 1e-5
gap_position = "drive"
[sampling]
method = "lhs"
n = 8
seed = 3
[run]
chunk = 3
{backend}
[outputs]
traces = ["theta5", "delta2"]
trace_realizations = 4
"""


def study(folder):
    """The tiny study on the CPU, resumed on the GPU after one of its chunks is lost,
    and run afresh on the GPU: ``{"resumed": ..., "fresh": ...}`` each the comparison
    of its results and kept traces with the CPU's, and what the runs recorded."""
    import shutil
    from pathlib import Path

    import pandas as pd
    import xarray as xr

    from tolstack.study.file.load import load_study
    from tolstack.study.runner import run_study

    folder = Path(folder)
    paths = {}
    for backend in ("cpu", "cuda"):
        paths[backend] = folder / f"{backend}.toml"
        paths[backend].write_text(STUDY.format(backend=f'backend = "{backend}"'))
    run_study(load_study(paths["cpu"]), folder / "cpu", progress=False)
    shutil.copytree(folder / "cpu", folder / "resumed")
    lost = sorted((folder / "resumed" / "chunks").rglob("*.parquet"))
    assert len(lost) == 3, lost  # 3, 3 and 2 realizations
    lost[0].unlink()
    found = {}
    for name in ("resumed", "fresh"):
        manifest = run_study(load_study(paths["cuda"]), folder / name, progress=False)
        pair = [pd.read_parquet(folder / run / "results.parquet") for run in ("cpu", name)]
        traces = [xr.open_dataset(folder / run / "traces_pulse.nc") for run in ("cpu", name)]
        columns = {c: [t[c].to_numpy() for t in pair] for c in pair[0].columns}
        columns |= {c: [t[c].to_numpy() for t in traces] for c in ("theta5", "delta2")}
        found[name] = {c: compared({"a": a}, {"a": b})["a"] for c, (a, b) in columns.items()}
        found[name]["runs"] = [[r["backend"], r["realizations_run"]] for r in manifest["runs"]]
    return found


def main():
    if sys.argv[1:2] == ["study"]:
        with contextlib.redirect_stdout(sys.stderr):  # the runs' summary lines
            found = study(sys.argv[2])
        json.dump(found, sys.stdout)
        return
    cases = {}
    for case in trains():
        cases |= simulated(*case)
    for seed, case in enumerate(
        [
            (1, L.MESH_RECTANGULAR, L.BACKLASH_DEAD_ZONE, L.MOTOR_TORQUE, False, 0.05),
            (2, L.MESH_FOURIER, L.BACKLASH_DEAD_ZONE, L.MOTOR_SPEED, False, 0.05),
            (2, L.MESH_CONSTANT, L.BACKLASH_NONE, L.MOTOR_FIXED, False, 0.05),
            (3, L.MESH_FOURIER, L.BACKLASH_NONE, L.MOTOR_TORQUE, False, 0.05),
            (3, L.MESH_RECTANGULAR, L.BACKLASH_DEAD_ZONE, L.MOTOR_FIXED, False, 0.05),
            (1, L.MESH_CONSTANT, L.BACKLASH_DEAD_ZONE, L.MOTOR_TORQUE, True, None),
            (2, L.MESH_RECTANGULAR, L.BACKLASH_DEAD_ZONE, L.MOTOR_TORQUE, True, None),
            (3, L.MESH_FOURIER, L.BACKLASH_NONE, L.MOTOR_TORQUE, True, 0.05),
        ]
    ):
        cases |= random_states(*case, seed)
    json.dump(cases, sys.stdout)


if __name__ == "__main__":
    main()
