"""Run the dynamics of a train under an experiment for many backlash realizations.

The API side of the kernel: validates, builds the parameter rows and initial states,
derives the step from the stability limit, calls
:func:`tolstack.kernel.ensemble.integrate` and labels the result as an
``xarray.Dataset``.
"""

from __future__ import annotations

import functools
import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr
from numba import get_num_threads

from tolstack import validation as check
from tolstack.experiment import Experiment
from tolstack.kernel import layout as L
from tolstack.kernel.ensemble import LANES, integrate
from tolstack.kernel.layout import STATUS
from tolstack.progress import bar as progress_bar
from tolstack.progress import interactive
from tolstack.train import BACKLASH_MODELS, MESH_MODELS, DriveTrain


@functools.cache
def trace_channels(stages: int) -> dict[str, tuple[int, str, str]]:
    """The output channels of a train of ``stages`` stages: name -> (kernel code, unit,
    long name). Rotations ``theta0`` (motor) .. ``theta{2N+1}`` (load) and their speeds
    ``omega*``, gear centre motions ``y1..y2N``, ``ydot1..ydot2N``, then per stage the
    mesh deflection ``delta*``, force ``force*`` and contact ``contact*``."""
    C = L.channels(stages)
    body = ["motor", *(f"gear {i}" for i in range(1, 2 * stages + 1)), "load"]
    gears = range(1, 2 * stages + 1)
    line = "along the line of action"
    mesh = range(1, stages + 1)
    flanks = "+1 drive flank, 0 gap, -1 back flank"
    dte = "mesh deflection (dynamic transmission error)"
    return {
        **{f"theta{i}": (C.angle + i, "rad", f"{b} angle") for i, b in enumerate(body)},
        **{f"omega{i}": (C.speed + i, "rad/s", f"{b} speed") for i, b in enumerate(body)},
        **{f"y{i}": (C.y + i - 1, "m", f"gear {i} centre displacement {line}") for i in gears},
        **{f"ydot{i}": (C.ydot + i - 1, "m/s", f"gear {i} centre velocity {line}") for i in gears},
        **{f"delta{s}": (C.delta + s - 1, "m", f"stage {s} {dte}") for s in mesh},
        **{f"force{s}": (C.force + s - 1, "N", f"stage {s} mesh force") for s in mesh},
        **{f"contact{s}": (C.contact + s - 1, "1", f"stage {s} contact: {flanks}") for s in mesh},
    }


@functools.cache
def kernel_metrics(stages: int) -> dict[str, tuple[int, str, str]]:
    """The running metrics of a train of ``stages`` stages, per stage ``k``: name ->
    (kernel index, unit, long name)."""
    M = L.metrics(stages)
    kinds = (
        ("dte_peak", M.dte_peak, "m", "peak |stage {} mesh deflection|"),
        ("dte_rms", M.dte_rms, "m", "RMS stage {} mesh deflection"),
        ("contact_losses", M.losses, "1", "stage {} contact losses"),
        ("impacts", M.impacts, "1", "stage {} impacts (gap closed)"),
        ("force_peak", M.force_peak, "N", "peak |stage {} mesh force|"),
    )
    return {
        f"{name}{s + 1}": (first + s, unit, text.format(s + 1))
        for name, first, unit, text in kinds
        for s in range(stages)
    }


MAX_STEPS = 10**12  # steps a run at most; far beyond any that finishes
GROUP = 64  # realizations per kernel call under a progress bar (at least a chunk a thread)
WARN_BYTES = 1e9  # an output estimated above this is warned about before the run
GAP_POSITIONS = {"centred": 0.0, "drive": 1.0, "back": -1.0}
_MOTOR = {"fixed": L.MOTOR_FIXED, "speed": L.MOTOR_SPEED, "torque": L.MOTOR_TORQUE}


