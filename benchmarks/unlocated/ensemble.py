"""Fixed-step RK4 of the (4n + 2)-DOF n-stage train over an ensemble of realizations.

Equations (paper eqs. 1-8 for n = 2, in general docs/model.md §2): with rotations
numbered as in :mod:`.layout`, stage ``s`` joining pinion ``p = 2s - 1`` and wheel
``w = 2s``, its mesh deflection ``delta_s = rb_p theta_p - rb_w theta_w - y_p + y_w``,
mesh force ``F_s`` from the force laws of :mod:`tolstack.dynamics.kernel.mesh`, and shaft ``j``
twisting ``T_j = k_j (theta_{2j-2} - theta_{2j-1}) + c_j (omega_{2j-2} - omega_{2j-1})``::

    m_p y_p'' = -ky_p y_p - cy_p y_p' + F_s        J_p th_p'' =  T_s     - rb_p F_s - Tf_p
    m_w y_w'' = -ky_w y_w - cy_w y_w' - F_s        J_w th_w'' = -T_{s+1} + rb_w F_s - Tf_w
    J_0 th_0'' = T_m(t) - T_1 - Tf_0      (motor torque mode; else th_0'' = 0)
    J_{2n+1} th_{2n+1}'' = T_{n+1} - T_L(t) - Tf_{2n+1}

with shaft friction ``Tf_i = cv_i w_i`` plus its Coulomb part: by default the law of the
step, ``J_i clip(a_i + w_i / h, -Tc_i / J_i, Tc_i / J_i)`` with ``a_i`` the rotation's
acceleration under every other torque (:func:`.friction.coulomb_in_step`), or, with a
smoothing speed ``w_s``, ``Tc_i tanh(w_i / w_s)``.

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
right-hand side at its one call site: a numba call that takes the workspace array
increments and decrements its reference count, two atomic operations, and such calls
once per RK stage had cost half the kernel's speed (docs/performance.md).
"""

import math

import numpy as np
from numba import njit, prange

