"""Dynamics throughput: realization-steps per second of the RK4 ensemble kernel on the
reference drive (backlash on, the paper's torque pulse), next to scipy's DOP853 on the
same equations; numba compile time and cached start-up, each in a fresh process.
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
from tolstack.kernel.ensemble import rhs
from tolstack.simulate import _initial_state

REALIZATIONS = 512
DURATION = 0.05  # s of the torque pulse, with the release inside it
PULSE = dict(off=(0.02, 0.021), duration=DURATION, output_dt=1e-3)
GAP = 20e-6  # m


def kernel_rate(n: int) -> tuple[float, float]:
    """Best of three: realization-steps per second, and seconds per run."""
    train = ts.reference_drive()
    gaps = np.random.default_rng(0).uniform(0.5, 1.5, (n, 2)) * GAP  # teeth on the drive flanks
    exp = ts.TorquePulse(**PULSE)
    ts.simulate(train, exp, gaps[:2], channels=())  # compiled or loaded from cache
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        ds = ts.simulate(train, exp, gaps, gap_position="drive", channels=("theta5",))
        best = min(best, time.perf_counter() - start)
    return n * ds.attrs["steps"] / best, best


def solve_ivp_rate() -> float:
    """RK4-step equivalents per second of DOP853 (rtol 1e-8) on one realization."""
    train = ts.reference_drive()
    exp = ts.TorquePulse(**PULSE)
    p = train.parameters(1)[0]
    p[L.B1 : L.B2 + 1] = GAP
    steps = np.array([[s.t0, s.h0, s.t1, s.h1] for s in exp.load_torque_steps])
    empty = np.zeros((0, 4))
    a = np.zeros(train.fourier_harmonics)
    dx, aux = np.empty(L.NSTATE), np.empty(6)

    def f(t, x):
        rhs(
            x,
            t,
            p,
            a,
            a,
            a,
            a,
            L.MESH_RECTANGULAR,
            L.BACKLASH_DEAD_ZONE,
            L.MOTOR_FIXED,
            0.0,
            empty,
            0.0,
            steps,
            dx,
            aux,
        )
        return dx.copy()

    x0 = _initial_state(p[None, :], np.ones((1, 2)), exp)[0]  # on the drive flanks
    start = time.perf_counter()
    sol = integrate.solve_ivp(f, (0.0, DURATION), x0, method="DOP853", rtol=1e-8, atol=1e-14)
    elapsed = time.perf_counter() - start
    rk4_steps = round(DURATION / train.stable_dt())
    print(f"  solve_ivp DOP853: {sol.nfev:,} right-hand sides, {elapsed:.2f} s for one realization")
    return rk4_steps / elapsed


def startup_times() -> tuple[float, float]:
    """Seconds to the first step in a fresh process: with an empty numba cache (compile)
    and again with the cache it left (cached start-up)."""
    code = (
        "import time; t = time.perf_counter(); import numpy as np, tolstack as ts; "
        "ts.simulate(ts.reference_drive(), ts.TorquePulse(duration=1e-3, output_dt=1e-3), "
        "np.zeros((1, 2)), channels=()); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = [
            float(
                subprocess.run(
                    [sys.executable, "-c", code],
                    env=env,
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout
            )
            for _ in range(2)
        ]
    return runs[0], runs[1]


def main() -> None:
    print(
        f"dynamics, reference drive, backlash on, torque pulse, {numba.get_num_threads()} threads"
    )
    rate, seconds = kernel_rate(REALIZATIONS)
    print(
        f"  tolstack kernel: {rate / 1e6:6.2f} M realization-steps/s "
        f"({REALIZATIONS} realizations in {seconds:.2f} s)"
    )
    ivp = solve_ivp_rate()
    print(
        f"  solve_ivp DOP853: {ivp / 1e6:6.3f} M RK4-step equivalents/s; "
        f"kernel / solve_ivp = {rate / ivp:,.0f}x"
    )
    compile_s, cached_s = startup_times()
    print(
        f"  first call with an empty cache (import + compile): {compile_s:.1f} s; "
        f"cached start-up to the first step: {cached_s:.1f} s"
    )


if __name__ == "__main__":
    main()
