"""Dynamics throughput and memory, from one run (issue: at least 25 M realization-steps/s
on 2 cores, bounded memory).

On the reference drive with backlash on and the paper's torque pulse: realization-steps
per second of the tolstack kernel, of the straightforward per-realization loop
(``plain_kernel.py``) and of scipy's DOP853 (rtol 1e-8) per realization, with their
ratios and the agreement of the two kernels; numba compile time and cached start-up,
each in a fresh process; peak resident memory of 1024 realizations of 200,000 steps
keeping 2000 points of 4 channels, against the same with a tenth of the steps (the same
peak shows that memory does not grow with the steps).

Against the hand-written C version (``c_kernel.c`` through ``c_reference.py``, gcc
``-O3 -march=native -ffast-math``, OpenMP over the same threads) when gcc is present:
tolstack's kernel on the same arrays, 15 pairs of calls back to back (the side that goes
first alternating), and the median of the pairs' ratios is printed, with
``ts.simulate``'s rate on the same problem beside it.
The fraction of the machine's FP64 peak takes ``FLOPS_PER_STEP`` flops per
realization-step and a peak of 2 FMA units x the vector width (8 doubles with AVX-512,
4 with AVX2) x 2 flops per cycle and core, at the clock /proc/cpuinfo gives.
"""

# isort: off
import tolstack as ts  # before numba: it sets numba's vectoriser and CPU options (__init__)

# isort: on
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from scipy import integrate

from tolstack.dynamics.kernel_run import initial_state, torque_steps
from tolstack.study.file.load import load_study

import plain_kernel
from plain_kernel import L

REALIZATIONS = 512
# flops of one RK4 step of one realization on this problem, counted from the kernel's
# source: issue 15 counted about 970, 28 % of them in the arithmetic tanh; on this
# problem every shaft turns, so the kernel takes sign(w) instead of the tanh series
FLOPS_PER_STEP = 700
PULSE = dict(off=(0.02, 0.021), duration=0.05, output_dt=1e-3)  # s: released inside the run
GAP = 20e-6  # m


def _inputs(n):
    # the load's Coulomb friction under the smoothed law (w_s = 1e-6 rad/s) that
    # plain_kernel.py, c_kernel.c and two_stage_kernel.py state: the same numbers from
    # each; the default law of the step is measured against it in friction.py
    train = ts.reference_drive().replace(friction_smoothing_speed=1e-6)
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
    x0 = initial_state(2, params, np.ones((n, 2)), exp)
    every = round(exp.output_dt / dt)
    steps = exp.output_points * every
    out = np.empty((n, exp.output_points + 1))
    load = torque_steps(exp.load_torque_steps)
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
    load = torque_steps(exp.load_torque_steps)
    dx = np.empty(L.NSTATE)

    def f(t, x):
        plain_kernel.rhs(x, t, p[0], load, dx)
        return dx.copy()

    x0 = initial_state(2, p, np.ones((1, 2)), exp)[0]
    start = time.perf_counter()
    sol = integrate.solve_ivp(f, (0.0, exp.duration), x0, method="DOP853", rtol=1e-8, atol=1e-14)
    elapsed = time.perf_counter() - start
    return round(exp.duration / dt) / elapsed, sol.nfev


def _kernel_switches(load, dt, steps, every, later=((), ())) -> tuple:
    """The kernel's arguments between ``params`` and ``out`` for the C version's problem:
    the reference drive's switches (rectangular mesh, dead zone, fixed motor; ``later``
    no runout and the events not located, ``()`` for the two-stage kernel, which has no
    such switches), the load steps,
    the step and the load angle as the one channel kept, as the C version does."""
    from tolstack.dynamics.kernel import layout

    switches = (layout.MESH_RECTANGULAR, 1, layout.BACKLASH_DEAD_ZONE, layout.MOTOR_FIXED)
    switches += later
    excitation = (0.0, np.zeros((0, 4)), 0.0, load)
    return (*switches, *excitation, dt, steps, every, np.array([layout.channels(2).angle + 5]))


