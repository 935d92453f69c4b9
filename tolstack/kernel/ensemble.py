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

with shaft friction ``Tf_i = cv_i w_i + Tc_i tanh(w_i / w_s)``.

Layout: realizations are processed in chunks of ``lanes`` side by side (structure of
arrays: every state and parameter is a row of ``lanes`` values), one chunk per
``prange`` iteration for the whole time loop, so the innermost loops run over lanes and
vectorise. Every lane sees exactly the same floating-point operations whatever the
chunk width, its position in the chunk or the thread that runs it: results are
bit-identical for any ``lanes``, thread count or order of realizations (``lanes=1`` is
the plain one-realization-per-iteration loop).
"""

import math

import numpy as np
from numba import njit, prange

from tolstack.kernel import layout as L
from tolstack.kernel.excitation import step_sum
from tolstack.kernel.mesh import TWO_PI, force, fourier_coefficients

LANES = 16  # realizations side by side


@njit(cache=True, error_model="numpy")
def _prepare(params, lo, lanes, n_harmonics):
    """Chunk parameters ``P`` (NPARAM, lanes), reciprocal inertias/masses ``R``
    (10, lanes), Fourier coefficients (n_harmonics, lanes) x 4, and which shafts have
    Coulomb friction. Lanes past the end repeat the last realization."""
    n = params.shape[0]
    P = np.empty((L.NPARAM, lanes))
    for ln in range(lanes):
        r = min(lo + ln, n - 1)
        for i in range(L.NPARAM):
            P[i, ln] = params[r, i]
    R = np.empty((L.NDOF, lanes))
    for ln in range(lanes):
        for i in range(6):
            R[i, ln] = 1.0 / P[L.J0 + i, ln]
        for i in range(4):
            R[6 + i, ln] = 1.0 / P[L.M1 + i, ln]
    A1 = np.empty((n_harmonics, lanes))
    B1 = np.empty((n_harmonics, lanes))
    A2 = np.empty((n_harmonics, lanes))
    B2 = np.empty((n_harmonics, lanes))
    for ln in range(lanes):
        a, b = fourier_coefficients(P[L.KS1, ln], P[L.KD1, ln], P[L.SHARE1, ln], n_harmonics)
        A1[:, ln], B1[:, ln] = a, b
        a, b = fourier_coefficients(P[L.KS2, ln], P[L.KD2, ln], P[L.SHARE2, ln], n_harmonics)
        A2[:, ln], B2[:, ln] = a, b
    coulomb = np.zeros(6, dtype=np.bool_)
    for i in range(6):
        for ln in range(lanes):
            coulomb[i] |= P[L.TC0 + i, ln] != 0.0
    return P, R, A1, B1, A2, B2, coulomb


@njit(cache=True, error_model="numpy")
def _stiffness(phase, ks, kd, share, model, A, B, ln):
    """Mesh stiffness [N/m] of lane ``ln`` at mesh phase ``z theta`` [rad] (MODEL.md §2):
    rectangular single/double contact wave, its Fourier series, or the constant mean."""
    mean = ks + share * (kd - ks)
    if model == L.MESH_CONSTANT:
        return mean
    if model == L.MESH_FOURIER:
        k = mean
        for m in range(A.shape[0]):
            k += A[m, ln] * math.cos((m + 1) * phase) + B[m, ln] * math.sin((m + 1) * phase)
        return k
    u = phase / TWO_PI
    u -= math.floor(u)
    return kd if u < share else ks


@njit(cache=True, error_model="numpy")
def rhs(
    X,
    P,
    R,
    A1,
    B1,
    A2,
    B2,
    coulomb,
    load_torque,
    motor_torque,
    mesh_model,
    backlash_model,
    motor_mode,
    D,
    AUX,
):
    """Write ``dX/dt`` of the chunk state ``X`` (20, lanes) into ``D``; write
    ``delta1, delta2, F1, F2, contact1, contact2`` into ``AUX`` (6, lanes).

    ``load_torque``, ``motor_torque`` [N m] are this stage's excitation values.
    """
    for ln in range(X.shape[1]):
        th0, th1, th2, th3, th4, th5 = X[0, ln], X[1, ln], X[2, ln], X[3, ln], X[4, ln], X[5, ln]
        y1, y2, y3, y4 = X[6, ln], X[7, ln], X[8, ln], X[9, ln]
        w0, w1, w2, w3, w4, w5 = X[10, ln], X[11, ln], X[12, ln], X[13, ln], X[14, ln], X[15, ln]
        u1, u2, u3, u4 = X[16, ln], X[17, ln], X[18, ln], X[19, ln]
        rb1, rb2, rb3, rb4 = P[L.RB1, ln], P[L.RB2, ln], P[L.RB3, ln], P[L.RB4, ln]

        d1 = rb1 * th1 - rb2 * th2 - y1 + y2
        d2 = rb3 * th3 - rb4 * th4 - y3 + y4
        dd1 = rb1 * w1 - rb2 * w2 - u1 + u2
        dd2 = rb3 * w3 - rb4 * w4 - u3 + u4
        k_1 = _stiffness(
            P[L.ZP1, ln] * th1, P[L.KS1, ln], P[L.KD1, ln], P[L.SHARE1, ln], mesh_model, A1, B1, ln
        )
        k_2 = _stiffness(
            P[L.ZP2, ln] * th3, P[L.KS2, ln], P[L.KD2, ln], P[L.SHARE2, ln], mesh_model, A2, B2, ln
        )
        f1, s1 = force(
            d1, dd1, k_1, P[L.CT1, ln], P[L.B1, ln], th1, 2.0 * P[L.B1, ln] / rb1, backlash_model
        )
        f2, s2 = force(
            d2, dd2, k_2, P[L.CT2, ln], P[L.B2, ln], th3, 2.0 * P[L.B2, ln] / rb3, backlash_model
        )

        t01 = P[L.K1, ln] * (th0 - th1) + P[L.C1, ln] * (w0 - w1)
        t23 = P[L.K2, ln] * (th2 - th3) + P[L.C2, ln] * (w2 - w3)
        t45 = P[L.K3, ln] * (th4 - th5) + P[L.C3, ln] * (w4 - w5)
        tf0 = P[L.CV0, ln] * w0
        tf1 = P[L.CV0 + 1, ln] * w1
        tf2 = P[L.CV0 + 2, ln] * w2
        tf3 = P[L.CV0 + 3, ln] * w3
        tf4 = P[L.CV0 + 4, ln] * w4
        tf5 = P[L.CV0 + 5, ln] * w5

        for i in range(L.NDOF):
            D[i, ln] = X[L.NDOF + i, ln]
        if motor_mode == L.MOTOR_TORQUE:
            D[10, ln] = (motor_torque - t01 - tf0) * R[0, ln]
        else:
            D[10, ln] = 0.0
        D[11, ln] = (t01 - rb1 * f1 - tf1) * R[1, ln]
        D[12, ln] = (-t23 + rb2 * f1 - tf2) * R[2, ln]
        D[13, ln] = (t23 - rb3 * f2 - tf3) * R[3, ln]
        D[14, ln] = (-t45 + rb4 * f2 - tf4) * R[4, ln]
        D[15, ln] = (t45 - load_torque - tf5) * R[5, ln]
        D[16, ln] = (-P[L.KY1, ln] * y1 - P[L.CY1, ln] * u1 + f1) * R[6, ln]
        D[17, ln] = (-P[L.KY2, ln] * y2 - P[L.CY2, ln] * u2 - f1) * R[7, ln]
        D[18, ln] = (-P[L.KY3, ln] * y3 - P[L.CY3, ln] * u3 + f2) * R[8, ln]
        D[19, ln] = (-P[L.KY4, ln] * y4 - P[L.CY4, ln] * u4 - f2) * R[9, ln]
        AUX[0, ln], AUX[1, ln], AUX[2, ln] = d1, d2, f1
        AUX[3, ln], AUX[4, ln], AUX[5, ln] = f2, s1, s2
    for i in range(6):
        if coulomb[i]:
            for ln in range(X.shape[1]):
                D[10 + i, ln] -= (
                    P[L.TC0 + i, ln] * math.tanh(X[10 + i, ln] / P[L.WS, ln]) * R[i, ln]
                )


@njit(cache=True, error_model="numpy")
def _axpy(Y, X, a, K):
    """``Y = X + a K`` over a chunk (20, lanes)."""
    for s in range(Y.shape[0]):
        for ln in range(Y.shape[1]):
            Y[s, ln] = X[s, ln] + a * K[s, ln]


@njit(cache=True, error_model="numpy")
def _chunk(
    x0,
    params,
    lo,
    lanes,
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
    n = x0.shape[0]
    width = min(lanes, n - lo)
    P, R, A1, B1, A2, B2, coulomb = _prepare(params, lo, lanes, n_harmonics)
    X = np.empty((L.NSTATE, lanes))
    for ln in range(lanes):
        X[:, ln] = x0[min(lo + ln, n - 1)]
    XS = np.empty_like(X)
    K1 = np.empty_like(X)
    K2 = np.empty_like(X)
    K3 = np.empty_like(X)
    K4 = np.empty_like(X)
    AUX = np.empty((6, lanes))
    SCRATCH = np.empty((6, lanes))
    M = np.zeros((L.NMETRIC, lanes))
    PREV = np.zeros((2, lanes))
    failed = np.zeros(lanes, dtype=np.int8)
    half = 0.5 * dt
    for i in range(n_steps + 1):
        t = i * dt
        tl0 = step_sum(t, load_const, load_steps)
        tm0 = step_sum(t, motor_const, motor_steps)
        rhs(
            X,
            P,
            R,
            A1,
            B1,
            A2,
            B2,
            coulomb,
            tl0,
            tm0,
            mesh_model,
            backlash_model,
            motor_mode,
            K1,
            AUX,
        )
        _accumulate(M, AUX, PREV, i)
        if i % every == 0:
            _output(X, AUX, failed, channels, out, lo, width, i // every)
        if i == n_steps:
            break
        tl1 = step_sum(t + half, load_const, load_steps)
        tm1 = step_sum(t + half, motor_const, motor_steps)
        tl2 = step_sum(t + dt, load_const, load_steps)
        tm2 = step_sum(t + dt, motor_const, motor_steps)
        _axpy(XS, X, half, K1)
        rhs(
            XS,
            P,
            R,
            A1,
            B1,
            A2,
            B2,
            coulomb,
            tl1,
            tm1,
            mesh_model,
            backlash_model,
            motor_mode,
            K2,
            SCRATCH,
        )
        _axpy(XS, X, half, K2)
        rhs(
            XS,
            P,
            R,
            A1,
            B1,
            A2,
            B2,
            coulomb,
            tl1,
            tm1,
            mesh_model,
            backlash_model,
            motor_mode,
            K3,
            SCRATCH,
        )
        _axpy(XS, X, dt, K3)
        rhs(
            XS,
            P,
            R,
            A1,
            B1,
            A2,
            B2,
            coulomb,
            tl2,
            tm2,
            mesh_model,
            backlash_model,
            motor_mode,
            K4,
            SCRATCH,
        )
        sixth = dt / 6.0
        for s in range(L.NSTATE):
            for ln in range(lanes):
                X[s, ln] += sixth * (K1[s, ln] + 2.0 * K2[s, ln] + 2.0 * K3[s, ln] + K4[s, ln])
    for ln in range(width):
        status[lo + ln] = failed[ln]
        for k in range(L.NMETRIC):
            metrics[lo + ln, k] = np.nan if failed[ln] else M[k, ln]
        if not failed[ln]:
            metrics[lo + ln, L.DTE_RMS1] = math.sqrt(M[L.DTE_RMS1, ln] / (n_steps + 1))
            metrics[lo + ln, L.DTE_RMS2] = math.sqrt(M[L.DTE_RMS2, ln] / (n_steps + 1))


@njit(cache=True, error_model="numpy")
def _output(X, AUX, failed, channels, out, lo, width, k):
    """At an output step: check each lane, write its channels (NaN once failed) and
    flush its tiny state components."""
    for ln in range(width):
        if failed[ln] == L.OK:
            total = 0.0
            for s in range(L.NSTATE):
                total += X[s, ln]
            if not math.isfinite(total):
                failed[ln] = L.NON_FINITE
            elif abs(AUX[0, ln]) > L.DIVERGED_DEFLECTION or abs(AUX[1, ln]) > L.DIVERGED_DEFLECTION:
                failed[ln] = L.DIVERGED
        for j in range(channels.shape[0]):
            out[lo + ln, j, k] = np.nan if failed[ln] else _channel(channels[j], X, AUX, ln)
    for s in range(L.NSTATE):
        for ln in range(X.shape[1]):
            if abs(X[s, ln]) < L.TINY:
                X[s, ln] = 0.0


@njit(cache=True, error_model="numpy")
def _channel(c, X, AUX, ln):
    if c < L.CH_Y:
        return X[c, ln] if c < L.CH_SPEED else X[L.NDOF + c - L.CH_SPEED, ln]
    if c < L.CH_DELTA1:
        return X[L.Y1 + c - L.CH_Y, ln] if c < L.CH_YDOT else X[L.NDOF + L.Y1 + c - L.CH_YDOT, ln]
    return AUX[c - L.CH_DELTA1, ln]


@njit(cache=True, error_model="numpy")
def _accumulate(M, AUX, PREV, i):
    """Update the running metrics with the mesh state ``AUX`` at step ``i``.

    State components below ``L.TINY`` are flushed to zero at output steps: they are
    physically zero, and a decaying one (a disengaged gear coming to rest) would sink
    into subnormal numbers, on which x86 arithmetic is a hundred times slower."""
    for ln in range(M.shape[1]):
        M[L.DTE_PEAK1, ln] = max(M[L.DTE_PEAK1, ln], abs(AUX[0, ln]))
        M[L.DTE_PEAK2, ln] = max(M[L.DTE_PEAK2, ln], abs(AUX[1, ln]))
        M[L.DTE_RMS1, ln] += AUX[0, ln] * AUX[0, ln]
        M[L.DTE_RMS2, ln] += AUX[1, ln] * AUX[1, ln]
        M[L.FORCE_PEAK1, ln] = max(M[L.FORCE_PEAK1, ln], abs(AUX[2, ln]))
        M[L.FORCE_PEAK2, ln] = max(M[L.FORCE_PEAK2, ln], abs(AUX[3, ln]))
        if i > 0:
            M[L.LOSSES1, ln] += 1.0 if PREV[0, ln] != 0.0 and AUX[4, ln] == 0.0 else 0.0
            M[L.IMPACTS1, ln] += 1.0 if PREV[0, ln] == 0.0 and AUX[4, ln] != 0.0 else 0.0
            M[L.LOSSES2, ln] += 1.0 if PREV[1, ln] != 0.0 and AUX[5, ln] == 0.0 else 0.0
            M[L.IMPACTS2, ln] += 1.0 if PREV[1, ln] == 0.0 and AUX[5, ln] != 0.0 else 0.0
        PREV[0, ln] = AUX[4, ln]
        PREV[1, ln] = AUX[5, ln]


@njit(parallel=True, cache=True, error_model="numpy")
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
    lanes=LANES,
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
        Decimated traces, written in place (NaN from the output point where a failure
        is found).
    metrics : ndarray, shape (n, NMETRIC)
        Running metrics over every step, written in place (NaN after a failure).
    status : ndarray of int8, shape (n,)
        ``OK``, ``NON_FINITE`` or ``DIVERGED``, checked at output steps.
    lanes : int
        Realizations side by side in one chunk.
    """
    n = x0.shape[0]
    for c in prange((n + lanes - 1) // lanes):
        _chunk(
            x0,
            params,
            c * lanes,
            lanes,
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
        )