def simulate(
    train: DriveTrain,
    experiment: Experiment,
    half_gaps,
    gap_position=None,
    dt: float | str | None = None,
    channels=None,
    progress: bool | None = None,
) -> xr.Dataset:
    """Simulate ``experiment`` on ``train`` for every row of ``half_gaps``.

    Parameters
    ----------
    train : DriveTrain
        Fields may hold one row per realization (shape ``(n, k)``).
    experiment : Experiment
    half_gaps : array_like, shape (n, N)  [m]
        Line-of-action half-gaps ``b`` of stages 1..N (``Chain.half_gaps``), >= 0: the
        dead zone is ``|delta| <= b``, so the backlash along the line of action is ``2 b``.
    gap_position : {"centred", "drive", "back"} or array_like, shape (n, N) or (N,)
        Initial mesh deflection as a fraction of the half-gap, in [-1, 1]: +1 on the
        drive flank, -1 on the back flank. Default ``"centred"``; with the train's
        ``backlash_model="paper"`` the teeth start on the back flank, so that each
        pinion turns through its idle angle ``2 b / r_b`` before first contact
        (docs/model.md §2), and no other position may be given.
    dt : float or "auto", optional  [s]
        RK4 step; default ``train.stable_dt()``. Refused beyond the stability limit.
        It is shortened to divide ``output_dt`` (:func:`step_for`). ``"auto"``: the
        largest step below 0.9 x the limit at which the response measures and metrics
        agree with a run at half the step on a few realizations spanning the gaps
        (:func:`tolstack.stepcheck.auto_step`); the check is the result's
        ``step_check`` attribute (JSON).
    channels : sequence of str, optional
        Traces to keep (names of :func:`trace_channels` of the train's N); default
        all; ``()`` keeps none.
    progress : bool, optional
        Show a tqdm bar of the realizations done; None (default): on where stderr is a
        terminal or in a notebook. The realizations then run in groups of
        :data:`GROUP`, one kernel call each: the same numbers, bit for bit.

    An output estimated above :data:`WARN_BYTES` (1 GB) is warned about before the run
    (:func:`output_bytes`); keep fewer ``channels`` or a longer ``output_dt``.

    Returns
    -------
    xarray.Dataset
        Traces on ``(realization, time)``; metrics, ``status`` (0 ok, 1 non-finite,
        2 diverged) and the half-gaps on ``realization`` alone, so that
        ``ds.drop_dims("time").to_dataframe()`` is one row a realization. Attributes:
        the step ``dt`` [s], ``steps``, ``output_every``, ``motor``, the train's
        ``stages`` and its models.
    """
    gaps = checked_gaps(train, experiment, half_gaps)
    n, stages = gaps.shape
    position = _gap_position(gap_position, train.backlash_model, n, stages)
    known = trace_channels(stages)
    if isinstance(channels, str):
        raise ValueError(
            f"`channels` = {channels!r}: must be a list of channel names, e.g. [{channels!r}]."
        )
    names = list(known) if channels is None else list(channels)
    for name in names:
        check.one_of("channels", name, tuple(known))

    step_check = None
    if isinstance(dt, str):
        from tolstack.stepcheck import auto_step, failure

        if dt != "auto":
            raise ValueError(f"`dt` = {dt!r}: must be a step in seconds or 'auto'.")
        step_check = auto_step(train, experiment, gaps, gap_position)
        dt = step_check.dt
        if not step_check.passed:
            warnings.warn(failure(type(experiment).__name__, step_check.as_dict()), stacklevel=2)
    step = step_for(train, experiment, dt)
    every = round(experiment.output_dt / step)
    params = train.parameters(n)
    b = L.parameters(stages).b
    params[:, b : b + stages] = gaps
    run = KernelRun(
        stages=stages,
        x0=_initial_state(stages, params, position, experiment),
        params=params,
        switches=(
            MESH_MODELS[train.mesh_stiffness_model],
            train.fourier_harmonics,
            BACKLASH_MODELS[train.backlash_model],
            _MOTOR[experiment.motor],
        ),
        excitation=(
            experiment.motor_torque_constant,
            _steps(experiment.motor_torque_steps),
            experiment.load_torque_constant,
            _steps(experiment.load_torque_steps),
        ),
        dt=step,
        n_steps=experiment.output_points * every,
        every=every,
        channels=names,
    )
    size = output_bytes(n, len(names), experiment.output_points + 1, stages)
    if size > WARN_BYTES:
        warnings.warn(
            f"simulate: the result will hold about {size / 1e9:.1f} GB "
            f"({n} realizations x {len(names)} channels x {experiment.output_points + 1} "
            "points); keep fewer `channels` or a longer `output_dt`.",
            stacklevel=2,
        )
    run.integrate(interactive() if progress is None else bool(progress))
    ds = run.dataset(gaps, experiment, train)
    if step_check is not None:
        ds.attrs["step_check"] = json.dumps(step_check.as_dict())
    return ds


