"""Fixed-step RK4 of the 10-DOF two-stage train over an ensemble of realizations.

Equations (paper eqs. 1-8 with the motor and load equations of MODEL.md §2), with
``delta_1 = rb1 theta1 - rb2 theta2 - y1 + y2``, ``delta_2 = rb3 theta3 - rb4 theta4 - y3 + y4``
and mesh forces ``F_1, F_2`` from :func:`tolstack.kernel.mesh.force`::

    m1 y1'' = -ky1 y1 - cy1 y1' + F1          J1 th1'' =  k1 (th0 - th1) + c1 (..) - rb1 F1 - Tf1
    m2 y2'' = -ky2 y2 - cy2 y2' - F1          J2 th2'' = -k2 (th2 - th3) - c2 (..) + rb2 F1 - Tf2
    m3 y3'' = -ky3 y3 - cy3 y3' + F2          J3 th3'' =  k2 (th2 - th3) + c2 (..) - rb3 F2 - Tf3
    m4 y4'' = -ky4 y4 - cy4 y4' - F2          J4 th4'' = -k3 (th4 - th5) - c3 (..) + rb4 F2 - Tf4
    J5 th5'' = k3 (th4 - th5) + c3 (..) - T_L(t) - Tf5
    J0 th0'' = T_m(t) - k1 (th0 - th1) - c1 (..) - Tf0      (motor torque mode; else th0'' = 0)

with shaft friction ``Tf_i = cv_i w_i + Tc_i tanh(w_i / w_s)``. Each realization runs
its whole time loop in one ``prange`` iteration, so its result depends on nothing but
its own inputs (bit-identical for any thread count or order of realizations).
"""

import math

import numpy as np
from numba import njit, prange

from tolstack.kernel import layout as L
from tolstack.kernel.excitation import step_sum
from tolstack.kernel.mesh import force, fourier_coefficients, stiffness


@njit(cache=True)
def _friction(p, i, w):
    tc = p[L.TC0 + i]
    viscous = p[L.CV0 + i] * w
    return viscous if tc == 0.0 else viscous + tc * math.tanh(w / p[L.WS])


@njit(cache=True)
def rhs(
    x,
    t,
    p,
    a1,
    b1,
    a2,
    b2,
    mesh_model,
    backlash_model,
    motor_mode,
    motor_const,
    motor_steps,
    load_const,
    load_steps,
    dx,
    aux,
):
    """Write ``dx/dt`` of state ``x`` (20,) at time ``t`` [s] into ``dx``; write
    ``delta1, delta2, F1, F2, contact1, contact2`` into ``aux`` (6,)."""
    v = x[L.NDOF :]
    th0, th1, th2, th3, th4, th5 = x[0], x[1], x[2], x[3], x[4], x[5]
    y1, y2, y3, y4 = x[6], x[7], x[8], x[9]
    w0, w1, w2, w3, w4, w5 = v[0], v[1], v[2], v[3], v[4], v[5]
    u1, u2, u3, u4 = v[6], v[7], v[8], v[9]
    rb1, rb2, rb3, rb4 = p[L.RB1], p[L.RB2], p[L.RB3], p[L.RB4]

    d1 = rb1 * th1 - rb2 * th2 - y1 + y2
    d2 = rb3 * th3 - rb4 * th4 - y3 + y4
    dd1 = rb1 * w1 - rb2 * w2 - u1 + u2
    dd2 = rb3 * w3 - rb4 * w4 - u3 + u4
    k_1 = stiffness(p[L.ZP1] * th1, p[L.KS1], p[L.KD1], p[L.SHARE1], mesh_model, a1, b1)
    k_2 = stiffness(p[L.ZP2] * th3, p[L.KS2], p[L.KD2], p[L.SHARE2], mesh_model, a2, b2)
    f1, s1 = force(d1, dd1, k_1, p[L.CT1], p[L.B1], th1, 2.0 * p[L.B1] / rb1, backlash_model)
    f2, s2 = force(d2, dd2, k_2, p[L.CT2], p[L.B2], th3, 2.0 * p[L.B2] / rb3, backlash_model)

    t01 = p[L.K1] * (th0 - th1) + p[L.C1] * (w0 - w1)
    t23 = p[L.K2] * (th2 - th3) + p[L.C2] * (w2 - w3)
    t45 = p[L.K3] * (th4 - th5) + p[L.C3] * (w4 - w5)

    for i in range(L.NDOF):
        dx[i] = v[i]
    if motor_mode == L.MOTOR_TORQUE:
        tm = step_sum(t, motor_const, motor_steps)
        dx[10] = (tm - t01 - _friction(p, 0, w0)) / p[L.J0]
    else:
        dx[10] = 0.0
    dx[11] = (t01 - rb1 * f1 - _friction(p, 1, w1)) / p[L.J1]
    dx[12] = (-t23 + rb2 * f1 - _friction(p, 2, w2)) / p[L.J2]
    dx[13] = (t23 - rb3 * f2 - _friction(p, 3, w3)) / p[L.J3]
    dx[14] = (-t45 + rb4 * f2 - _friction(p, 4, w4)) / p[L.J4]
    tl = step_sum(t, load_const, load_steps)
    dx[15] = (t45 - tl - _friction(p, 5, w5)) / p[L.J5]
    dx[16] = (-p[L.KY1] * y1 - p[L.CY1] * u1 + f1) / p[L.M1]
    dx[17] = (-p[L.KY2] * y2 - p[L.CY2] * u2 - f1) / p[L.M2]
    dx[18] = (-p[L.KY3] * y3 - p[L.CY3] * u3 + f2) / p[L.M3]
    dx[19] = (-p[L.KY4] * y4 - p[L.CY4] * u4 - f2) / p[L.M4]
    aux[0], aux[1], aux[2], aux[3], aux[4], aux[5] = d1, d2, f1, f2, s1, s2


