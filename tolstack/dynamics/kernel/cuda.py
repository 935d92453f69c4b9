"""The ensemble's RK4 on a CUDA GPU: one realization a thread, FP64 throughout.

The same equations, steps, metrics, channels and status as
:func:`tolstack.dynamics.kernel.ensemble.integrate`, with the same arguments, for
``backend="cuda"``. Imported only for that backend (numba-cuda, the ``cuda`` extra).

What is shared with the CPU kernel, and what is not:

- the layout (:mod:`.layout`): every index is read by name from ``parameters(n)``,
  ``metrics(n)``, ``channels(n)`` and the switches, as the CPU kernel reads them;
- the scalar laws, compiled for the GPU from the CPU kernel's own functions: the mesh
  stiffness and force laws of :mod:`.mesh` and its runout terms (with their arithmetic
  ``cos_sin``), the law of the step and the arithmetic ``tanh`` with its saturation test
  of :mod:`.friction`, the Adams STEP sums of :mod:`.excitation` (numba-cuda
  compiles a CPU ``njit`` function called from a CUDA function for the GPU); the
  Fourier coefficients are computed on the host by :func:`.mesh.fourier_coefficients`
  itself;
- the map of channels to the values output is the CPU kernel's (:func:`.record.row`);
- the right-hand side's sums, the RK4 stages, the running metrics and the output
  step's checks are written twice, here one realization at a time and in
  :mod:`.ensemble` sixteen lanes at a time, since the CPU's layout is what makes it
  fast; both do the same operations in the same order, and tests/test_cuda.py holds
  them to round-off on every channel and metric (under numba's CUDA simulator,
  ``NUMBA_ENABLE_CUDASIM=1``, where no GPU is at hand).

A change to the model ports in a few lines: a new parameter block of
:func:`.layout.parameters` is read here by its name, ``p[P.name + k, i]``; a new scalar
law in :mod:`.mesh` (or :mod:`.friction`) is compiled for the GPU as the others below,
``_law = _on_the_gpu(law)``, and called where :func:`.equations.rhs` calls it;
tests/cuda_cases.py then holds the two kernels together with the new terms switched on.

Each stage count compiles a kernel of its own (:func:`kernel`), in which the layout's
indices are constants. Arrays live on the device transposed, a realization per column,
so that the threads of a warp read and write neighbouring addresses.
"""

import functools
import math
import types

import numpy as np
from numba import config, cuda, float64, njit

from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.excitation import step_sum
from tolstack.dynamics.kernel.friction import coulomb_in_step, saturated, tanh
from tolstack.dynamics.kernel.mesh import (
    cos_sin,
    dead_zone_force,
    fourier_coefficients,
    linear_force,
    mean_stiffness,
    moving_dead_zone_force,
    rectangular_stiffness,
    runout_terms,
)
from tolstack.dynamics.kernel.record import row as _row
from tolstack.dynamics.kernel.workspace import _rows

THREADS = 128  # threads a block
RK4_C = (0.0, 0.5, 0.5, 1.0)  # the nodes of the classical tableau, as in .ensemble
RK4_B = (1.0, 2.0, 2.0, 1.0)  # its weights times 6

# numba-cuda has no np.floor; its math.floor of a float64 is the float64 floor
_NUMPY_ON_THE_GPU = types.ModuleType("numpy_on_the_gpu")
_NUMPY_ON_THE_GPU.floor = math.floor


def _on_the_gpu(function, **names):
    """A CUDA device function from the Python source of the CPU kernel's ``function``,
    with the global ``names`` replaced (none under the simulator, which runs the
    source as Python)."""
    source = function.py_func
    if names and not config.ENABLE_CUDASIM:
        scope = {**source.__globals__, **names}
        source = types.FunctionType(source.__code__, scope, source.__name__)
    return cuda.jit(device=True)(source)


_rectangular_stiffness = _on_the_gpu(rectangular_stiffness, np=_NUMPY_ON_THE_GPU)
_dead_zone_force = _on_the_gpu(dead_zone_force)
_linear_force = _on_the_gpu(linear_force)
_mean_stiffness = _on_the_gpu(mean_stiffness)
_moving_dead_zone_force = _on_the_gpu(moving_dead_zone_force)
_runout_terms = _on_the_gpu(runout_terms, cos_sin=_on_the_gpu(cos_sin, np=_NUMPY_ON_THE_GPU))
_tanh = _on_the_gpu(tanh)
_saturated = _on_the_gpu(saturated)
_coulomb_in_step = _on_the_gpu(coulomb_in_step)
_step_sum = _on_the_gpu(step_sum)


