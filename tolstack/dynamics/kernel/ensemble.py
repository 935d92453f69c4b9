"""Fixed-step RK4 of the (4n + 2)-DOF n-stage train over an ensemble of realizations.

The right-hand side is :func:`.equations.rhs`. With the events located (``located``
of :func:`integrate`), each mesh's force law is held in a mode for a whole step, and
where a lane leaves its mode inside a step, that step is done again in pieces split at
the located event (:mod:`.events`, :func:`_pieces`); without, each RK stage takes the
law its own state is in, and a switch inside a step costs RK4 its order.

The stage count is part of the kernel's type: every function takes ``stages``, a tuple
of ``n`` ints whose length numba knows at compile time, so that each ``n`` compiles
(and caches) a kernel of its own in which every workspace offset is a constant.

Layout: realizations run in chunks of ``LANES`` side by side, one chunk per ``prange``
iteration for the whole time loop. A chunk lives in one flat workspace ``W``, starting
on a cache line, in which every state, stage, parameter and metric is a row of ``LANES``
values at an offset fixed at compile time (``W[row * LANES + lane]``). The innermost
loops run over lanes, and because every access is to one array at constant distances,
LLVM proves them independent and vectorises them without run-time alias checks. Every
lane sees the same floating-point operations whatever its position in the chunk or the
thread that runs it: results are bit-identical for any thread count or order of
realizations.

Everything a step runs is inlined into the chunk's time loop (``inline="always"``), the
right-hand side at its one call site there and one in :func:`_piece`: a numba call that
takes the workspace array increments and decrements its reference count, two atomic
operations, and such calls once per RK stage had cost half the kernel's speed
(docs/performance.md).
"""

import math

import numpy as np
from numba import njit, prange

from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.equations import _runout, rhs
from tolstack.dynamics.kernel.events import NONE, detect, edges, initial_modes, switch
from tolstack.dynamics.kernel.excitation import step_sum
from tolstack.dynamics.kernel.mesh import fourier_coefficients
from tolstack.dynamics.kernel.record import accumulate, output, peaks, refine
from tolstack.dynamics.kernel.workspace import (
    EDGES,
    LANES,
    OPTIONS,
    _at,
    _cache_aligned_zeros,
    _metrics,
    _parameters,
    _rotations,
    _rows,
)

MAX_PIECES = 16  # rounds of pieces a step is split into, at most (docs/model.md §2, "Events")
SUBSTEPS = 4  # pieces a step at least, in a flank event's wake (WAKE in .events)
TO_EVENT, TRY, IDLE = 0.0, 1.0, 2.0  # what a lane's piece of a round is

# The classical RK4 tableau as data: the nodes c_1..c_4; its only non-zero a_ij are
# a_21, a_32, a_43, equal to c_2..c_4, so that stage s + 1 is evaluated at
# STATE + RK4_C[s + 1] dt k_s and t + RK4_C[s + 1] dt.
RK4_C = (0.0, 0.5, 0.5, 1.0)
RK4_B = (1.0, 2.0, 2.0, 1.0)  # the weights b_1..b_4 times 6


@njit(**OPTIONS)
def _workspace(stages, x0, params, lo, n_harmonics):
    """The workspace of the chunk of realizations from ``lo``: state, parameters,
    reciprocals and Fourier coefficients; lanes past the last realization repeat it,
    so that every loop runs over all ``LANES`` lanes (a trip count fixed at compile
    time, which LLVM unrolls and vectorises)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    n = x0.shape[0]
    W = _cache_aligned_zeros((X.fourier + 2 * ns * n_harmonics) * LANES)
    for ln in range(LANES):
        r = min(lo + ln, n - 1)
        for s in range(X.state_size):
            W[_at(X.state + s, ln)] = x0[r, s]
        for i in range(P.size):
            W[_at(X.p + i, ln)] = params[r, i]
        for i in range(_rotations(ns)):
            W[_at(X.r + i, ln)] = 1.0 / params[r, P.j + i]
        for i in range(2 * ns):
            W[_at(X.r + _rotations(ns) + i, ln)] = 1.0 / params[r, P.m + i]
        for s in range(ns):
            a, b = fourier_coefficients(
                params[r, P.ks + s], params[r, P.kd + s], params[r, P.share + s], n_harmonics
            )
            for m in range(n_harmonics):
                W[_at(X.fourier + (2 * s) * n_harmonics + m, ln)] = a[m]
                W[_at(X.fourier + (2 * s + 1) * n_harmonics + m, ln)] = b[m]
    return W


@njit(inline="always", **OPTIONS)
def _stage(stages, W, node, weight, first, dt):
    """After a stage: ``slope_sum += weight * slope`` (``slope_sum = slope`` for the
    first stage, whose weight is 1) and the next stage input ``stage_input = state +
    node h slope``, the step ``h`` every lane's ``dt`` [s], or where ``dt`` is 0 each
    lane's own (row ``step``; a piece). The main step's loop is one flat loop over every
    row and lane: nested, with the row's steps, the kernel took 1.3x as long."""
    X = _rows(len(stages))
    if dt > 0.0:
        for j in range(X.state_size * LANES):
            _stage_at(W, X, j, node * dt, weight, first)
        return
    for i in range(X.state_size):
        for ln in range(LANES):
            _stage_at(W, X, _at(i, ln), node * W[_at(X.step, ln)], weight, first)


