"""One validated call of the kernel for many backlash realizations.

The API side of the kernel: checks the half-gaps and the step, builds the parameter
rows and initial states, derives the step from the stability limit, calls
:func:`tolstack.dynamics.kernel.ensemble.integrate` and labels the result as an
``xarray.Dataset``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numba
import numpy as np
import xarray as xr
from numba import get_num_threads

from tolstack import plausible, size
from tolstack import validation as check
from tolstack.dynamics.channels import kernel_metrics, trace_channels
from tolstack.dynamics.experiment import Experiment
from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.ensemble import LANES, integrate
from tolstack.dynamics.kernel.layout import STATUS
from tolstack.dynamics.train import BACKLASH_MODELS, MESH_MODELS, DriveTrain
from tolstack.progress import bar as progress_bar

MAX_STEPS = 10**12  # steps a run at most; far beyond any that finishes
GROUP = 64  # realizations per kernel call under a progress bar (at least a chunk a thread)
WARN_BYTES = 1e9  # an output estimated above this is warned about before the run
JAM_ROUNDING = 1e-12  # m: a half-gap's least over the runout's cycle down to -1 pm is 0
GAP_POSITIONS = {"centred": 0.0, "drive": 1.0, "back": -1.0}
MOTOR_CODES = {"fixed": L.MOTOR_FIXED, "speed": L.MOTOR_SPEED, "torque": L.MOTOR_TORQUE}
BACKENDS = ("cpu", "cuda")
CUDA_GROUP = 2**16  # realizations per GPU launch under a progress bar


def cuda_problem() -> str | None:
    """Why ``backend="cuda"`` cannot run here, or None: numba-cuda (the ``cuda`` extra)
    must be installed and numba must find a CUDA GPU, or its simulator
    (``NUMBA_ENABLE_CUDASIM=1``, read when numba is imported)."""
    try:
        import numba_cuda  # noqa: F401 - numba's own numba.cuda is deprecated
    except ImportError:
        return 'needs numba-cuda, which is not installed: pip install -e ".[cuda]"'
    from numba import cuda

    if not cuda.is_available():
        return (
            "needs a CUDA GPU and its driver, and numba finds none (numba.cuda.is_available() "
            "is False); NUMBA_ENABLE_CUDASIM=1 runs numba's CPU simulator of one instead"
        )
    return None


def check_backend(name: str, backend) -> str:
    """``backend`` once it is one of :data:`BACKENDS` and, for "cuda", can run here
    (:func:`cuda_problem`); ``name`` is the field the messages name."""
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"`{name}` = {backend!r}: must be one of {', '.join(BACKENDS)}.")
    problem = cuda_problem() if backend == "cuda" else None
    if problem:
        raise ValueError(f"`{name}` = {backend!r}: {problem}.")
    return backend


def check_events(name: str, located, backend: str) -> bool:
    """``located`` (whether to locate the mesh events, :func:`run`) once it is a bool
    that ``backend`` can run; ``name`` is the field the messages name."""
    check.instance(name, located, bool)
    if located and backend == "cuda":
        raise ValueError(
            f"`{name}` = True: the CUDA backend does not locate the mesh events; run it on "
            'the CPU (backend "cpu").'
        )
    return located


def output_bytes(realizations: int, channels: int, points: int, stages: int) -> int:
    """Bytes of a :func:`simulate` result on a train of ``stages`` stages: float64
    traces and their time coordinate plus the per-realization metrics, status and
    half-gaps."""
    per_realization = channels * points + L.metrics(stages).size + 1 + stages
    return 8 * (realizations * per_realization + points)


def guard_run(n, names, experiment, stages, dt_given, step, allow_large) -> None:
    """Refuse a run beyond this machine (:func:`tolstack.size.guard`) before anything is
    allocated: its result's memory (and the kernel's parameter rows and states), and its
    realization-steps, blamed on ``dt`` where it was given."""
    points = experiment.output_points + 1
    need = output_bytes(n, len(names), points, stages) + 8 * n * (
        L.parameters(stages).size + 2 * L.state_size(stages)
    )
    steps = n * experiment.output_points * round(experiment.output_dt / step)
    size.guard(
        "experiment.output_dt",
        experiment.output_dt,
        need,
        allow_large=allow_large,
        fix=f"{n} realizations x {len(names)} channels x {points} points: keep fewer "
        "channels or realizations, or a longer output_dt",
    )
    field, value = ("dt", dt_given) if dt_given is not None else ("experiment.duration", None)
    size.guard(
        field,
        experiment.duration if value is None else value,
        0,
        steps,
        allow_large,
        fix=f"{n} realizations x {steps // n} RK4 steps of {step:.3g} s: fewer realizations, a "
        "shorter duration or a longer step",
    )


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
    backend: str = "cpu"
    out: np.ndarray = field(init=False)
    metrics: np.ndarray = field(init=False)
    status: np.ndarray = field(init=False)

    def integrate(self, progress: bool = False) -> None:
        """Run :func:`tolstack.dynamics.kernel.ensemble.integrate` (``backend`` "cuda":
        :func:`tolstack.dynamics.kernel.cuda.integrate`); with ``progress``, in groups of
        :data:`GROUP` realizations (:data:`CUDA_GROUP` on the GPU) under a tqdm bar (each
        realization independent of the others, so the numbers are the same)."""
        n = self.x0.shape[0]
        self.out = np.empty((n, len(self.channels), self.n_steps // self.every + 1))
        self.metrics = np.empty((n, L.metrics(self.stages).size))
        self.status = np.empty(n, dtype=np.int8)
        known = trace_channels(self.stages)
        codes = np.array([known[c][0] for c in self.channels], np.int64)
        kernel = integrate
        step = max(GROUP, LANES * get_num_threads())
        if self.backend == "cuda":
            from tolstack.dynamics.kernel import cuda

            kernel, step = cuda.integrate, CUDA_GROUP
        step = step if progress else n
        bar = progress_bar(n, "simulate", progress, unit="realization")
        for lo in range(0, n, step):
            part = slice(lo, min(lo + step, n))
            kernel(
                tuple(range(self.stages)),
                self.x0[part],
                self.params[part],
                *self.switches,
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
        return labelled_dataset(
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
    gaps = plausible.values(
        "half_gaps", "half-gap", check.array("half_gaps", gaps, (n, stages), "non_negative")
    )
    rows = train.realizations
    if rows is not None and rows != n:
        raise ValueError(f"`train` has {rows} per-realization rows but `half_gaps` has {n}.")
    return gaps


def gap_position_array(value, backlash_model, n, stages):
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


def torque_steps(steps) -> np.ndarray:
    return np.array([[s.t0, s.h0, s.t1, s.h1] for s in steps], dtype=float).reshape(-1, 4)


def initial_state(stages, params, position, experiment, offset=None):
    """States at rest with each mesh deflected by ``position * b`` (less ``offset`` [m],
    shape (n, N): with runout, its transmission error at t = 0): gear 1 at 0, the shafts
    between stages and the output coupling untwisted."""
    P = L.parameters(stages)
    x0 = np.zeros((params.shape[0], L.state_size(stages)))
    for s in range(stages):
        pinion, rb_p, rb_w = 2 * s + 1, params[:, P.rb + 2 * s], params[:, P.rb + 2 * s + 1]
        d = position[:, s] * params[:, P.b + s] - (0.0 if offset is None else offset[:, s])
        x0[:, pinion + 1] = (rb_p * x0[:, pinion] - d) / rb_w
        x0[:, pinion + 2] = x0[:, pinion + 1]
    if experiment.motor == "speed":
        x0[:, L.degrees_of_freedom(stages)] = experiment.motor_speed
    return x0


def labelled_dataset(names, out, metrics, status, gaps, dt, every, experiment, train):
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


def run(
    train: DriveTrain,
    experiment: Experiment,
    gaps: np.ndarray,
    position: np.ndarray,
    dt: float | None,
    names: list,
    progress: bool,
    allow_large: bool = False,
    backend: str = "cpu",
    locate_events: bool = False,
) -> xr.Dataset:
    """The run of :func:`tolstack.dynamics.simulate.simulate` once its arguments are
    checked: ``gaps`` [m] and ``position`` of shape (n, N) (:func:`checked_gaps`,
    :func:`gap_position_array`), the step ``dt`` [s] (None: the train's
    ``stable_dt``; :func:`step_for`), the channels ``names``, whether to show a bar,
    whether to run one beyond :func:`guard_run`'s limits, the ``backend``
    (:func:`check_backend`) and whether the kernel locates the mesh events inside the
    step (``located`` of :func:`tolstack.dynamics.kernel.ensemble.integrate`)."""
    n, stages = gaps.shape
    step = step_for(train, experiment, dt)
    guard_run(n, names, experiment, stages, dt, step, allow_large)
    every = round(experiment.output_dt / step)
    params = train.parameters(n)
    P = L.parameters(stages)
    params[:, P.b : P.b + stages] = gaps
    widen, offset = runout_at_start(train, n) if train.eccentric else (None, None)
    x0 = initial_state(stages, params, position, experiment, offset)
    if train.eccentric:  # the gaps given hold at t = 0; the kernel's at the cycle's mean
        params[:, P.widen : P.size] = train.runout_rows(n, x0[:, 1 : 2 * stages + 1])
        params[:, P.b : P.b + stages] = mean_gaps(train, gaps, widen)
    kernel = KernelRun(
        stages=stages,
        x0=x0,
        params=params,
        switches=(
            MESH_MODELS[train.mesh_stiffness_model],
            train.fourier_harmonics,
            BACKLASH_MODELS[train.backlash_model],
            MOTOR_CODES[experiment.motor],
            (1,) if train.eccentric else (),
            (1,) if locate_events else (),
        ),
        excitation=(
            experiment.motor_torque_constant,
            torque_steps(experiment.motor_torque_steps),
            experiment.load_torque_constant,
            torque_steps(experiment.load_torque_steps),
        ),
        dt=step,
        n_steps=experiment.output_points * every,
        every=every,
        channels=names,
        backend=backend,
    )
    size = output_bytes(n, len(names), experiment.output_points + 1, stages)
    if size > WARN_BYTES:
        warnings.warn(
            f"simulate: the result will hold about {size / 1e9:.1f} GB "
            f"({n} realizations x {len(names)} channels x {experiment.output_points + 1} "
            "points); keep fewer `channels` or a longer `output_dt`.",
            stacklevel=3,  # the caller of simulate
        )
    kernel.integrate(progress)
    return kernel.dataset(gaps, experiment, train)


def runout_at_start(train: DriveTrain, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each stage's runout terms at t = 0 [m], shape (n, N) each: the half-gap's change
    ``w = sin(alpha_w) (e_p cos psi_p + e_w cos psi_w)`` and the transmission error
    ``v = cos(alpha_w) (e_w sin psi_w - e_p sin psi_p)`` at the ``runout_phase``
    (docs/model.md §2)."""
    e, psi, alpha = train.runout_geometry(n)
    along = e[:, 0::2] * np.cos(psi[:, 0::2]) + e[:, 1::2] * np.cos(psi[:, 1::2])
    across = e[:, 1::2] * np.sin(psi[:, 1::2]) - e[:, 0::2] * np.sin(psi[:, 0::2])
    return np.sin(alpha) * along, np.cos(alpha) * across