@njit(cache=True, error_model="numpy")
def fourier_table(params, ks, kd, share, stages, n_harmonics):
    """The Fourier coefficients ``a_s, b_s`` of every realization's meshes, shape
    ``(2 stages n_harmonics, r)``: rows ``2 s H + m`` and ``(2 s + 1) H + m`` as the
    CPU workspace's ``fourier`` rows (:func:`.mesh.fourier_coefficients`, the same
    numbers); ``ks, kd, share`` the first index of their blocks in ``params``."""
    n = params.shape[0]
    table = np.empty((2 * stages * n_harmonics, n))
    for r in range(n):
        for s in range(stages):
            a, b = fourier_coefficients(
                params[r, ks + s], params[r, kd + s], params[r, share + s], n_harmonics
            )
            for m in range(n_harmonics):
                table[2 * s * n_harmonics + m, r] = a[m]
                table[(2 * s + 1) * n_harmonics + m, r] = b[m]
    return table


def sources(stages, channels):
    """Where each channel code of :func:`.layout.channels` is read at an output step: an
    index ``k >= 0`` of the state, or ``-1 - k`` for row ``k`` of the mesh state
    (deflections, forces, contacts), from the CPU kernel's own map of channels to its
    workspace rows (:func:`.record.row`)."""
    X = _rows(len(stages))
    found = []
    for c in channels:
        row = _row(stages, c)
        found.append(row - X.state if row < X.state + X.state_size else -1 - (row - X.aux))
    return np.array(found, np.int64)