def output_bytes(realizations: int, channels: int, points: int, stages: int) -> int:
    """Bytes of a :func:`simulate` result on a train of ``stages`` stages: float64
    traces plus the per-realization metrics, status and half-gaps."""
    return 8 * realizations * (channels * points + L.metrics(stages).size + 1 + stages)


@dataclass
class KernelRun:
    """The flat inputs of one kernel call and, after :meth:`integrate`, its outputs."""

    stages: int
    x0: np.ndarray
    params: np.ndarray
    switches: tuple
    excitation: tuple
    dt: float
    n_steps: int
    every: int
    channels: list
    out: np.ndarray = field(init=False)
    metrics: np.ndarray = field(init=False)
    status: np.ndarray = field(init=False)

    def integrate(self, progress: bool = False) -> None:
        """Run :func:`tolstack.kernel.ensemble.integrate`; with ``progress``, in groups
        of :data:`GROUP` realizations under a tqdm bar (each realization independent of
        the others, so the numbers are the same)."""
        n = self.x0.shape[0]
        self.out = np.empty((n, len(self.channels), self.n_steps // self.every + 1))
        self.metrics = np.empty((n, L.metrics(self.stages).size))
        self.status = np.empty(n, dtype=np.int8)
        mesh, harmonics, backlash, motor = self.switches
        known = trace_channels(self.stages)
        codes = np.array([known[c][0] for c in self.channels], np.int64)
        step = max(GROUP, LANES * get_num_threads()) if progress else n
        bar = progress_bar(n, "simulate", progress, unit="realization")
        for lo in range(0, n, step):
            part = slice(lo, min(lo + step, n))
            integrate(
                tuple(range(self.stages)),
                self.x0[part],
                self.params[part],
                mesh,
                harmonics,
                backlash,
                motor,
                *self.excitation,
                self.dt,
                self.n_steps,
                self.every,
                codes,
                self.out[part],
                self.metrics[part],
                self.status[part],
            )
            bar.update(part.stop - part.start)
        bar.close()

    def dataset(self, gaps, experiment, train) -> xr.Dataset:
        """The labelled result (see :func:`simulate`)."""
        return _dataset(
            self.channels,
            self.out,
            self.metrics,
            self.status,
            gaps,
            self.dt,
            self.every,
            experiment,
            train,
        )


def checked_gaps(train, experiment, half_gaps) -> np.ndarray:
    """``half_gaps`` [m] as a float array of shape (n, stages) once ``train`` is a
    :class:`DriveTrain` (with n rows, if it has per-realization rows), ``experiment``
    an :class:`Experiment` and every gap >= 0."""
    check.instance("train", train, DriveTrain)
    check.instance("experiment", experiment, Experiment)
    stages = train.stages
    gaps = check.numbers("half_gaps", half_gaps)
    if gaps.ndim != 2 or gaps.shape[1] != stages or gaps.shape[0] < 1:
        raise ValueError(
            f"`half_gaps` = array of shape {gaps.shape}: must have shape (n, {stages}), "
            f"one column per stage of the {stages}-stage train."
        )
    n = gaps.shape[0]
    gaps = check.array("half_gaps", gaps, (n, stages), "non_negative")
    rows = train.realizations
    if rows is not None and rows != n:
        raise ValueError(f"`train` has {rows} per-realization rows but `half_gaps` has {n}.")
    return gaps


def _gap_position(value, backlash_model, n, stages):
    if backlash_model == "paper":
        if value not in (None, "back"):
            raise ValueError(
                f"`gap_position` = {value!r}: must be 'back' (or left out) with "
                "backlash_model 'paper', whose teeth start on the back flank."
            )
        value = "back"
    if value is None:
        value = "centred"
    if isinstance(value, str):
        check.one_of("gap_position", value, tuple(GAP_POSITIONS))
        value = GAP_POSITIONS[value]
    a = check.array("gap_position", value, (n, stages))
    outside = np.abs(a) > 1.0
    if outside.any():
        bad = float(a[np.unravel_index(np.argmax(outside), a.shape)])
        raise ValueError(f"`gap_position` = {bad!r}: every element must lie in [-1, 1].")
    return a


def step_for(train: DriveTrain, experiment: Experiment, dt: float | None = None) -> float:
    """The RK4 step [s] that :func:`simulate` runs ``experiment`` with: ``dt`` (default
    ``train.stable_dt()``), refused beyond the stability limit, then shortened to the
    next step that divides ``experiment.output_dt``."""
    limit, stable = train.step_limits(experiment.motor_boundary)
    if dt is None:
        dt = stable
    else:
        dt = check.positive("dt", dt)
        smallest = experiment.duration / MAX_STEPS
        if dt < smallest:
            raise ValueError(
                f"`dt` = {dt!r}: must be >= {smallest:.3g} s, the duration / {MAX_STEPS:.0e} "
                "(at most that many steps a run)."
            )
        if dt > limit:
            raise ValueError(
                f"`dt` = {dt!r}: must be <= the RK4 stability limit {limit:.4g} s "
                "(train.stability_limit(): the exact limit for the engaged train's eigenvalues)."
            )
    return experiment.output_dt / math.ceil(experiment.output_dt / dt * (1 - 1e-12))


def _steps(steps) -> np.ndarray:
    return np.array([[s.t0, s.h0, s.t1, s.h1] for s in steps], dtype=float).reshape(-1, 4)


def _initial_state(stages, params, position, experiment):
    """States at rest with each mesh deflected by ``position * b``: gear 1 at 0, the
    shafts between stages and the output coupling untwisted."""
    P = L.parameters(stages)
    x0 = np.zeros((params.shape[0], L.state_size(stages)))
    for s in range(stages):
        pinion, rb_p, rb_w = 2 * s + 1, params[:, P.rb + 2 * s], params[:, P.rb + 2 * s + 1]
        d = position[:, s] * params[:, P.b + s]
        x0[:, pinion + 1] = (rb_p * x0[:, pinion] - d) / rb_w
        x0[:, pinion + 2] = x0[:, pinion + 1]
    if experiment.motor == "speed":
        x0[:, L.degrees_of_freedom(stages)] = experiment.motor_speed
    return x0


def _dataset(names, out, metrics, status, gaps, dt, every, experiment, train):
    n, _, n_t = out.shape
    coords = {
        "realization": np.arange(n),
        "time": ("time", np.arange(n_t) * experiment.output_dt, {"units": "s"}),
    }
    data = {}
    for j, name in enumerate(names):
        _, units, long_name = trace_channels(train.stages)[name]
        data[name] = (
            ("realization", "time"),
            out[:, j, :],
            {"units": units, "long_name": long_name},
        )
    for name, (k, units, long_name) in kernel_metrics(train.stages).items():
        data[name] = ("realization", metrics[:, k], {"units": units, "long_name": long_name})
    data["status"] = (
        "realization",
        status,
        {
            "flag_values": list(range(len(STATUS))),
            "flag_meanings": " ".join(s.replace("-", "_") for s in STATUS),
        },
    )
    for s in range(train.stages):
        attrs = {"units": "m", "long_name": f"stage {s + 1} half-gap"}
        data[f"half_gap{s + 1}"] = ("realization", gaps[:, s], attrs)
    attrs = {
        "dt": dt,
        "dt_units": "s",
        "steps": experiment.output_points * every,
        "output_every": every,
        "motor": experiment.motor,
        "stages": train.stages,
        "mesh_stiffness_model": train.mesh_stiffness_model,
        "backlash_model": train.backlash_model,
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)