@njit(inline="always", **OPTIONS)
def _stage_at(W, X, j, h, weight, first):
    """:func:`_stage` of element ``j`` of the state, with step ``node h`` as ``h``."""
    k = W[X.slope * LANES + j]
    W[X.slope_sum * LANES + j] = k if first else W[X.slope_sum * LANES + j] + weight * k
    W[X.stage_input * LANES + j] = W[X.state * LANES + j] + h * k


@njit(inline="always", **OPTIONS)
def _advance(stages, W, dt, keep):
    """``state += h/6 (slope_sum + b_4 k_4)`` with the step ``h`` of :func:`_stage`,
    components below ``L.TINY`` flushed to zero, and ``stage_input = state`` for the
    next step; a main step (``dt`` > 0) that may be done again in pieces (``keep``,
    :func:`_pieces`) keeps the state it starts from in rows ``start``.

    Such components are physically zero. A decaying one (a gear in the gap coming to
    rest) would otherwise sink into subnormal numbers, on which x86 arithmetic is a
    hundred times slower: on the default study, flushed only at output points, the gear
    centres, their speeds and the first pinion's angle and speed sank from above 1e-200
    to subnormal within the 77 steps between two of them. Flushed every step, none
    appears (1.13-1.15x on the default study's experiments, as fast as the CPU's
    flush-to-zero mode; docs/performance.md). NaN is kept (``abs(NaN) < TINY`` is
    false) for the output step's check."""
    X = _rows(len(stages))
    if dt > 0.0:
        for j in range(X.state_size * LANES):
            if keep:
                W[X.start * LANES + j] = W[X.state * LANES + j]
            _advance_at(W, X, j, dt / 6.0)
        return
    for i in range(X.state_size):
        for ln in range(LANES):
            _advance_at(W, X, _at(i, ln), W[_at(X.step, ln)] / 6.0)


@njit(inline="always", **OPTIONS)
def _advance_at(W, X, j, sixth):
    """:func:`_advance` of element ``j`` of the state, ``sixth`` its ``h / 6``."""
    x = W[X.state * LANES + j] + sixth * (
        W[X.slope_sum * LANES + j] + RK4_B[3] * W[X.slope * LANES + j]
    )
    x = 0.0 if abs(x) < L.TINY else x
    W[X.state * LANES + j] = x
    W[X.stage_input * LANES + j] = x


@njit(inline="always", **OPTIONS)
def _excite(stages, W, node, load_const, load_steps, motor_const, motor_steps):
    """Each lane's load and motor torques [N m] at ``clock + node h`` into rows
    ``excite`` (``step_sum`` of the Adams STEP terms)."""
    X = _rows(len(stages))
    for ln in range(LANES):
        t = W[_at(X.clock, ln)] + node * W[_at(X.step, ln)]
        W[_at(X.excite, ln)] = step_sum(t, load_const, load_steps)
        W[_at(X.excite + 1, ln)] = step_sum(t, motor_const, motor_steps)


@njit(inline="always", **OPTIONS)
def _save_start(stages, W, ln):
    """Lane ``ln``'s state and edges as the start of its next piece."""
    ns = len(stages)
    X = _rows(ns)
    for i in range(X.state_size):
        W[_at(X.start + i, ln)] = W[_at(X.state + i, ln)]
    for i in range(EDGES * ns):
        W[_at(X.edge_start + i, ln)] = W[_at(X.edge + i, ln)]