@functools.cache
def kernel(stages):
    """The CUDA kernel of an ``stages``-stage train (compiled on its first launch)."""
    P, M = L.parameters(stages), L.metrics(stages)
    ns, rot, dof = stages, L.rotations(stages), L.degrees_of_freedom(stages)
    size = L.state_size(stages)
    n_metrics, n_aux, shafts = M.size, 3 * stages, stages + 1  # constants, not sums: sizes

    @cuda.jit(device=True)
    def rhs(
        p,
        i,
        r,
        fourier,
        x,
        slope,
        aux,
        torque,
        friction,
        load,
        motor,
        mesh,
        harmonics,
        gap,
        drive,
        eccentric,
        inverse_step,
    ):
        """``dX/dt`` at ``x`` into ``slope`` and each mesh's deflection, force and
        contact into ``aux``: the equations of :func:`.equations.rhs` (events not
        located), in its order;
        ``eccentric`` whether the gears' runout enters, ``inverse_step`` ``1 / h`` [1/s]
        for the law of the step."""
        torque_motor = drive == L.MOTOR_TORQUE
        smoothed = p[P.ws, i] > 0.0  # the tanh law, else the law of the step
        for k in range(rot):  # the smoothed sign of every rotation with Coulomb friction
            w, ws = x[dof + k], p[P.ws, i]
            if smoothed and p[P.tc + k, i] != 0.0 and (k > 0 or torque_motor):
                friction[k] = math.copysign(1.0, w) if _saturated(w, ws) else _tanh(w / ws)
        for k in range(dof):
            slope[k] = x[dof + k]
        for s in range(ns):
            tp, yp = 2 * s + 1, rot + 2 * s  # the pinion's rotation and centre
            rb_p, rb_w = p[P.rb + 2 * s, i], p[P.rb + 2 * s + 1, i]
            delta = rb_p * x[tp] - rb_w * x[tp + 1] - x[yp] + x[yp + 1]
            rate = rb_p * x[dof + tp] - rb_w * x[dof + tp + 1] - x[dof + yp] + x[dof + yp + 1]
            k_s, k_d, share = p[P.ks + s, i], p[P.kd + s, i], p[P.share + s, i]
            phase = p[P.zp + s, i] * x[tp]
            if mesh == L.MESH_RECTANGULAR:
                k = _rectangular_stiffness(phase, k_s, k_d, share)
            else:
                k = _mean_stiffness(k_s, k_d, share)
                if mesh == L.MESH_FOURIER:
                    first = 2 * s * harmonics
                    for m in range(harmonics):
                        k += fourier[first + m, i] * math.cos((m + 1) * phase)
                        k += fourier[first + harmonics + m, i] * math.sin((m + 1) * phase)
            c = p[P.ct + s, i]
            if eccentric:
                g = 2 * s
                w, dw, v, dv = _runout_terms(
                    x[tp] + p[P.phase + g, i],
                    x[tp + 1] + p[P.phase + g + 1, i],
                    x[dof + tp],
                    x[dof + tp + 1],
                    p[P.widen + g, i],
                    p[P.widen + g + 1, i],
                    p[P.shift + g, i],
                    p[P.shift + g + 1, i],
                )
                if gap == L.BACKLASH_DEAD_ZONE:
                    f, contact = _moving_dead_zone_force(
                        delta + v, rate + dv, k, c, p[P.b + s, i] + w, dw
                    )
                else:
                    f, contact = _linear_force(delta + v - w, rate + dv - dw, k, c)
            elif gap == L.BACKLASH_DEAD_ZONE:
                f, contact = _dead_zone_force(delta, rate, k, c, p[P.b + s, i])
            else:
                f, contact = _linear_force(delta, rate, k, c)
            aux[s], aux[ns + s], aux[2 * ns + s] = delta, f, contact
        for j in range(ns + 1):
            a = 2 * j
            torque[j] = p[P.k + j, i] * (x[a] - x[a + 1]) + p[P.c + j, i] * (
                x[dof + a] - x[dof + a + 1]
            )
        slope[dof] = (motor - torque[0] - p[P.cv, i] * x[dof]) * r[0] if torque_motor else 0.0
        for s in range(ns):
            g = 2 * s + 1  # the pinion's rotation; the wheel's is g + 1
            f = aux[ns + s]
            slope[dof + g] = (torque[s] - p[P.rb + g - 1, i] * f - p[P.cv + g, i] * x[dof + g]) * r[
                g
            ]
            slope[dof + g + 1] = (
                -torque[s + 1] + p[P.rb + g, i] * f - p[P.cv + g + 1, i] * x[dof + g + 1]
            ) * r[g + 1]
        slope[dof + rot - 1] = (torque[ns] - load - p[P.cv + rot - 1, i] * x[dof + rot - 1]) * r[
            rot - 1
        ]
        for g in range(2 * ns):
            sign = 1.0 if g % 2 == 0 else -1.0
            slope[dof + rot + g] = (
                -p[P.ky + g, i] * x[rot + g]
                - p[P.cy + g, i] * x[dof + rot + g]
                + sign * aux[ns + g // 2]
            ) * r[rot + g]
        for k in range(rot):
            if p[P.tc + k, i] != 0.0 and (k > 0 or torque_motor):
                if smoothed:
                    slope[dof + k] -= p[P.tc + k, i] * friction[k] * r[k]
                else:
                    a = slope[dof + k]  # every torque but the Coulomb friction's
                    slope[dof + k] = a - _coulomb_in_step(
                        x[dof + k], a, p[P.tc + k, i] * r[k], inverse_step
                    )

    @cuda.jit
    def integrate(
        x0,
        p,
        fourier,
        mesh,
        harmonics,
        gap,
        drive,
        eccentric,
        motor_const,
        motor_steps,
        load_const,
        load_steps,
        dt,
        n_steps,
        every,
        rows,
        out,
        metrics,
        status,
    ):
        """One realization a thread (column ``i`` of ``x0`` and ``p``); ``rows`` the
        :func:`sources` of the kept channels, ``out`` shape ``(C, points, r)``,
        ``metrics`` ``(metrics(n).size, r)``."""
        i = cuda.grid(1)
        if i >= x0.shape[1]:
            return
        state = cuda.local.array(size, float64)
        x = cuda.local.array(size, float64)  # the input of the current RK4 stage
        slope = cuda.local.array(size, float64)
        slope_sum = cuda.local.array(size, float64)
        aux = cuda.local.array(n_aux, float64)
        r = cuda.local.array(dof, float64)  # reciprocal inertias, then masses
        metric = cuda.local.array(n_metrics, float64)
        prev = cuda.local.array(ns, float64)  # each mesh's contact at the last step
        torque = cuda.local.array(shafts, float64)
        friction = cuda.local.array(rot, float64)
        for k in range(size):
            state[k] = x0[k, i]
            x[k] = state[k]
        for k in range(rot):
            r[k] = 1.0 / p[P.j + k, i]
        for k in range(2 * ns):
            r[rot + k] = 1.0 / p[P.m + k, i]
        for k in range(n_metrics):
            metric[k] = 0.0
        for s in range(ns):
            prev[s] = 0.0
        failed = L.OK
        for step in range(n_steps + 1):
            t = step * dt
            for s in range(4):
                at = t + RK4_C[s] * dt
                load = _step_sum(at, load_const, load_steps)
                motor = _step_sum(at, motor_const, motor_steps)
                rhs(
                    p,
                    i,
                    r,
                    fourier,
                    x,
                    slope,
                    aux,
                    torque,
                    friction,
                    load,
                    motor,
                    mesh,
                    harmonics,
                    gap,
                    drive,
                    eccentric,
                    1.0 / dt,
                )
                if s == 0:
                    later = 1.0 if step > 0 else 0.0
                    for g in range(ns):
                        d, f = aux[g], aux[ns + g]
                        now, before = aux[2 * ns + g], prev[g]
                        metric[M.dte_peak + g] = max(metric[M.dte_peak + g], abs(d))
                        metric[M.dte_rms + g] += d * d
                        metric[M.force_peak + g] = max(metric[M.force_peak + g], abs(f))
                        lost = 1.0 if before != 0.0 and now == 0.0 else 0.0
                        closed = 1.0 if before == 0.0 and now != 0.0 else 0.0
                        metric[M.losses + g] += later * lost
                        metric[M.impacts + g] += later * closed
                        prev[g] = now
                    if step % every == 0:
                        if failed == L.OK:
                            total = 0.0
                            for k in range(size):
                                total += state[k]
                            if not math.isfinite(total):
                                failed = L.NON_FINITE
                            else:
                                for g in range(ns):
                                    if abs(aux[g]) > L.DIVERGED_DEFLECTION:
                                        failed = L.DIVERGED
                        for j in range(rows.shape[0]):
                            k = rows[j]
                            value = state[k] if k >= 0 else aux[-1 - k]
                            out[j, step // every, i] = np.nan if failed != L.OK else value
                    if step == n_steps:
                        break
                if s < 3:
                    h, weight = RK4_C[s + 1] * dt, RK4_B[s]
                    for k in range(size):
                        slope_sum[k] = slope[k] if s == 0 else slope_sum[k] + weight * slope[k]
                        x[k] = state[k] + h * slope[k]
                else:
                    sixth = dt / 6.0
                    for k in range(size):
                        y = state[k] + sixth * (slope_sum[k] + RK4_B[3] * slope[k])
                        y = 0.0 if abs(y) < L.TINY else y
                        state[k] = y
                        x[k] = y
        status[i] = failed
        for k in range(n_metrics):
            metrics[k, i] = np.nan if failed != L.OK else metric[k]
        if failed == L.OK:
            for g in range(ns):
                metrics[M.dte_rms + g, i] = math.sqrt(metric[M.dte_rms + g] / (n_steps + 1))
        else:
            for j in range(out.shape[0]):
                for k in range(out.shape[1]):
                    out[j, k, i] = np.nan

    return integrate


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
    """:func:`tolstack.dynamics.kernel.ensemble.integrate` on the GPU: the same
    arguments (``stages`` the tuple ``tuple(range(n))``), ``out``, ``metrics`` and
    ``status`` written in place; ``located`` must be ``()``: the GPU kernel takes each
    RK stage's force law at its state and does not locate the mesh events
    (:func:`tolstack.dynamics.simulate.simulate` refuses it before any work)."""
    if len(located):
        raise ValueError("the CUDA kernel does not locate the mesh events inside the step.")
    n, ns = x0.shape[0], len(stages)
    if n == 0:
        return
    P = L.parameters(ns)
    params = np.ascontiguousarray(params, dtype=np.float64)
    fourier = np.zeros((1, n))
    if mesh_model == L.MESH_FOURIER:
        fourier = fourier_table(params, P.ks, P.kd, P.share, ns, n_harmonics)
    device_out = cuda.device_array((len(channels), out.shape[2], n))
    device_metrics = cuda.device_array((L.metrics(ns).size, n))
    device_status = cuda.device_array(n, np.int8)
    kernel(ns)[(n + THREADS - 1) // THREADS, THREADS](
        cuda.to_device(np.ascontiguousarray(x0.T)),
        cuda.to_device(np.ascontiguousarray(params.T)),
        cuda.to_device(fourier),
        int(mesh_model),
        int(n_harmonics),
        int(backlash_model),
        int(motor_mode),
        1 if len(eccentric) else 0,
        float(motor_const),
        cuda.to_device(np.ascontiguousarray(motor_steps, dtype=np.float64)),
        float(load_const),
        cuda.to_device(np.ascontiguousarray(load_steps, dtype=np.float64)),
        float(dt),
        int(n_steps),
        int(every),
        cuda.to_device(sources(stages, channels)),
        device_out,
        device_metrics,
        device_status,
    )
    out[...] = device_out.copy_to_host().transpose(2, 0, 1)
    metrics[...] = device_metrics.copy_to_host().T
    status[...] = device_status.copy_to_host()