def _kernel_outputs(n, steps, every) -> tuple:
    """Fresh ``out, metrics, status`` of the kernel for ``n`` realizations."""
    from tolstack.dynamics.kernel import layout

    out = np.empty((n, 1, steps // every + 1))
    return out, np.empty((n, layout.metrics(2).size)), np.empty(n, np.int8)


def versus_c(n, pairs=15):
    """``(tolstack rate, C rate, median ratio, C description, agreement, counts,
    simulate rate)``, timed back to back in this process; None when gcc is missing.

    Both kernels run on the same arrays (``c_reference.benchmark_problem``) with the
    same threads, in ``pairs`` pairs of calls made one right after the other, the side
    that goes first alternating from pair to pair; the ratio is the median of the pairs'
    ratios (this machine's speed drifts by a third within a minute, which a pair of
    calls a quarter of a second apart does not see). tolstack's side is its kernel
    (``tolstack.dynamics.kernel.ensemble.integrate``), as the C side is; ``simulate rate`` is
    :func:`tolstack.simulate` on the same problem (best of 3), which adds its checks,
    the eigen-solve of the step's limit and the labelled xarray result. ``agreement``:
    the largest relative difference between the two of the load angle and of each
    continuous kernel metric (both compute the metrics at every step); ``counts``: how
    many realizations differ in a contact-loss or impact count, and by at most how many
    events (the C side's fast-math moves a deflection that starts exactly at the gap's
    edge by an ulp, which can count one event more)."""
    import c_reference

    from tolstack.dynamics.channels import kernel_metrics
    from tolstack.dynamics.kernel.ensemble import integrate as kernel

    lib = c_reference.compile()
    if lib is None:
        return None
    train, gaps, exp = _inputs(n)
    x0, params, load, dt, steps, every = c_reference.benchmark_problem(n)
    out = np.empty((n, steps // every + 1))
    c_reference.integrate(lib, x0[:2], params[:2], load, dt, every, every, np.empty((2, 2)))
    switches = _kernel_switches(load, dt, steps, every)
    outputs = _kernel_outputs(n, steps, every)
    kernel_out, kernel_metrics_out = outputs[:2]

    def kernel_call():
        kernel((0, 1), x0, params, *switches, *outputs)

    kernel_call()  # compiled or loaded from the cache
    ts.simulate(train, exp, gaps[:2], gap_position="drive", channels=())
    threads = numba.get_num_threads()
    sides = {
        "tolstack": kernel_call,
        "C": lambda: c_reference.integrate(lib, x0, params, load, dt, steps, every, out, threads),
    }
    rates = {name: [] for name in sides}
    for pair in range(pairs):
        for name in sorted(sides, reverse=pair % 2 == 1):
            seconds, result = _best(sides[name], repeats=1)
            rates[name].append(n * steps / seconds)
            if name == "C":
                metrics = result
    seconds, _ = _best(
        lambda: ts.simulate(train, exp, gaps, gap_position="drive", channels=("theta5",))
    )
    ratios = np.array(rates["tolstack"]) / np.array(rates["C"])
    named = {
        name: (kernel_metrics_out[:, k], metrics[:, k])
        for name, (k, _, _) in kernel_metrics(2).items()
    }
    events = [name for name in named if name.startswith(("contact_losses", "impacts"))]
    pairs = [(kernel_out[:, 0], out)] + [v for name, v in named.items() if name not in events]
    agreement = max(np.abs(a - b).max() / np.abs(a).max() for a, b in pairs)
    apart = np.abs([named[name][0] - named[name][1] for name in events])
    counts = (np.count_nonzero(apart.max(axis=0)), int(apart.max()))
    return (
        np.median(rates["tolstack"]),
        np.median(rates["C"]),
        np.median(ratios),
        lib.description,
        agreement,
        counts,
        n * steps / seconds,
    )


def versus_two_stage(n, repeats=3):
    """``(N-stage kernel rate, two-stage kernel rate, median ratio, identical)``: the
    kernel at N = 2 against ``two_stage_kernel.py`` (the kernel before trains of N
    stages) on the same inputs, timed back to back, and whether their traces and
    metrics are bit for bit equal."""
    import c_reference
    import two_stage_kernel

    from tolstack.dynamics.kernel.ensemble import integrate as n_stage

    x0, params, load, dt, steps, every = c_reference.benchmark_problem(n)
    outputs = {}
    for name, call, args in (
        ("n", lambda *a: n_stage((0, 1), *a), _kernel_switches(load, dt, steps, every)),
        ("two", two_stage_kernel.integrate, _kernel_switches(load, dt, steps, every, ())),
    ):
        out, metrics, status = _kernel_outputs(n, steps, every)
        call(x0[:2], params[:2], *args, out[:2], metrics[:2], status[:2])  # compiled
        outputs[name] = (call, args, out, metrics, status)
    rates = []
    for _ in range(repeats):
        pair = []
        for call, args, out, metrics, status in outputs.values():
            start = time.perf_counter()
            call(x0, params, *args, out, metrics, status)
            pair.append(n * steps / (time.perf_counter() - start))
        rates.append(pair)
    identical = all(
        np.array_equal(a, b, equal_nan=True)
        for a, b in zip(outputs["n"][2:], outputs["two"][2:], strict=True)
    )
    ratio = np.median([a / b for a, b in rates])
    return np.median([a for a, _ in rates]), np.median([b for _, b in rates]), ratio, identical


def stage_rates(n):
    """Realization-steps/s of :func:`tolstack.simulate` on drives of 1, 2 and 3 stages
    (the reference stage 1 alone, the reference drive, ``studies/three_stage.toml``'s
    drive) under the benchmark's torque pulse, each compiled first."""
    reference = ts.reference_gearbox()
    one = ts.Gearbox(
        stages=reference.stages[:1],
        shafts=(reference.shafts[0], reference.shafts[-1]),
        motor=reference.motor,
        load=reference.load,
        bearing_stiffness=reference.bearing_stiffness[:2],
    )
    three = load_study(Path(__file__).parents[1] / "studies" / "three_stage.toml").train
    rates = {}
    for train in (one.train(), reference.train(), three):
        gaps = np.random.default_rng(0).uniform(0.5, 1.5, (n, train.stages)) * GAP
        exp = ts.TorquePulse(**PULSE)
        ts.simulate(train, exp, gaps[:2], channels=())
        seconds, ds = _best(lambda: ts.simulate(train, exp, gaps, channels=()))  # noqa: B023
        rates[train.stages] = n * ds.attrs["steps"] / seconds
    return rates


def fp64_peak():
    """``(flops/s, description)`` of the machine's FP64 peak on the threads in use."""
    lines = open("/proc/cpuinfo").read().splitlines()

    def field(name):
        return next(line for line in lines if line.startswith(name)).split(":", 1)[1]

    flags, mhz = set(field("flags").split()), float(field("cpu MHz"))
    width = 8 if "avx512f" in flags else 4 if "avx2" in flags else 2
    fma = 2 if "fma" in flags else 1
    cores = numba.get_num_threads()
    peak = cores * mhz * 1e6 * 2 * width * fma
    return peak, (
        f"{cores} cores x {mhz / 1000:.2f} GHz x 2 units x {width} doubles x {fma} "
        f"(FMA) flops, assuming 2 FMA units per core at the /proc/cpuinfo clock"
    )


def _fresh_process(code, env=None):
    return subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    ).stdout.split()


def startup_times():
    """Seconds to the first step in a fresh process with an empty numba cache (import and
    compile) and again with the cache it left."""
    code = (
        "import time; t = time.perf_counter(); import numpy as np, tolstack as ts; "
        "ts.simulate(ts.reference_drive(), ts.Experiment(duration=1e-3, output_dt=1e-3), "
        "np.zeros((1, 2)), channels=()); print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        return [float(_fresh_process(code, env)[0]) for _ in range(2)]


def peak_memory(steps):
    """Peak resident MiB and seconds of 1024 realizations of ``steps`` RK4 steps keeping
    2000 output points of 4 channels, in a fresh process."""
    code = f"""
import resource, time, numpy as np, tolstack as ts
train = ts.reference_drive()
out_dt = {steps // 2000} * train.stable_dt()
exp = ts.TorquePulse(duration=2000 * out_dt, output_dt=out_dt, off=(1000 * out_dt, 1001 * out_dt))
gaps = np.random.default_rng(0).uniform(0.5, 1.5, (1024, 2)) * {GAP}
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
    compared = versus_c(REALIZATIONS)
    if compared is not None:
        mine, c_rate, ratio, description, agreement, counts, simulate_rate = compared
        print(
            f"  vs hand-written C    {c_rate / 1e6:8.2f} M realization-steps/s ({description}); "
            f"tolstack's kernel {mine / 1e6:.2f} M/s on the same arrays: {ratio:.2f}x the C "
            f"version (median of 15 pairs of calls back to back, the first side "
            f"alternating); ts.simulate on the same problem {simulate_rate / 1e6:.2f}"
            f" M/s; load angle and metrics agree to {agreement:.1e} relative, event counts "
            f"differ in {counts[0]} of {REALIZATIONS} realizations, by at most {counts[1]}"
        )
    n_rate, two_rate, ratio, identical = versus_two_stage(REALIZATIONS)
    print(
        f"  N-stage kernel at N = 2 {n_rate / 1e6:6.2f} M/s vs the two-stage kernel before it "
        f"{two_rate / 1e6:.2f} M/s: {ratio:.3f}x (median of 3, back to back); bit for bit "
        f"{'equal' if identical else 'DIFFERENT'}"
    )
    rates = stage_rates(REALIZATIONS)
    print(
        "  by stage count: "
        + ", ".join(f"N = {k}: {r / 1e6:.2f} M realization-steps/s" for k, r in rates.items())
    )
    peak, assumption = fp64_peak()
    print(
        f"  FP64 peak fraction: {rate * FLOPS_PER_STEP / peak:.1%} of {peak / 1e9:.0f} GFLOP/s "
        f"({FLOPS_PER_STEP} flops per realization-step; {assumption})"
    )
    for steps in (20_000, 200_000):
        mib, seconds, done = peak_memory(steps)
        print(
            f"  1024 realizations x {done:,} steps, 2000 points x 4 channels kept: peak "
            f"{mib:,.0f} MiB resident, {seconds:.0f} s ({1024 * done / seconds / 1e6:.1f} M/s)"
        )


if __name__ == "__main__":
    main()