@njit(inline="always", **OPTIONS)
def _piece(
    stages,
    W,
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
    eccentric,
    coulomb,
    smoothed,
    inverse_step,
    load_const,
    load_steps,
    motor_const,
    motor_steps,
):
    """One RK4 step of each lane's own length ``h`` (row ``step``, 0: it stands still)
    from its time ``clock`` in its mode, then the right-hand side and the edges at its
    end: a piece of a step split at an event (:func:`_pieces`). The peaks take the mesh
    state at both ends, so that a force that jumps at an event counts on both sides.
    Returns :func:`.events.edges`' pair: whether a lane may have left its mode in it,
    and whether a peak may lie inside it."""
    X = _rows(len(stages))
    dead_zone = backlash_model == L.BACKLASH_DEAD_ZONE
    rectangular = mesh_model == L.MESH_RECTANGULAR
    for s in range(5):
        _excite(stages, W, RK4_C[min(s, 3)], load_const, load_steps, motor_const, motor_steps)
        rhs(
            stages,
            W,
            mesh_model,
            n_harmonics,
            backlash_model,
            motor_mode,
            eccentric,
            (1,),  # a piece is in its lane's mode
            coulomb,
            smoothed,
            inverse_step,
        )
        if s == 0 or s == 4:
            for ln in range(LANES):
                if W[_at(X.step, ln)] > 0.0:
                    peaks(stages, W, ln)
        if s < 3:
            _stage(stages, W, RK4_C[s + 1], RK4_B[s], s == 0, 0.0)
        elif s == 3:
            _advance(stages, W, 0.0, False)
    return edges(stages, W, eccentric, dead_zone, rectangular)


@njit(**OPTIONS)
def _pieces(
    stages,
    W,
    t,
    dt,
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
    eccentric,
    coulomb,
    smoothed,
    load_const,
    load_steps,
    motor_const,
    motor_steps,
):
    """The step from ``t - dt`` to ``t`` again, in pieces, for each lane that left its
    mode in it (rows ``event``, :func:`.events.detect`) or is in an impact's wake.

    Each round runs one :func:`_piece` of every lane at once (a lane with nothing to do
    stands still, a step of 0): a lane with an event goes back to the start of its
    step or piece and on to the event in the old mode, and the mode is switched
    (:func:`.events.switch`); a lane with time left tries a piece to the end, at most
    ``dt / SUBSTEPS`` in an impact's wake, which stands where no event is found in it.
    In the last of ``MAX_PIECES`` rounds every lane goes to the end as it is. Ends with
    every lane at ``t`` and the right-hand side evaluated there, in the modes that
    hold."""
    ns = len(stages)
    X = _rows(ns)
    theta, which, rest, wake, kind = X.event, X.event + 1, X.event + 2, X.event + 3, X.event + 4
    for ln in range(LANES):
        if W[_at(wake, ln)] > 0.0 and W[_at(theta, ln)] == NONE:
            W[_at(theta, ln)], W[_at(which, ln)] = 1.0 / SUBSTEPS, -1.0  # a stop, no switch
        again = W[_at(theta, ln)] < NONE  # else its step stands
        W[_at(X.clock, ln)] = t - dt if again else t
        W[_at(rest, ln)] = dt if again else 0.0
    for round in range(MAX_PIECES):
        last = round == MAX_PIECES - 1
        busy = 0
        for ln in range(LANES):
            left = W[_at(rest, ln)]
            if W[_at(theta, ln)] < NONE and not last:
                for i in range(X.state_size):
                    W[_at(X.state + i, ln)] = W[_at(X.start + i, ln)]
                    W[_at(X.stage_input + i, ln)] = W[_at(X.start + i, ln)]
                for i in range(EDGES * ns):  # so that the piece's edges start there
                    W[_at(X.edge + i, ln)] = W[_at(X.edge_start + i, ln)]
                W[_at(X.step, ln)] = W[_at(theta, ln)] * W[_at(X.step, ln)]
                W[_at(kind, ln)], busy = TO_EVENT, busy + 1
            elif left > 0.0:
                _save_start(stages, W, ln)
                longest = dt / SUBSTEPS if W[_at(wake, ln)] > 0.0 and not last else left
                W[_at(X.step, ln)] = min(left, longest)
                W[_at(kind, ln)], busy = TRY, busy + 1
            else:
                W[_at(X.step, ln)], W[_at(kind, ln)] = 0.0, IDLE
        if busy == 0:
            break
        near, peaky = _piece(
            stages,
            W,
            mesh_model,
            n_harmonics,
            backlash_model,
            motor_mode,
            eccentric,
            coulomb,
            smoothed,
            1.0 / dt,
            load_const,
            load_steps,
            motor_const,
            motor_steps,
        )
        if peaky:
            refine(stages, W, TO_EVENT, False)
        for ln in range(LANES):
            if W[_at(kind, ln)] == TO_EVENT:
                if W[_at(which, ln)] >= 0.0:
                    switch(stages, W, ln)
                _stand(stages, W, ln, dt)
                W[_at(X.step, ln)], W[_at(theta, ln)] = 0.0, NONE  # its next piece starts here
        if not last:
            detect(
                stages,
                W,
                near,
                backlash_model == L.BACKLASH_DEAD_ZONE,
                mesh_model == L.MESH_RECTANGULAR,
            )
        if peaky:
            refine(stages, W, TRY, not last)
        for ln in range(LANES):
            if W[_at(kind, ln)] == TRY and (last or W[_at(theta, ln)] == NONE):
                _stand(stages, W, ln, dt)
    for ln in range(LANES):
        W[_at(X.clock, ln)] = t
        W[_at(X.step, ln)] = dt
        W[_at(theta, ln)] = NONE
        W[_at(wake, ln)] = max(W[_at(wake, ln)] - 1.0, 0.0)