from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.excitation import step_sum
from tolstack.dynamics.kernel.friction import coulomb_in_step, saturated, tanh
from tolstack.dynamics.kernel.mesh import (
    dead_zone_force,
    fourier_coefficients,
    linear_force,
    mean_stiffness,
    moving_dead_zone_force,
    rectangular_stiffness,
    runout_terms,
)
from tolstack.dynamics.kernel.workspace import (
    LANES,
    OPTIONS,
    _at,
    _cache_aligned_zeros,
    _channels,
    _dof,
    _metrics,
    _parameters,
    _rotations,
    _rows,
)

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
def _stiffness(stages, W, model, n_harmonics):
    """Mesh stiffness [N/m] of every mesh into ``stiff`` for the constant and Fourier
    models (docs/model.md §2): the mean ``k_s + share (k_d - k_s)``, plus for the
    Fourier model its series at the mesh phase ``z theta_pinion`` [rad]; :func:`rhs`
    takes the rectangular wave in its own loop."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    for ln in range(LANES):
        for s in range(ns):
            k_s, k_d = W[_at(X.p + P.ks + s, ln)], W[_at(X.p + P.kd + s, ln)]
            W[_at(X.stiff + s, ln)] = mean_stiffness(k_s, k_d, W[_at(X.p + P.share + s, ln)])
    if model == L.MESH_FOURIER:
        for s in range(ns):
            first = X.fourier + 2 * s * n_harmonics
            for ln in range(LANES):
                phase = W[_at(X.p + P.zp + s, ln)] * W[_at(X.stage_input + 2 * s + 1, ln)]
                k = W[_at(X.stiff + s, ln)]
                for m in range(n_harmonics):
                    k += W[_at(first + m, ln)] * math.cos((m + 1) * phase)
                    k += W[_at(first + n_harmonics + m, ln)] * math.sin((m + 1) * phase)
                W[_at(X.stiff + s, ln)] = k


@njit(inline="always", **OPTIONS)
def rhs(
    stages,
    W,
    load_torque,
    motor_torque,
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
    eccentric,
    coulomb,
    smoothed,
    inverse_step,
):
    """Write ``dX/dt`` at the stage input (rows ``stage_input``) into rows ``slope`` and
    the mesh state (deflection, force, contact of each stage) into rows ``aux``;
    ``load_torque``, ``motor_torque`` [N m] are the stage's excitation values,
    ``eccentric`` whether the gears' runout enters (:func:`integrate`), ``coulomb``
    whether any lane has Coulomb friction on each rotation, ``smoothed`` whether it is
    the ``tanh`` law (else the law of the step), ``inverse_step`` ``1 / h`` [1/s] of the
    step ``h``."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    rot, dof = _rotations(ns), _dof(ns)
    v = X.stage_input + dof
    rectangular = mesh_model == L.MESH_RECTANGULAR
    if not rectangular:
        _stiffness(stages, W, mesh_model, n_harmonics)
    dead_zone = backlash_model == L.BACKLASH_DEAD_ZONE
    torque_motor = motor_mode == L.MOTOR_TORQUE
    # the friction's tanh first: its long dependency chain then overlaps the loop below
    for i in range(rot):
        if coulomb[i] and smoothed:
            _smoothed_sign(stages, W, i)
    if len(eccentric):
        _runout(stages, W)
    for ln in range(LANES):
        for i in range(dof):
            W[_at(X.slope + i, ln)] = W[_at(v + i, ln)]
        for s in range(ns):
            tp, yp = 2 * s + 1, rot + 2 * s  # the pinion's rotation and centre
            rb_p, rb_w = W[_at(X.p + P.rb + 2 * s, ln)], W[_at(X.p + P.rb + 2 * s + 1, ln)]
            delta = (
                rb_p * W[_at(X.stage_input + tp, ln)]
                - rb_w * W[_at(X.stage_input + tp + 1, ln)]
                - W[_at(X.stage_input + yp, ln)]
                + W[_at(X.stage_input + yp + 1, ln)]
            )
            rate = (
                rb_p * W[_at(v + tp, ln)]
                - rb_w * W[_at(v + tp + 1, ln)]
                - W[_at(v + yp, ln)]
                + W[_at(v + yp + 1, ln)]
            )
            if rectangular:
                phase = W[_at(X.p + P.zp + s, ln)] * W[_at(X.stage_input + tp, ln)]
                k_s, k_d = W[_at(X.p + P.ks + s, ln)], W[_at(X.p + P.kd + s, ln)]
                k = rectangular_stiffness(phase, k_s, k_d, W[_at(X.p + P.share + s, ln)])
            else:
                k = W[_at(X.stiff + s, ln)]
            c = W[_at(X.p + P.ct + s, ln)]
            if len(eccentric):
                f, contact = _eccentric_mesh(stages, W, s, ln, delta, rate, k, c, dead_zone)
            elif dead_zone:
                f, contact = dead_zone_force(delta, rate, k, c, W[_at(X.p + P.b + s, ln)])
            else:
                f, contact = linear_force(delta, rate, k, c)
            W[_at(X.aux + s, ln)] = delta
            W[_at(X.aux + ns + s, ln)], W[_at(X.aux + 2 * ns + s, ln)] = f, contact
        for j in range(ns + 1):
            a = 2 * j
            W[_at(X.torque + j, ln)] = W[_at(X.p + P.k + j, ln)] * (
                W[_at(X.stage_input + a, ln)] - W[_at(X.stage_input + a + 1, ln)]
            ) + W[_at(X.p + P.c + j, ln)] * (W[_at(v + a, ln)] - W[_at(v + a + 1, ln)])
        motor = (motor_torque - W[_at(X.torque, ln)] - W[_at(X.p + P.cv, ln)] * W[_at(v, ln)]) * W[
            _at(X.r, ln)
        ]
        W[_at(X.slope + dof, ln)] = motor if torque_motor else 0.0
        for s in range(ns):
            g = 2 * s + 1  # the pinion's rotation; the wheel's is g + 1
            f = W[_at(X.aux + ns + s, ln)]
            W[_at(X.slope + dof + g, ln)] = (
                W[_at(X.torque + s, ln)]
                - W[_at(X.p + P.rb + g - 1, ln)] * f
                - W[_at(X.p + P.cv + g, ln)] * W[_at(v + g, ln)]
            ) * W[_at(X.r + g, ln)]
            W[_at(X.slope + dof + g + 1, ln)] = (
                -W[_at(X.torque + s + 1, ln)]
                + W[_at(X.p + P.rb + g, ln)] * f
                - W[_at(X.p + P.cv + g + 1, ln)] * W[_at(v + g + 1, ln)]
            ) * W[_at(X.r + g + 1, ln)]
        W[_at(X.slope + dof + rot - 1, ln)] = (
            W[_at(X.torque + ns, ln)]
            - load_torque
            - W[_at(X.p + P.cv + rot - 1, ln)] * W[_at(v + rot - 1, ln)]
        ) * W[_at(X.r + rot - 1, ln)]
        for g in range(2 * ns):
            sign = 1.0 if g % 2 == 0 else -1.0
            W[_at(X.slope + dof + rot + g, ln)] = (
                -W[_at(X.p + P.ky + g, ln)] * W[_at(X.stage_input + rot + g, ln)]
                - W[_at(X.p + P.cy + g, ln)] * W[_at(v + rot + g, ln)]
                + sign * W[_at(X.aux + ns + g // 2, ln)]
            ) * W[_at(X.r + rot + g, ln)]
    for i in range(rot):
        if coulomb[i] and smoothed:
            for ln in range(LANES):
                W[_at(X.slope + dof + i, ln)] -= (
                    W[_at(X.p + P.tc + i, ln)] * W[_at(X.friction + i, ln)] * W[_at(X.r + i, ln)]
                )
        elif coulomb[i]:
            for ln in range(LANES):
                a = W[_at(X.slope + dof + i, ln)]  # every torque but the Coulomb friction's
                W[_at(X.slope + dof + i, ln)] = a - coulomb_in_step(
                    W[_at(v + i, ln)],
                    a,
                    W[_at(X.p + P.tc + i, ln)] * W[_at(X.r + i, ln)],
                    inverse_step,
                )


@njit(inline="always", **OPTIONS)
def _runout(stages, W):
    """Each stage's runout terms at the stage input (:func:`runout_terms`,
    docs/model.md §2) into its rows ``runout``, in a loop of their own: inside the loop
    of the mesh forces, their cosines' arithmetic kept it from vectorising (8x)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    for s in range(ns):
        a, e, r = X.stage_input + 2 * s + 1, X.p + P.widen + 2 * s, X.runout + 4 * s
        phase, shift, speed = X.p + P.phase + 2 * s, X.p + P.shift + 2 * s, a + _dof(ns)
        for ln in range(LANES):
            w, dw, v, dv = runout_terms(
                W[_at(a, ln)] + W[_at(phase, ln)],
                W[_at(a + 1, ln)] + W[_at(phase + 1, ln)],
                W[_at(speed, ln)],
                W[_at(speed + 1, ln)],
                W[_at(e, ln)],
                W[_at(e + 1, ln)],
                W[_at(shift, ln)],
                W[_at(shift + 1, ln)],
            )
            W[_at(r, ln)], W[_at(r + 1, ln)], W[_at(r + 2, ln)], W[_at(r + 3, ln)] = w, dw, v, dv


@njit(inline="always", **OPTIONS)
def _eccentric_mesh(stages, W, s, ln, delta, rate, k, c, dead_zone):
    """Stage ``s``'s mesh force and contact in lane ``ln`` with its gears' runout: the
    deflection ``delta`` [m] and its ``rate`` [m/s] shifted by the transmission error
    ``v``, the half-gap widened by ``w``; without backlash the drive flanks' overlap
    ``delta + v - w`` (docs/model.md §2)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    r = X.runout + 4 * s
    w, dw, v, dv = W[_at(r, ln)], W[_at(r + 1, ln)], W[_at(r + 2, ln)], W[_at(r + 3, ln)]
    if dead_zone:
        gap = W[_at(X.p + P.b + s, ln)] + w
        return moving_dead_zone_force(delta + v, rate + dv, k, c, gap, dw)
    return linear_force(delta + v - w, rate + dv - dw, k, c)


@njit(inline="always", **OPTIONS)
def _smoothed_sign(stages, W, i):
    """``tanh(w / w_s)`` of rotation ``i``'s speed into its ``friction`` row, the
    shape of its Coulomb friction ``Tc tanh(w / w_s)``; where every lane's speed
    saturates the tanh (almost every step of a turning shaft), ``sign(w)``, the same
    numbers without the series."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    v = X.stage_input + _dof(ns) + i
    unsaturated = 0
    for ln in range(LANES):
        unsaturated += 0 if saturated(W[_at(v, ln)], W[_at(X.p + P.ws, ln)]) else 1
    if unsaturated == 0:
        for ln in range(LANES):
            W[_at(X.friction + i, ln)] = math.copysign(1.0, W[_at(v, ln)])
        return
    for ln in range(LANES):
        W[_at(X.friction + i, ln)] = tanh(W[_at(v, ln)] / W[_at(X.p + P.ws, ln)])


@njit(inline="always", **OPTIONS)
def _stage(stages, W, h, weight, first):
    """After a stage: ``slope_sum += weight * slope`` (``slope_sum = slope`` for the
    first stage, whose weight is 1) and the next stage input ``stage_input = state +
    h slope``; one flat loop over all rows and lanes."""
    X = _rows(len(stages))
    for j in range(X.state_size * LANES):
        k = W[X.slope * LANES + j]
        W[X.slope_sum * LANES + j] = k if first else W[X.slope_sum * LANES + j] + weight * k
        W[X.stage_input * LANES + j] = W[X.state * LANES + j] + h * k


@njit(inline="always", **OPTIONS)
def _advance(stages, W, sixth):
    """``state += dt/6 (slope_sum + b_4 k_4)``, components below ``L.TINY`` flushed to
    zero, and ``stage_input = state`` for the next step.

    Such components are physically zero. A decaying one (a gear in the gap coming to
    rest) would otherwise sink into subnormal numbers, on which x86 arithmetic is a
    hundred times slower: on the default study, flushed only at output points, the gear
    centres, their speeds and the first pinion's angle and speed sank from above 1e-200
    to subnormal within the 77 steps between two of them. Flushed every step, none
    appears (1.13-1.15x on the default study's experiments, as fast as the CPU's
    flush-to-zero mode; docs/performance.md). NaN is kept (``abs(NaN) < TINY`` is
    false) for the output step's check."""
    X = _rows(len(stages))
    for j in range(X.state_size * LANES):
        x = W[X.state * LANES + j] + sixth * (
            W[X.slope_sum * LANES + j] + RK4_B[3] * W[X.slope * LANES + j]
        )
        x = 0.0 if abs(x) < L.TINY else x
        W[X.state * LANES + j] = x
        W[X.stage_input * LANES + j] = x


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
    for j in range(X.state_size * LANES):
        W[X.stage_input * LANES + j] = W[X.state * LANES + j]
    failed = np.zeros(LANES, dtype=np.int8)
    # RK4 stage s of step i at t + RK4_C[s] dt; stage 0, at the state, also gives the
    # step's outputs and metrics. One call of the right-hand side in the loop, which
    # numba inlines once.
    for i in range(n_steps + 1):
        t = i * dt
        for s in range(4):
            rhs(
                stages,
                W,
                step_sum(t + RK4_C[s] * dt, load_const, load_steps),
                step_sum(t + RK4_C[s] * dt, motor_const, motor_steps),
                mesh_model,
                n_harmonics,
                backlash_model,
                motor_mode,
                eccentric,
                coulomb,
                smoothed,
                1.0 / dt,
            )
            if s == 0:
                _accumulate(stages, W, i)
                if i % every == 0:
                    _output(stages, W, failed, channels, out, lo, width, i // every)
                if i == n_steps:
                    break
            if s < 3:
                _stage(stages, W, RK4_C[s + 1] * dt, RK4_B[s], s == 0)
            else:
                _advance(stages, W, dt / 6.0)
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


@njit(**OPTIONS)
def _output(stages, W, failed, channels, out, lo, width, k):
    """At an output step: check each lane and write its channels (NaN once failed)."""
    ns = len(stages)
    X = _rows(ns)
    for ln in range(width):
        if failed[ln] == L.OK:
            total = 0.0
            for s in range(X.state_size):
                total += W[_at(X.state + s, ln)]
            if not math.isfinite(total):
                failed[ln] = L.NON_FINITE
            else:
                for s in range(ns):
                    if abs(W[_at(X.aux + s, ln)]) > L.DIVERGED_DEFLECTION:
                        failed[ln] = L.DIVERGED
        for j in range(channels.shape[0]):
            out[lo + ln, j, k] = np.nan if failed[ln] else W[_at(_row(stages, channels[j]), ln)]


@njit(**OPTIONS)
def _row(stages, c):
    """Workspace row of output channel ``c`` at an output step (state rows ``state``,
    mesh rows ``aux``)."""
    ns = len(stages)
    X, C = _rows(ns), _channels(ns)
    rot, dof = _rotations(ns), _dof(ns)
    if c < C.speed:
        return X.state + c
    if c < C.y:
        return X.state + dof + c - C.speed
    if c < C.ydot:
        return X.state + rot + c - C.y
    if c < C.delta:
        return X.state + dof + rot + c - C.ydot
    return X.aux + c - C.delta


@njit(inline="always", **OPTIONS)
def _accumulate(stages, W, i):
    """Update the running metrics with the mesh state of step ``i`` (rows ``aux``)."""
    ns = len(stages)
    X, M = _rows(ns), _metrics(ns)
    later = 1.0 if i > 0 else 0.0
    for s in range(ns):
        for ln in range(LANES):
            d, f = W[_at(X.aux + s, ln)], W[_at(X.aux + ns + s, ln)]
            now, before = W[_at(X.aux + 2 * ns + s, ln)], W[_at(X.prev + s, ln)]
            peak = X.metric + M.dte_peak + s
            W[_at(peak, ln)] = max(W[_at(peak, ln)], abs(d))
            W[_at(X.metric + M.dte_rms + s, ln)] += d * d
            force = X.metric + M.force_peak + s
            W[_at(force, ln)] = max(W[_at(force, ln)], abs(f))
            lost = 1.0 if before != 0.0 and now == 0.0 else 0.0
            closed = 1.0 if before == 0.0 and now != 0.0 else 0.0
            W[_at(X.metric + M.losses + s, ln)] += later * lost
            W[_at(X.metric + M.impacts + s, ln)] += later * closed
            W[_at(X.prev + s, ln)] = now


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
