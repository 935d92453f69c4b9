"""The right-hand side of the (4n + 2)-DOF n-stage train, sixteen lanes at a time.

Equations (paper eqs. 1-8 for n = 2, in general docs/model.md §2): with rotations
numbered as in :mod:`.layout`, stage ``s`` joining pinion ``p = 2s - 1`` and wheel
``w = 2s``, its mesh deflection ``delta_s = rb_p theta_p - rb_w theta_w - y_p + y_w``,
mesh force ``F_s`` from the force laws of :mod:`tolstack.dynamics.kernel.mesh` (in the
mesh's mode where the events are located, :mod:`.events`), and shaft ``j`` twisting
``T_j = k_j (theta_{2j-2} - theta_{2j-1}) + c_j (omega_{2j-2} - omega_{2j-1})``::

    m_p y_p'' = -ky_p y_p - cy_p y_p' + F_s        J_p th_p'' =  T_s     - rb_p F_s - Tf_p
    m_w y_w'' = -ky_w y_w - cy_w y_w' - F_s        J_w th_w'' = -T_{s+1} + rb_w F_s - Tf_w
    J_0 th_0'' = T_m(t) - T_1 - Tf_0      (motor torque mode; else th_0'' = 0)
    J_{2n+1} th_{2n+1}'' = T_{n+1} - T_L(t) - Tf_{2n+1}

with shaft friction ``Tf_i = cv_i w_i`` plus its Coulomb part: by default the law of the
step, ``J_i clip(a_i + w_i / h, -Tc_i / J_i, Tc_i / J_i)`` with ``a_i`` the rotation's
acceleration under every other torque (:func:`.friction.coulomb_in_step`), or, with a
smoothing speed ``w_s``, ``Tc_i tanh(w_i / w_s)``.

Every function here is inlined into the chunk loops of :mod:`.ensemble` (the workspace
layout of its module docstring).
"""

import math

from numba import njit

from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.events import deflection
from tolstack.dynamics.kernel.friction import coulomb_in_step, saturated, tanh
from tolstack.dynamics.kernel.mesh import (
    dead_zone_force,
    flank_force,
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
    _dof,
    _parameters,
    _rotations,
    _rows,
)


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
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
    eccentric,
    located,
    coulomb,
    smoothed,
    inverse_step,
):
    """Write ``dX/dt`` at the stage input (rows ``stage_input``) into rows ``slope`` and
    the mesh state (deflection, force, contact of each stage) into rows ``aux``, the load
    and motor torques [N m] those of rows ``excite``; ``eccentric`` whether the gears'
    runout enters and ``located`` whether the events are (:func:`.ensemble.integrate`):
    then each mesh's law is the one of its mode (rows ``mode``, :mod:`.events`), else the
    one the stage input is in; ``coulomb`` whether any lane has Coulomb
    friction on each rotation, ``smoothed`` whether it is the ``tanh`` law (else the
    law of the step), ``inverse_step`` ``1 / h`` [1/s] of the step ``h``."""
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
            delta = deflection(stages, W, X.stage_input, s, ln)
            rate = deflection(stages, W, v, s, ln)
            if rectangular:
                k_s, k_d = W[_at(X.p + P.ks + s, ln)], W[_at(X.p + P.kd + s, ln)]
                if len(located):
                    k = k_d if W[_at(X.mode + 2 * ns + s, ln)] != 0.0 else k_s
                else:
                    phase = W[_at(X.p + P.zp + s, ln)] * W[_at(X.stage_input + 2 * s + 1, ln)]
                    k = rectangular_stiffness(phase, k_s, k_d, W[_at(X.p + P.share + s, ln)])
            else:
                k = W[_at(X.stiff + s, ln)]
            c = W[_at(X.p + P.ct + s, ln)]
            if dead_zone:
                f, contact = _dead_zone(stages, W, s, ln, delta, rate, k, c, eccentric, located)
            elif len(eccentric):
                r = X.runout + 4 * s
                f, contact = linear_force(
                    delta + W[_at(r + 2, ln)] - W[_at(r, ln)],
                    rate + W[_at(r + 3, ln)] - W[_at(r + 1, ln)],
                    k,
                    c,
                )
            else:
                f, contact = linear_force(delta, rate, k, c)
            W[_at(X.aux + s, ln)] = delta
            W[_at(X.aux + ns + s, ln)], W[_at(X.aux + 2 * ns + s, ln)] = f, contact
        for j in range(ns + 1):
            a = 2 * j
            W[_at(X.torque + j, ln)] = W[_at(X.p + P.k + j, ln)] * (
                W[_at(X.stage_input + a, ln)] - W[_at(X.stage_input + a + 1, ln)]
            ) + W[_at(X.p + P.c + j, ln)] * (W[_at(v + a, ln)] - W[_at(v + a + 1, ln)])
        motor = (
            W[_at(X.excite + 1, ln)] - W[_at(X.torque, ln)] - W[_at(X.p + P.cv, ln)] * W[_at(v, ln)]
        ) * W[_at(X.r, ln)]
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
            - W[_at(X.excite, ln)]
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
def _dead_zone(stages, W, s, ln, delta, rate, k, c, eccentric, located):
    """Stage ``s``'s dead-zone mesh force and contact in lane ``ln``, in its mode
    (:func:`flank_force`) where ``located``, else in the one ``delta`` is in
    (:func:`dead_zone_force`): with the gears' runout, the deflection ``delta`` [m] and
    its ``rate`` [m/s] shifted by the transmission error ``v`` and the half-gap widened
    by ``w`` (docs/model.md §2)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    drive, back = W[_at(X.mode + s, ln)], W[_at(X.mode + ns + s, ln)]
    gap = W[_at(X.p + P.b + s, ln)]
    if len(eccentric):
        r = X.runout + 4 * s
        w, dw, v, dv = W[_at(r, ln)], W[_at(r + 1, ln)], W[_at(r + 2, ln)], W[_at(r + 3, ln)]
        if len(located):
            return flank_force(delta + v, rate + dv, k, c, gap + w, dw, drive, back)
        return moving_dead_zone_force(delta + v, rate + dv, k, c, gap + w, dw)
    if len(located):
        return flank_force(delta, rate, k, c, gap, 0.0, drive, back)
    return dead_zone_force(delta, rate, k, c, gap)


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
