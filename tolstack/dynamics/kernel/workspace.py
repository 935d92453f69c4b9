"""The workspace of a chunk of realizations: its lanes, its rows and their offsets, all
constants for a stage count fixed at compile time (the layout of
:mod:`tolstack.dynamics.kernel.ensemble`'s module docstring)."""

from collections import namedtuple

import numpy as np
from numba import njit

from tolstack.dynamics.kernel import layout as L

LANES = 16  # realizations side by side (the row stride of the workspace)
CACHE_LINE = 64  # bytes, the alignment of the workspace
OPTIONS = {"error_model": "numpy", "cache": True}
# edge rows a stage: each flank's overlap and its rate, the mesh phase and its rate, the
# mesh force and the deflection with their rates (for the peaks between step ends)
EDGES = 10

_parameters = njit(inline="always", **OPTIONS)(L.parameters)
_metrics = njit(inline="always", **OPTIONS)(L.metrics)
_channels = njit(inline="always", **OPTIONS)(L.channels)
_rotations = njit(inline="always", **OPTIONS)(L.rotations)
_dof = njit(inline="always", **OPTIONS)(L.degrees_of_freedom)
_state_size = njit(inline="always", **OPTIONS)(L.state_size)

Rows = namedtuple(
    "Rows",
    "state stage_input slope slope_sum aux p r metric prev stiff torque friction runout excite "
    "step clock start mode edge edge_start event fourier state_size",
)


@njit(inline="always", **OPTIONS)
def _rows(n):
    """Workspace rows (each ``LANES`` wide) of an ``n``-stage chunk:

    - ``state``; ``stage_input``, the state at which the current RK4 stage is evaluated;
      ``slope``, its dX/dt (the stage's k); ``slope_sum``, the weighted sum of the
      stages' slopes so far;
    - ``aux``, per stage the mesh deflection, force and contact of the stage (3n rows);
    - ``p``, the parameters; ``r``, the reciprocal inertias and masses; ``metric``, the
      running metrics; per stage the contact at the previous step (``prev``, to count
      the impacts and losses where the events are not located);
    - per stage its mesh stiffness (``stiff``, the constant and Fourier models); per
      shaft its torque; per rotation the smoothed sign ``tanh(w / w_s)`` of its speed
      (``friction``, the smoothed law only); per stage its runout terms ``w, dw, v, dv``
      (``runout``);
    - the load and motor torques of the stage (``excite``); each lane's step or piece of
      a step ``h`` [s] (``step``) and the time it starts at (``clock``) [s];
    - the events (:mod:`.events`): the state at the start of the step or piece
      (``start``, ``8n + 4`` rows); per stage its mode, the drive flank's and the back
      flank's contact flags, the double-contact flag and its mesh period's index
      (``mode``, 4n rows); per stage its edge functions and their rates at the end of
      the step and at its start (``edge``, ``edge_start``, ``EDGES n`` rows each); per lane the
      fraction of its step or piece at which it leaves its mode, which edge it crosses,
      the time left to the end of the step [s], the steps left in an event's wake
      and what its piece of a round of pieces is (``event``, 5 rows);
    - the Fourier coefficients ``a_s, b_s`` of each stage (``2 n n_harmonics`` rows
      from ``fourier``).

    ``state_size`` is the state's length, ``8n + 4``."""
    x = _state_size(n)
    state = 0
    stage_input = state + x
    slope = stage_input + x
    slope_sum = slope + x
    aux = slope_sum + x
    p = aux + 3 * n
    r = p + _parameters(n).size
    metric = r + _dof(n)  # reciprocals: 2n + 2 inertias, 2n masses
    prev = metric + _metrics(n).size
    stiff = prev + n
    torque = stiff + n
    friction = torque + n + 1
    runout = friction + _rotations(n)
    excite = runout + 4 * n
    step = excite + 2
    clock = step + 1
    start = clock + 1
    mode = start + x
    edge = mode + 4 * n
    edge_start = edge + EDGES * n
    event = edge_start + EDGES * n
    fourier = event + 5
    return Rows(
        state,
        stage_input,
        slope,
        slope_sum,
        aux,
        p,
        r,
        metric,
        prev,
        stiff,
        torque,
        friction,
        runout,
        excite,
        step,
        clock,
        start,
        mode,
        edge,
        edge_start,
        event,
        fourier,
        x,
    )


@njit(inline="always", **OPTIONS)
def _at(row, ln):
    return row * LANES + ln


@njit(inline="always", **OPTIONS)
def _cache_aligned_zeros(size):
    """``np.zeros(size)`` whose first element starts a cache line (``CACHE_LINE``
    bytes), so that each 8-lane zmm load or store of a workspace row touches one line.

    numba's allocator aligns only to 32 bytes, and which of the two halves of a line an
    array starts on depended on the allocator's state: started on the wrong half, every
    row access split across two lines and the same chunk ran 1.4-1.5x slower
    (docs/performance.md), from one run to the next."""
    buffer = np.zeros(size + CACHE_LINE // 8)
    first = (CACHE_LINE - buffer.ctypes.data % CACHE_LINE) % CACHE_LINE // 8
    return buffer[first : first + size]