def mean_gaps(train: DriveTrain, gaps: np.ndarray, widen: np.ndarray) -> np.ndarray:
    """The half-gaps [m] at the runout's cycle average, shape (n, N), of ``gaps`` that
    hold at t = 0, where the runout widens them by ``widen``; a dead zone that closes
    somewhere in the cycle (``mean - sin(alpha_w) (e_p + e_w)`` below -1 pm) is
    refused: a jammed mesh has no gap to simulate (docs/model.md §9)."""
    mean = gaps - widen
    if train.backlash_model == "none":
        return mean
    e, _, alpha = train.runout_geometry(gaps.shape[0])
    least = mean - np.sin(alpha) * (e[:, 0::2] + e[:, 1::2])
    if np.any(least < -JAM_ROUNDING):
        r, s = np.unravel_index(np.argmin(least), least.shape)
        raise ValueError(
            f"`half_gaps`: realization {r}, stage {s + 1}: with the runout its half-gap "
            f"{gaps[r, s]:.4g} m at t = 0 closes to {least[r, s]:.4g} m in the cycle; it must "
            "stay >= 0 (a jammed drive has no gap to simulate; Chain.sample's `jammed`)."
        )
    return mean


def prepare(stages: int, located: bool = False) -> bool:
    """Load the kernel for trains of ``stages`` stages, its events ``located`` or not
    (:func:`run`), from numba's cache, or compile it there (a minute or so, once per
    version of the kernel's sources); return whether it compiled. A call on no
    realizations, so nothing is computed."""
    before = sum(integrate.stats.cache_misses.values())
    integrate(*_no_realizations(stages, located))
    return sum(integrate.stats.cache_misses.values()) > before