@njit(inline="always", **OPTIONS)
def _in_wake(stages, W):
    """The number of lanes in an impact's wake (row ``event + 3``)."""
    X = _rows(len(stages))
    count = 0
    for ln in range(LANES):
        count += 1 if W[_at(X.event + 3, ln)] > 0.0 else 0
    return count


@njit(inline="always", **OPTIONS)
def _stand(stages, W, ln, dt):
    """Lane ``ln``'s piece stands: its clock on by the piece, the time left less it
    (none once within ``1e-9`` of the step ``dt``: round-off)."""
    X = _rows(len(stages))
    h = W[_at(X.step, ln)]
    W[_at(X.clock, ln)] += h
    left = W[_at(X.event + 2, ln)] - h
    W[_at(X.event + 2, ln)] = left if left > 1e-9 * dt else 0.0


@njit(**OPTIONS)
def _chunk(
    stages,
    x0,
    params,
    lo,
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
    eccentric,
    located,
    motor_const,
    motor_steps,
    load_const,
    load_steps,
    dt,
    n_steps,
    every,
    channels,
    out,
    metrics,
    status,
):
    ns = len(stages)
    X, P, M = _rows(ns), _parameters(ns), _metrics(ns)
    n = x0.shape[0]
    width = min(LANES, n - lo)
    W = _workspace(stages, x0, params, lo, n_harmonics)
    # Coulomb friction where any lane has it; on the motor only when it is a driven
    # inertia (a fixed or speed-driven motor's motion is imposed)
    coulomb = np.zeros(_rotations(ns), dtype=np.bool_)
    for i in range(_rotations(ns)):
        for ln in range(LANES):
            coulomb[i] |= W[_at(X.p + P.tc + i, ln)] != 0.0
    coulomb[0] &= motor_mode == L.MOTOR_TORQUE
    # the tanh law where the train has a smoothing speed (one value for every lane)
    smoothed = W[_at(X.p + P.ws, 0)] > 0.0
    # a force law that switches: its events located (docs/model.md §2, "Events")
    dead_zone = backlash_model == L.BACKLASH_DEAD_ZONE
    rectangular = mesh_model == L.MESH_RECTANGULAR
    for j in range(X.state_size * LANES):
        W[X.stage_input * LANES + j] = W[X.state * LANES + j]
    for ln in range(LANES):
        W[_at(X.step, ln)] = dt
    events = len(located) > 0 and (dead_zone or rectangular)
    if events:
        if len(eccentric):
            _runout(stages, W)
        edges(stages, W, eccentric, dead_zone, rectangular)
        initial_modes(stages, W)
    failed = np.zeros(LANES, dtype=np.int8)
    # RK4 stage s of step i at t + RK4_C[s] dt; stage 0, at the state, also gives the
    # step's outputs and metrics. One call of the right-hand side in the loop, which
    # numba inlines once.
    for i in range(n_steps + 1):
        t = i * dt
        for s in range(4):
            load = step_sum(t + RK4_C[s] * dt, load_const, load_steps)
            motor = step_sum(t + RK4_C[s] * dt, motor_const, motor_steps)
            for ln in range(LANES):
                W[_at(X.excite, ln)], W[_at(X.excite + 1, ln)] = load, motor
            rhs(
                stages,
                W,
                mesh_model,
                n_harmonics,
                backlash_model,
                motor_mode,
                eccentric,
                located,
                coulomb,
                smoothed,
                1.0 / dt,
            )
            if s == 0:
                if events:
                    near, peaky = edges(stages, W, eccentric, dead_zone, rectangular)
                    found = detect(stages, W, near and i > 0, dead_zone, rectangular)
                    if peaky and i > 0:
                        refine(stages, W, -1.0, True)
                    if found + _in_wake(stages, W) > 0:
                        _pieces(
                            stages,
                            W,
                            t,
                            dt,
                            mesh_model,
                            n_harmonics,
                            backlash_model,
                            motor_mode,
                            eccentric,
                            coulomb,
                            smoothed,
                            load_const,
                            load_steps,
                            motor_const,
                            motor_steps,
                        )
                accumulate(stages, W, i, not events)
                if i % every == 0:
                    output(stages, W, failed, channels, out, lo, width, i // every)
                if i == n_steps:
                    break
            if s < 3:
                _stage(stages, W, RK4_C[s + 1], RK4_B[s], s == 0, dt)
            else:
                _advance(stages, W, dt, events)
    for ln in range(width):
        status[lo + ln] = failed[ln]
        if failed[ln]:
            out[lo + ln, :, :] = np.nan
        for k in range(M.size):
            metrics[lo + ln, k] = np.nan if failed[ln] else W[_at(X.metric + k, ln)]
        if not failed[ln]:
            for s in range(ns):
                k = M.dte_rms + s
                metrics[lo + ln, k] = math.sqrt(W[_at(X.metric + k, ln)] / (n_steps + 1))


@njit(parallel=True, nogil=True, **OPTIONS)
def integrate(
    stages,
    x0,
    params,
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
    eccentric,
    located,
    motor_const,
    motor_steps,
    load_const,
    load_steps,
    dt,
    n_steps,
    every,
    channels,
    out,
    metrics,
    status,
):
    """Integrate every realization from ``x0`` over ``n_steps`` RK4 steps of ``dt``.

    Parameters
    ----------
    stages : tuple of int, length n
        ``tuple(range(n))`` for an ``n``-stage train; its length is part of the type, so
        that numba compiles one kernel per stage count.
    x0 : ndarray, shape (r, 8n + 4)
        Initial states (layout in :mod:`.layout`).
    params : ndarray, shape (r, parameters(n).size)
        Per-realization parameters, SI units.
    mesh_model, backlash_model, motor_mode : int
        Switches of :mod:`.layout`; ``n_harmonics`` for the Fourier mesh stiffness.
    eccentric : tuple
        ``(1,)`` where the gears' runout (parameter blocks ``widen``, ``shift``,
        ``phase``) enters, ``()`` where it does not: its length is part of the type, so
        that a train without runout runs a kernel compiled without its terms, exactly
        the operations of one before them.
    located : tuple
        ``(1,)`` where the mesh events (a dead zone's edges, the rectangular stiffness's
        switches) are located inside the step and the step is done again in pieces split
        at them (docs/model.md §2, "Events"), ``()`` where each RK stage takes the force
        law its state is in: a kernel of its own, by the same rule as ``eccentric``.
    motor_const, load_const : float  [N m]
    motor_steps, load_steps : ndarray, shape (k, 4)
        Adams STEP terms ``(x0, h0, x1, h1)`` of the motor and load torques.
    dt : float  [s]
    n_steps, every : int
        Number of steps; an output point every ``every`` steps (``n_steps % every == 0``).
    channels : ndarray of int, shape (C,)
        Channel codes of :func:`.layout.channels` to keep.
    out : ndarray, shape (r, C, n_steps // every + 1)
        Decimated traces, written in place (NaN from the output point where a failure
        is found).
    metrics : ndarray, shape (r, metrics(n).size)
        Running metrics over every step, written in place (NaN after a failure).
    status : ndarray of int8, shape (r,)
        ``OK``, ``NON_FINITE`` or ``DIVERGED``, checked at output steps.
    """
    n = x0.shape[0]
    for c in prange((n + LANES - 1) // LANES):
        _chunk(
            stages,
            x0,
            params,
            c * LANES,
            mesh_model,
            n_harmonics,
            backlash_model,
            motor_mode,
            eccentric,
            located,
            motor_const,
            motor_steps,
            load_const,
            load_steps,
            dt,
            n_steps,
            every,
            channels,
            out,
            metrics,
            status,
        )
