"""Dynamics throughput and memory, from one run (issue: at least 25 M realization-steps/s
on 2 cores, bounded memory).

On the reference drive with backlash on and the paper's torque pulse: realization-steps
per second of the tolstack kernel, of the straightforward per-realization loop
(``plain_kernel.py``) and of scipy's DOP853 (rtol 1e-8) per realization, with their
ratios and the agreement of the two kernels; numba compile time and cached start-up,
each in a fresh process; peak resident memory of 4096 realizations of 3 million steps
keeping 2000 points of 4 channels, against the same with a tenth of the steps.
"""

import os
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np
from scipy import integrate

import tolstack as ts
from tolstack.kernel import layout as L
from tolstack.simulate import _initial_state, _steps

import plain_kernel

REALIZATIONS = 512
PULSE = dict(off=(0.02, 0.021), duration=0.05, output_dt=1e-3)  # s: released inside the run
GAP = 20e-6  # m


def _inputs(n):
    train = ts.reference_drive()
    gaps = np.random.default_rng(0).uniform(0.5, 1.5, (n, 2)) * GAP  # teeth on the drive flanks
    return train, gaps, ts.TorquePulse(**PULSE)


def _best(run, repeats=3):
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        result = run()
        best = min(best, time.perf_counter() - start)
    return best, result


def kernel(n):
    """Realization-steps/s of :func:`tolstack.simulate` and its load-angle traces."""
    train, gaps, exp = _inputs(n)
    ts.simulate(train, exp, gaps[:2], channels=())  # compiled or loaded from the cache
    seconds, ds = _best(
        lambda: ts.simulate(train, exp, gaps, gap_position="drive", channels=("theta5",))
    )
    return n * ds.attrs["steps"] / seconds, ds.theta5.values, ds.attrs["dt"]


def plain(n, dt):
    """Realization-steps/s of the per-realization loop on the same problem."""
    train, gaps, exp = _inputs(n)
    params = train.parameters(n)
    params[:, L.B1 : L.B2 + 1] = gaps
    x0 = _initial_state(params, np.ones((n, 2)), exp)
    every = round(exp.output_dt / dt)
    steps = exp.output_points * every
    out = np.empty((n, exp.output_points + 1))
    load = _steps(exp.load_torque_steps)
    plain_kernel.integrate(x0[:2], params[:2], load, dt, every, every, out[:2])
    seconds, _ = _best(
        lambda: plain_kernel.integrate(x0, params, load, dt, steps, every, out), repeats=1
    )
    return n * steps / seconds, out


def solve_ivp_rate(dt):
    """RK4-step equivalents per second of DOP853 (rtol 1e-8) on one realization."""
    train, gaps, exp = _inputs(1)
    p = train.parameters(1)
    p[:, L.B1 : L.B2 + 1] = GAP
    load = _steps(exp.load_torque_steps)
    dx = np.empty(L.NSTATE)

    def f(t, x):
        plain_kernel.rhs(x, t, p[0], load, dx)
        return dx.copy()

    x0 = _initial_state(p, np.ones((1, 2)), exp)[0]
    start = time.perf_counter()
    sol = integrate.solve_ivp(f, (0.0, exp.duration), x0, method="DOP853", rtol=1e-8, atol=1e-14)
    elapsed = time.perf_counter() - start
    return round(exp.duration / dt) / elapsed, sol.nfev


def _fresh_process(code, env=None):
    return subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    ).stdout.split()


def startup_times():
    """Seconds to the first step in a fresh process with an empty numba cache (import and
    compile) and again with the cache it left."""
    code = (
        "import time; t = time.perf_counter(); import numpy as np, tolstack as ts; "
        "ts.simulate(ts.reference_drive(), ts.TorquePulse(duration=1e-3, output_dt=1e-3), "
        "np.zeros((1, 2)), channels=()); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        return [float(_fresh_process(code, env)[0]) for _ in range(2)]


def peak_memory(steps):
    """Peak resident MiB and seconds of 4096 realizations of ``steps`` RK4 steps keeping
    2000 output points of 4 channels, in a fresh process."""
    code = f"""
import resource, time, numpy as np, tolstack as ts
train = ts.reference_drive()
out_dt = {steps // 2000} * train.stable_dt()
exp = ts.TorquePulse(duration=2000 * out_dt, output_dt=out_dt, off=(1000 * out_dt, 1001 * out_dt))
gaps = np.random.default_rng(0).uniform(0.5, 1.5, (4096, 2)) * {GAP}
t = time.perf_counter()
ds = ts.simulate(train, exp, gaps, channels=("theta5", "omega5", "delta1", "delta2"))
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, time.perf_counter() - t,
      ds.attrs["steps"])
"""
    mib, seconds, done = _fresh_process(code)
    return float(mib), float(seconds), int(done)


def main():
    print(
        f"dynamics, reference drive, backlash on, torque pulse; {numba.get_num_threads()} "
        f"threads, {os.cpu_count()} cores"
    )
    rate, theta, dt = kernel(REALIZATIONS)
    plain_rate, plain_theta = plain(REALIZATIONS, dt)
    ivp, nfev = solve_ivp_rate(dt)
    agreement = np.abs(theta - plain_theta).max() / np.abs(plain_theta).max()
    print(
        f"  tolstack kernel      {rate / 1e6:8.2f} M realization-steps/s ({REALIZATIONS} "
        f"realizations)"
    )
    print(
        f"  plain per-realization{plain_rate / 1e6:8.2f} M realization-steps/s "
        f"(kernel {rate / plain_rate:.1f}x)"
    )
    print(
        f"  solve_ivp DOP853     {ivp / 1e6:8.3f} M RK4-step equivalents/s per realization "
        f"({nfev:,} right-hand sides; kernel {rate / ivp:,.0f}x)"
    )
    print(f"  kernel vs plain: max relative difference of the load angle {agreement:.1e}")
    compile_s, cached_s = startup_times()
    print(
        f"  fresh process, empty cache (import + compile) to the first step: {compile_s:.1f} s;"
        f" cached start-up: {cached_s:.1f} s"
    )
    for steps in (300_000, 3_000_000):
        mib, seconds, done = peak_memory(steps)
        print(
            f"  4096 realizations x {done:,} steps, 2000 points x 4 channels kept: peak "
            f"{mib:,.0f} MiB resident, {seconds:.0f} s ({4096 * done / seconds / 1e6:.1f} M/s)"
        )


if __name__ == "__main__":
    main()