def is_cached(stages: int, located: bool = False) -> bool | None:
    """Whether numba's cache holds the kernel of :func:`prepare` on this CPU, so that
    it loads it instead of compiling; None where numba's cache cannot be asked (its
    index is numba's own, read through its private API)."""
    sig = tuple(numba.typeof(a) for a in _no_realizations(stages, located))
    if sig in integrate.signatures:
        return True
    try:
        key = integrate._cache._index_key(sig, integrate.targetctx.codegen())
        return key in integrate._cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - numba's internals moved: the answer is unknown
        return None


def _no_realizations(stages: int, located: bool) -> tuple:
    """The kernel's arguments for a call on no realizations of ``stages`` stages, its
    events ``located`` or not, of the types :func:`run` gives it."""
    return (
        tuple(range(stages)),
        np.zeros((0, L.state_size(stages))),
        np.zeros((0, L.parameters(stages).size)),
        L.MESH_RECTANGULAR,
        1,
        L.BACKLASH_DEAD_ZONE,
        L.MOTOR_FIXED,
        (),
        (1,) if located else (),
        0.0,
        np.zeros((0, 4)),
        0.0,
        np.zeros((0, 4)),
        1e-6,
        1,
        1,
        np.zeros(0, np.int64),
        np.zeros((0, 0, 2)),
        np.zeros((0, L.metrics(stages).size)),
        np.zeros(0, np.int8),
    )