@njit(cache=True)
def _channel(c, x, aux):
    if c < L.CH_Y:
        return x[c] if c < L.CH_SPEED else x[L.NDOF + c - L.CH_SPEED]
    if c < L.CH_DELTA1:
        return x[L.Y1 + c - L.CH_Y] if c < L.CH_YDOT else x[L.NDOF + L.Y1 + c - L.CH_YDOT]
    return aux[c - L.CH_DELTA1]


@njit(parallel=True, cache=True)
def integrate(
    x0,
    params,
    mesh_model,
    n_harmonics,
    backlash_model,
    motor_mode,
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
    x0 : ndarray, shape (n, 20)
        Initial states (layout in :mod:`.layout`).
    params : ndarray, shape (n, NPARAM)
        Per-realization parameters, SI units.
    mesh_model, backlash_model, motor_mode : int
        Switches of :mod:`.layout`; ``n_harmonics`` for the Fourier mesh stiffness.
    motor_const, load_const : float  [N m]
    motor_steps, load_steps : ndarray, shape (k, 4)
        Adams STEP terms ``(x0, h0, x1, h1)`` of the motor and load torques.
    dt : float  [s]
    n_steps, every : int
        Number of steps; an output point every ``every`` steps (``n_steps % every == 0``).
    channels : ndarray of int, shape (C,)
        Channel codes of :mod:`.layout` to keep.
    out : ndarray, shape (n, C, n_steps // every + 1)
        Decimated traces, written in place (NaN after a failure).
    metrics : ndarray, shape (n, NMETRIC)
        Running metrics over every step, written in place (NaN after a failure).
    status : ndarray of int8, shape (n,)
        ``OK``, ``NON_FINITE`` or ``DIVERGED``.
    """
    n = x0.shape[0]
    for r in prange(n):
        p = params[r]
        a1, b1 = _coefficients(p, L.KS1, L.KD1, L.SHARE1, n_harmonics)
        a2, b2 = _coefficients(p, L.KS2, L.KD2, L.SHARE2, n_harmonics)
        x = x0[r].copy()
        xs = np.empty(L.NSTATE)
        k1 = np.empty(L.NSTATE)
        k2 = np.empty(L.NSTATE)
        k3 = np.empty(L.NSTATE)
        k4 = np.empty(L.NSTATE)
        aux = np.empty(6)
        scratch = np.empty(6)
        m = metrics[r]
        m[:] = 0.0
        prev1, prev2 = 0.0, 0.0
        status[r] = L.OK
        for i in range(n_steps + 1):
            t = i * dt
            rhs(
                x,
                t,
                p,
                a1,
                b1,
                a2,
                b2,
                mesh_model,
                backlash_model,
                motor_mode,
                motor_const,
                motor_steps,
                load_const,
                load_steps,
                k1,
                aux,
            )
            if not math.isfinite(np.sum(x)):
                status[r] = L.NON_FINITE
            elif abs(aux[0]) > L.DIVERGED_DEFLECTION or abs(aux[1]) > L.DIVERGED_DEFLECTION:
                status[r] = L.DIVERGED
            if status[r] != L.OK:
                out[r, :, (i + every - 1) // every :] = np.nan
                m[:] = np.nan
                break
            _accumulate(m, aux, i, prev1, prev2)
            prev1, prev2 = aux[4], aux[5]
            if i % every == 0:
                for j in range(channels.shape[0]):
                    out[r, j, i // every] = _channel(channels[j], x, aux)
                _flush_tiny(x)
            if i == n_steps:
                break
            for s in range(L.NSTATE):
                xs[s] = x[s] + 0.5 * dt * k1[s]
            rhs(
                xs,
                t + 0.5 * dt,
                p,
                a1,
                b1,
                a2,
                b2,
                mesh_model,
                backlash_model,
                motor_mode,
                motor_const,
                motor_steps,
                load_const,
                load_steps,
                k2,
                scratch,
            )
            for s in range(L.NSTATE):
                xs[s] = x[s] + 0.5 * dt * k2[s]
            rhs(
                xs,
                t + 0.5 * dt,
                p,
                a1,
                b1,
                a2,
                b2,
                mesh_model,
                backlash_model,
                motor_mode,
                motor_const,
                motor_steps,
                load_const,
                load_steps,
                k3,
                scratch,
            )
            for s in range(L.NSTATE):
                xs[s] = x[s] + dt * k3[s]
            rhs(
                xs,
                t + dt,
                p,
                a1,
                b1,
                a2,
                b2,
                mesh_model,
                backlash_model,
                motor_mode,
                motor_const,
                motor_steps,
                load_const,
                load_steps,
                k4,
                scratch,
            )
            for s in range(L.NSTATE):
                x[s] += dt / 6.0 * (k1[s] + 2.0 * k2[s] + 2.0 * k3[s] + k4[s])
        if status[r] == L.OK:
            m[L.DTE_RMS1] = math.sqrt(m[L.DTE_RMS1] / (n_steps + 1))
            m[L.DTE_RMS2] = math.sqrt(m[L.DTE_RMS2] / (n_steps + 1))


@njit(cache=True)
def _flush_tiny(x):
    """Set state components below ``L.TINY`` in magnitude to zero. They are physically
    zero; left alone, a decaying component (a disengaged gear coming to rest) sinks into
    subnormal numbers, on which x86 arithmetic is a hundred times slower."""
    for s in range(L.NSTATE):
        if abs(x[s]) < L.TINY:
            x[s] = 0.0


@njit(cache=True)
def _coefficients(p, ks, kd, share, n_harmonics):
    return fourier_coefficients(p[ks], p[kd], p[share], n_harmonics)


@njit(cache=True)
def _accumulate(m, aux, i, prev1, prev2):
    """Update the running metrics with the mesh state ``aux`` at step ``i``."""
    m[L.DTE_PEAK1] = max(m[L.DTE_PEAK1], abs(aux[0]))
    m[L.DTE_PEAK2] = max(m[L.DTE_PEAK2], abs(aux[1]))
    m[L.DTE_RMS1] += aux[0] * aux[0]
    m[L.DTE_RMS2] += aux[1] * aux[1]
    m[L.FORCE_PEAK1] = max(m[L.FORCE_PEAK1], abs(aux[2]))
    m[L.FORCE_PEAK2] = max(m[L.FORCE_PEAK2], abs(aux[3]))
    if i > 0:
        m[L.LOSSES1] += prev1 != 0.0 and aux[4] == 0.0
        m[L.IMPACTS1] += prev1 == 0.0 and aux[4] != 0.0
        m[L.LOSSES2] += prev2 != 0.0 and aux[5] == 0.0
        m[L.IMPACTS2] += prev2 == 0.0 and aux[5] != 0.0
