"""The dynamics against independent truth: matrix exponential, eigen-solve vs FFT,
energy conservation, static equilibrium, scipy's DOP853, and hand-computed STEP values."""

import json
import math

import numba
import numpy as np
import pytest
from scipy import integrate, linalg

import tolstack as ts
from tests import reference_model as ref
from tolstack.dynamics.channels import kernel_metrics
from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.ensemble import _workspace
from tolstack.dynamics.kernel.ensemble import integrate as kernel_integrate
from tolstack.dynamics.kernel.excitation import adams_step
from tolstack.dynamics.kernel.workspace import CACHE_LINE, _cache_aligned_zeros
from tolstack.dynamics.stepcheck import default_gate, floor, measures, spanning_realizations

STATE = (
    [f"theta{i}" for i in range(6)]
    + [f"y{i}" for i in range(1, 5)]
    + [f"omega{i}" for i in range(6)]
    + [f"ydot{i}" for i in range(1, 5)]
)
GAP = 20e-6  # m, a typical half-gap of the reference drive


def states(ds, r=0):
    return np.stack([ds[c].values[r] for c in STATE])


def linear_train(**change):
    train = ts.reference_drive().replace(
        mesh_stiffness_model="constant", backlash_model="none", coulomb_friction=np.zeros(6)
    )
    return train.replace(**change)


def conservative_train(backlash_model):
    return ts.reference_drive().replace(
        mesh_stiffness_model="constant",
        backlash_model=backlash_model,
        shaft_damping=np.zeros(3),
        bearing_damping=np.zeros(4),
        mesh_damping_ratio=np.zeros(2),
        viscous_friction=np.zeros(6),
        coulomb_friction=np.zeros(6),
    )


def test_rk4_error_against_expm_falls_16x_when_dt_halves():
    train = linear_train()
    exp = ts.Experiment(duration=1e-3, output_dt=1e-4)
    gaps = np.full((1, 2), GAP)
    P = ref.named(train, gaps[0])
    A = ref.jacobian(P)
    errors = []
    # omega_max dt = 0.15 and 0.08 for the 61.5 kHz mode: RK4's asymptotic regime
    for dt in (4e-7, 2e-7):
        ds = ts.simulate(train, exp, gaps, gap_position="drive", dt=dt)
        x = states(ds)
        x0 = x[:, 0]
        exact = np.stack([linalg.expm(A * t) @ x0 for t in ds.time.values], axis=1)
        scale = np.abs(exact).max(axis=1, keepdims=True) + 1e-30
        errors.append(np.abs((x - exact) / scale).max())
    ratio = errors[0] / errors[1]
    assert 1e-9 < errors[0] < 1e-2
    assert 13.0 < ratio < 19.0, (errors, ratio)


def test_natural_frequencies_match_free_vibration_spectrum():
    train = conservative_train("none")
    f_modes = train.natural_frequencies()
    dt = 5e-7  # s: omega_max dt = 0.19, RK4's frequency error below 1e-5
    exp = ts.Experiment(duration=0.2, output_dt=8 * dt)
    ds = ts.simulate(
        train,
        exp,
        np.full((1, 2), GAP),
        gap_position="drive",
        dt=dt,
        channels=["delta1", "delta2", "y1", "y3", "theta2", "theta4"],
    )
    signals = [ds[c].values[0] for c in ds.data_vars if "time" in ds[c].dims]
    window = np.hanning(signals[0].size)
    power = sum(np.abs(np.fft.rfft((s - s.mean()) * window)) ** 2 / np.var(s) for s in signals)
    freq = np.fft.rfftfreq(signals[0].size, exp.output_dt)
    df = freq[1]
    peaks = [
        i
        for i in range(2, power.size - 1)
        if power[i] > power[i - 1] and power[i] > power[i + 1] and freq[i] > 100.0
    ]
    top = sorted(peaks, key=lambda i: power[i], reverse=True)[:5]
    for i in top:
        nearest = f_modes[np.argmin(np.abs(f_modes - freq[i]))]
        assert abs(freq[i] - nearest) < 2 * df, (freq[i], f_modes)
    # the two highest (mesh) modes are among the peaks
    for f in f_modes[-2:]:
        assert min(abs(freq[i] - f) for i in peaks) < 2 * df


def _energy_drift(backlash_model, dt):
    """Largest relative change of the energy after a 1 ms motor torque pulse (which
    puts the energy in) of a train without damping and friction."""
    train = conservative_train(backlash_model)
    exp = ts.Experiment(
        duration=0.008,
        output_dt=1e-5,
        motor="torque",
        motor_torque_steps=(ts.Step(0.0, 0.0, 5e-4, 0.02), ts.Step(5e-4, 0.0, 1e-3, -0.02)),
    )
    gaps = np.full((1, 2), GAP)
    ds = ts.simulate(train, exp, gaps, dt=dt)
    E = ref.energy(ref.named(train, gaps[0]), states(ds))[ds.time.values >= 1e-3]
    assert E[0] > 1e-6
    return np.abs(E / E[0] - 1).max(), ds


def test_energy_is_conserved_without_damping_and_friction():
    drift, _ = _energy_drift("none", 2.5e-7)  # omega_max dt = 0.1
    assert drift < 1e-8


def test_energy_with_backlash_is_conserved_to_integrator_accuracy():
    # each impact is a kink in the force law, where RK4 loses orders: the drift is
    # small and falls with dt
    coarse, ds = _energy_drift("dead_zone", 2.5e-7)
    fine, _ = _energy_drift("dead_zone", 1.25e-7)
    assert ds.impacts1.item() >= 1
    assert coarse < 5e-5
    assert fine < coarse / 3


def test_constant_load_torque_on_fixed_motor_settles_to_static_deflection():
    viscous = np.zeros(6)
    viscous[5] = 63.0  # N m s/rad: damps the 1.4 Hz load mode (zeta 0.7) within the run
    train = ts.reference_drive().replace(
        mesh_stiffness_model="constant", coulomb_friction=np.zeros(6), viscous_friction=viscous
    )
    T = 0.5  # N m
    exp = ts.Experiment(duration=3.0, output_dt=1e-3, load_torque_constant=T)
    gaps = np.array([[GAP, 1.5 * GAP]])
    ds = ts.simulate(train, exp, gaps, channels=[f"theta{i}" for i in range(6)] + ["y4"])
    P = ref.named(train.replace(backlash_model="none"), gaps[0])
    A = ref.jacobian(P)
    K = -A[10:, :10] * np.r_[P["J"], P["m"]][:, None]  # stiffness rows of M q'' = -K q
    f = np.zeros(10)
    f[5] = -T
    q = np.zeros(10)
    q[1:] = np.linalg.solve(K[1:, 1:], f[1:])
    rb = P["rb"]
    # the load is pushed backwards, so both meshes close their gaps on the drive flank
    # (delta = delta_linear + b): a rigid shift of shafts 2-5
    shift2 = -gaps[0, 0] / rb[1]
    shift4 = (rb[2] * shift2 - gaps[0, 1]) / rb[3]
    q[2] += shift2
    q[3] += shift2
    q[4] += shift4
    q[5] += shift4
    final = np.array([ds[f"theta{i}"].values[0, -1] for i in range(6)])
    assert final[5] == pytest.approx(q[5], rel=1e-6)
    np.testing.assert_allclose(final[1:], q[1:6], rtol=1e-5)


def test_zero_backlash_reproduces_the_linear_model():
    # b = 0 is the linear mesh except at the single point delta = 0, which is gap (no
    # mesh damping): the run starts there, so the two differ only by the damping of
    # the first RK4 stages, at round-off level
    exp = ts.TorquePulse(duration=0.05, output_dt=1e-4, off=(0.02, 0.021))
    dead = ts.simulate(ts.reference_drive(), exp, np.zeros((1, 2)))
    linear = ts.simulate(ts.reference_drive().replace(backlash_model="none"), exp, np.zeros((1, 2)))
    for c in ("theta5", "delta1", "delta2", "force2", "y3"):
        scale = np.abs(linear[c].values).max()
        np.testing.assert_allclose(dead[c].values, linear[c].values, rtol=0, atol=1e-12 * scale)


def test_nonlinear_run_with_backlash_agrees_with_dop853():
    # the load's Coulomb friction smoothed over 1e-3 rad/s (the smoothed law), which
    # these steps resolve where the load's speed changes sign: this test is about the
    # mesh's kinks (the default law of the step is tested against the exact Coulomb law
    # in tests/test_friction.py)
    train = ts.reference_drive().replace(friction_smoothing_speed=1e-3)
    omega = 10.0  # rad/s: crosses both gaps and several stiffness changes in 12 ms
    exp = ts.SpeedStartup(omega=omega, duration=0.012, output_dt=1e-4)
    gaps = np.array([[GAP, 0.5 * GAP]])
    P = ref.named(train, gaps[0])
    errors = []
    for factor in (4, 8):
        ds = ts.simulate(train, exp, gaps, dt=train.stable_dt() / factor)
        x = states(ds)
        if factor == 4:
            assert ds.impacts1.item() >= 1 and ds.impacts2.item() >= 1
            sol = integrate.solve_ivp(
                ref.rhs,
                (0.0, exp.duration),
                x[:, 0],
                method="DOP853",
                rtol=1e-12,
                atol=1e-16,
                t_eval=ds.time.values,
                args=(P, omega),
            )
            assert sol.success
        errors.append(
            max(np.abs(x[i] - sol.y[i]).max() / np.abs(sol.y[i]).max() for i in range(1, 6))
        )
    # a step across a jump of the rectangular mesh stiffness integrates the force jump
    # to first order, so RK4 converges at about first order here, not fourth
    assert errors[1] < 5e-6
    assert errors[1] < errors[0] / 1.5


def test_bit_identical_for_thread_counts_and_permutations():
    exp = ts.TorquePulse(duration=0.02, output_dt=1e-4, off=(0.01, 0.011))
    gaps = np.linspace(0.0, 40e-6, 10).reshape(5, 2)
    train = ts.reference_drive()
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = ts.simulate(train, exp, gaps)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = ts.simulate(train, exp, gaps)
    finally:
        numba.set_num_threads(before)
    perm = np.array([3, 0, 4, 1, 2])
    shuffled = ts.simulate(train, exp, gaps[perm])
    for c in ("theta5", "delta1", "force2", "dte_rms2", "impacts1"):
        np.testing.assert_array_equal(one[c].values, two[c].values)
        np.testing.assert_array_equal(one[c].values[perm], shuffled[c].values)


def test_tiny_state_components_are_zero_after_every_step():
    """Gears coming to rest in the gap decay towards zero; the kernel sets a component
    below ``L.TINY`` to zero after every step, so no output point holds one (flushed
    only at output points, after the channels were written, 350 of these traces did)."""
    exp = ts.TorquePulse(torque=1.0, on=(0.0, 0.001), off=(0.1, 0.101), duration=1.0)
    gaps = np.linspace(10e-6, 30e-6, 16)[:, None] * np.ones((1, 2))
    ds = ts.simulate(ts.reference_drive(), exp, gaps, dt=6.49e-6, channels=STATE)
    x = np.stack([ds[c].values for c in STATE])
    centres = x[STATE.index("y1") : STATE.index("y4") + 1]
    assert np.isfinite(x).all() and (centres == 0.0).any()  # some came to rest, flushed
    assert not ((x != 0.0) & (np.abs(x) < L.TINY)).any()


@numba.njit
def _numba_alignment(size):
    """Bytes past a cache line at which numba's own ``np.zeros(size)`` starts."""
    return np.zeros(size).ctypes.data % 64


def test_every_workspace_starts_on_a_cache_line():
    """numba aligns its arrays to 32 bytes; a workspace on the second half of a cache
    line splits every 8-lane row access across two lines (the same chunk 1.4-1.5x
    slower). The kernel's workspace starts on a line whatever the allocator does."""
    sizes = range(1, 4000, 37)
    assert any(_numba_alignment(n) for n in sizes)  # numba's own arrays, here, do not
    for n in sizes:
        w = _cache_aligned_zeros(n)
        assert w.ctypes.data % CACHE_LINE == 0 and w.shape == (n,) and not w.any()
    params = ts.reference_drive().parameters(3)
    x0 = np.zeros((3, L.state_size(2)))
    for k in range(8):  # after allocations of every size, as a chunk's would come
        _numba_alignment(8 * k + 4)
        w = _workspace((0, 1), x0, params, 0, 4)
        assert w.ctypes.data % CACHE_LINE == 0 and w.flags.c_contiguous


def test_adams_step_at_hand_computed_points():
    # STEP(x, 0, 0, 0.001, 1): D = x / 0.001, value D^2 (3 - 2 D)
    for x, expected in (
        (-1.0, 0.0),
        (0.0, 0.0),
        (0.00025, 0.0625 * 2.5),
        (0.0005, 0.5),
        (0.00075, 0.5625 * 1.5),
        (0.001, 1.0),
        (5.0, 1.0),
    ):
        assert adams_step(x, 0.0, 0.0, 0.001, 1.0) == pytest.approx(expected, abs=1e-15)
        assert ts.Step(0.0, 0.0, 0.001, 1.0)(x) == pytest.approx(expected, abs=1e-15)
    pulse = ts.TorquePulse()
    # paper: step(time,0,0,0.001,1) + step(time,2,0,2.001,-1)
    np.testing.assert_allclose(
        pulse.load_torque(np.array([0.0005, 1.0, 2.0005, 3.0])), [0.5, 1.0, 0.5, 0.0], atol=1e-12
    )


def test_unstable_dt_is_refused_with_the_limit():
    train = ts.reference_drive()
    limit = train.stability_limit()
    with pytest.raises(ValueError, match=r"`dt` = .*stability limit 7\.56\de-06 s"):
        ts.simulate(
            train, ts.Experiment(duration=0.01, output_dt=1e-3), np.zeros((1, 2)), dt=1.5 * limit
        )
    assert train.stable_dt() <= 0.5 * limit


def test_stability_limit_is_real():
    # the exact RK4 limit of the undamped linear train (all eigenvalues on the imaginary
    # axis: 2 sqrt(2) / max|lambda|): at 0.99x RK4 stays bounded over 10,000 steps, at
    # 1.01x the kernel flags divergence (2.6 / max|lambda| would be stable there)
    train = conservative_train("none")
    limit = train.stability_limit()
    M, C, K = train.matrices()
    lam = np.sqrt(linalg.eigh(K, M, eigvals_only=True).max())
    assert limit == pytest.approx(2.0 * np.sqrt(2.0) / lam, rel=1e-9)
    exp = ts.Experiment(duration=1e4 * limit, output_dt=1e4 * limit)
    out, metrics, status = _raw(train, exp, 0.99 * limit)
    assert status[0] == L.OK
    assert metrics[0, L.metrics(2).dte_peak] <= 1.01 * GAP  # starts at GAP on the drive flank
    bad = _raw(train, exp, 1.01 * limit)
    assert bad[2][0] in (L.DIVERGED, L.NON_FINITE)
    # a failed realization's traces are NaN throughout, from the first point on
    assert np.isnan(bad[0][0]).all() and np.isnan(bad[1][0]).all()


def test_stability_limit_on_the_damped_reference_drive():
    # with damping the fastest pair leaves the imaginary axis: the limit is the first
    # root of |R(h lambda)| = 1 along its ray, checked here against R itself
    train = ts.reference_drive()
    M, C, K = train.matrices()
    n = M.shape[0]
    minv = np.diag(1.0 / np.diag(M))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -minv @ C]])
    lam = linalg.eigvals(A)
    h = train.stability_limit()
    R = lambda z: 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24  # noqa: E731
    for frac in np.linspace(0.01, 1.0, 200):
        assert np.abs(R(frac * h * lam)).max() <= 1.0 + 1e-9
    assert np.abs(R(1.001 * h * lam)).max() > 1.0
    assert h * np.abs(lam).max() == pytest.approx(2.92, abs=0.01)  # issue 15's 2.92 / |lambda|


def _raw(train, exp, dt):
    """Call the kernel directly, past the API's refusal, to see its status flags."""
    P = L.parameters(2)
    params = train.parameters(1)
    params[:, P.b : P.b + 2] = GAP
    x0 = np.zeros((1, L.state_size(2)))
    x0[0, 2] = -GAP / params[0, P.rb + 1]  # gear 2 turned back: mesh 1 deflected by GAP
    n_steps = round(exp.duration / dt)
    out = np.zeros((1, 1, 2))
    metrics = np.empty((1, L.metrics(2).size))
    status = np.empty(1, np.int8)
    kernel_integrate(
        (0, 1),
        x0,
        params,
        L.MESH_CONSTANT,
        1,
        L.BACKLASH_NONE,
        L.MOTOR_FIXED,
        (),
        (),
        0.0,
        np.zeros((0, 4)),
        0.0,
        np.zeros((0, 4)),
        dt,
        n_steps,
        n_steps,
        np.array([L.channels(2).angle + 5]),
        out,
        metrics,
        status,
    )
    return out, metrics, status


def _seen_stiffness(model):
    """Stage-1 mesh stiffness seen by the kernel, F / delta without mesh damping or
    backlash, over one mesh period of a pinion at 1 rad/s; with the pinion phase."""
    train = ts.reference_drive().replace(
        backlash_model="none",
        mesh_damping_ratio=np.zeros(2),
        mesh_stiffness_model=model,
        fourier_harmonics=25,
    )
    period = 2 * math.pi / 18
    exp = ts.SpeedStartup(omega=1.0, duration=period, output_dt=period / 1000)
    ds = ts.simulate(train, exp, np.zeros((1, 2)), channels=["theta1", "force1", "delta1"])
    k = (ds.force1 / ds.delta1).values[0][1:]
    return train, 18 * ds.theta1.values[0][1:], k


def test_rectangular_mesh_stiffness_is_the_contact_wave():
    train, phase, k = _seen_stiffness("rectangular")
    ks, kd = train.mesh_stiffness_single[0], train.mesh_stiffness_double[0]
    share = train.contact_ratio[0] - 1
    expected = np.where((phase / (2 * math.pi)) % 1.0 < share, kd, ks)
    np.testing.assert_allclose(k, expected, rtol=1e-12)


def test_fourier_mesh_stiffness_is_the_series_of_the_wave():
    train, phase, k = _seen_stiffness("fourier")
    ks, kd = train.mesh_stiffness_single[0], train.mesh_stiffness_double[0]
    s = train.contact_ratio[0] - 1
    # rectangular wave kd on [0, 2 pi s), ks after: a_m = dk sin(2 pi m s) / (m pi),
    # b_m = dk (1 - cos(2 pi m s)) / (m pi)
    m = np.arange(1, 26)[:, None]
    a = (kd - ks) * np.sin(2 * np.pi * m * s) / (m * np.pi)
    b = (kd - ks) * (1 - np.cos(2 * np.pi * m * s)) / (m * np.pi)
    expected = ks + s * (kd - ks) + (a * np.cos(m * phase) + b * np.sin(m * phase)).sum(axis=0)
    np.testing.assert_allclose(k, expected, rtol=1e-10)
    assert k.mean() == pytest.approx(ks + s * (kd - ks), rel=2e-3)


def test_paper_mode_runs_experiment_1_and_idles_through_the_gap_first():
    # the paper's idle angle read physically: the dead zone entered from the back flank,
    # so each pinion turns through 2 b / r_b before its first contact (docs/model.md §2)
    train = ts.reference_drive().replace(backlash_model="paper")
    exp = ts.SpeedStartup(omega=0.10472, duration=1.5, output_dt=1e-4)  # paper experiment 1
    gaps = np.array([[GAP, 0.8 * GAP]])
    channels = ["theta1", "theta2", "theta3", "theta4", "force1", "force2"]
    ds = ts.simulate(train, exp, gaps, channels=channels)
    assert ds.status.item() == 0 and ds.impacts1.item() >= 1 and ds.impacts2.item() >= 1
    rb = train.base_radius
    th = {i: ds[f"theta{i}"].values[0] for i in range(1, 5)}
    for stage, (pinion, wheel) in enumerate(((1, 2), (3, 4))):
        idle = 2 * gaps[0, stage] / rb[pinion - 1]
        turned = th[pinion] - th[pinion][0]
        idling = np.arange(turned.size) < np.argmax(turned >= 0.999 * idle)  # until first there
        force = ds[f"force{stage + 1}"].values[0]
        # nothing touches the wheel while its pinion turns through the idle angle ...
        assert idling.sum() > 10
        assert np.all(force[idling] == 0.0) and np.all(th[wheel][idling] == th[wheel][0])
        # ... and once through it, the mesh drives the wheel forward
        assert (force[~idling] > 0).any() and th[wheel][-1] > th[wheel][0]
    with pytest.raises(ValueError, match="`gap_position` = 'drive': must be 'back'"):
        ts.simulate(train, exp, gaps, gap_position="drive")


def test_a_back_flank_start_agrees_with_an_independent_statement_of_the_spec():
    # the edge of the gap, |delta| = b, is gap: no elastic force and no mesh damping
    # (docs/model.md §2). Starting on the back flank, the teeth sit on that edge while
    # the motor's speed spreads through the shafts; an RK4 of tests/reference_model.py
    # at the same step must agree to round-off.
    train = ts.reference_drive().replace(mesh_stiffness_model="constant")
    omega = 10.0
    exp = ts.SpeedStartup(omega=omega, duration=2e-3, output_dt=1e-4)
    gaps = np.array([[GAP, 0.5 * GAP]])
    ds = ts.simulate(train, exp, gaps, gap_position="back")
    x = states(ds)
    assert ds.impacts1.item() >= 1
    P = ref.named(train, gaps[0])
    steps, every = ds.attrs["steps"], ds.attrs["output_every"]
    expected = ref.rk4(P, x[:, 0], ds.attrs["dt"], steps, every, omega)
    scale = np.abs(expected).max(axis=1, keepdims=True) + 1e-30
    assert np.abs((x - expected) / scale)[1:].max() < 1e-9


def test_motor_friction_does_not_slow_a_prescribed_speed():
    friction = np.zeros(6)
    friction[0] = 1e-3  # N m on the motor shaft: acts only on a torque-driven motor
    train = ts.reference_drive().replace(coulomb_friction=friction)
    exp = ts.SpeedStartup(omega=10.0, duration=0.2, output_dt=1e-3)
    ds = ts.simulate(train, exp, np.full((1, 2), GAP), channels=["theta0", "omega0"])
    np.testing.assert_array_equal(ds.omega0.values[0], 10.0)
    assert ds.theta0.values[0, -1] == pytest.approx(10.0 * 0.2, rel=1e-12)


def test_per_realization_parameters():
    train = ts.reference_drive()
    rows = np.outer([1.0, 2.0], train.bearing_stiffness)
    varied = train.replace(bearing_stiffness=rows)
    exp = ts.TorquePulse(duration=0.01, output_dt=1e-4, off=(0.005, 0.006))
    ds = ts.simulate(varied, exp, np.full((2, 2), GAP), gap_position="drive", channels=["y4"])
    single = ts.simulate(
        train.replace(bearing_stiffness=rows[1]),
        exp,
        np.full((1, 2), GAP),
        gap_position="drive",
        dt=ds.dt,
        channels=["y4"],
    )
    np.testing.assert_array_equal(ds.y4.values[1], single.y4.values[0])
    assert not np.array_equal(ds.y4.values[0], ds.y4.values[1])
    with pytest.raises(ValueError, match="3 per-realization rows but `half_gaps` has 2"):
        ts.simulate(train.replace(mass=np.ones((3, 4))), exp, np.zeros((2, 2)))


def test_given_mesh_damping_replaces_the_ratio():
    train = ts.reference_drive()
    ct = L.parameters(2).ct
    c_t = train.parameters(1)[0, ct : ct + 2]
    # from docs/model.md: c_t = 2 zeta sqrt(k_mean m_e), m_e = 1 / (rb1^2/J1 + rb2^2/J2)
    ks, kd = train.mesh_stiffness_single[0], train.mesh_stiffness_double[0]
    k_mean = ks + (train.contact_ratio[0] - 1) * (kd - ks)
    rb, J = train.base_radius, train.inertia
    m_e = 1 / (rb[0] ** 2 / J[1] + rb[1] ** 2 / J[2])
    assert c_t[0] == pytest.approx(2 * 0.05 * math.sqrt(k_mean * m_e), rel=1e-12)
    exp = ts.TorquePulse(duration=0.01, output_dt=1e-4, off=(0.005, 0.006))
    gaps = np.full((1, 2), GAP)
    by_ratio = ts.simulate(train, exp, gaps, gap_position="drive", channels=["delta2"])
    given = ts.simulate(
        train.replace(mesh_damping=c_t, mesh_damping_ratio=np.zeros(2)),
        exp,
        gaps,
        gap_position="drive",
        channels=["delta2"],
    )
    np.testing.assert_array_equal(by_ratio.delta2.values, given.delta2.values)
    with pytest.raises(ValueError, match="`mesh_damping` = -1.0: every element must be"):
        train.replace(mesh_damping=[-1.0, 0.0])


def test_auto_step_agrees_with_a_much_finer_run():
    # dt="auto": the largest step below 0.9 x the exact limit whose measures agree with
    # a half-step run to 0.1 %; checked here against a run at a twentieth of it, on a
    # train whose stage-2 stiffness varies by realization (the stiffest sets the limit)
    # (the load's friction of examples/small.toml settles it within the run)
    train = ts.reference_drive().replace(coulomb_friction=[0, 0, 0, 0, 0, 0.1])
    scale = 1.0 + np.array([[0.0, 0.1], [0.0, -0.1], [0.0, 0.0]])
    train = train.replace(mesh_stiffness_double=train.mesh_stiffness_double * scale)
    exp = ts.TorquePulse(off=(0.25, 0.251), duration=2.5, output_dt=1e-3)
    gaps = np.array([[0.0, 0.0], [10e-6, 5e-6], [25e-6, 40e-6]])
    auto = ts.simulate(train, exp, gaps, dt="auto", channels=["theta5"])
    check = json.loads(auto.attrs["step_check"])
    assert check["passed"] and auto.attrs["dt"] == check["dt"]
    assert check["limit"] == train.stability_limit() < ts.reference_drive().stability_limit()
    assert check["dt"] <= 0.9 * check["limit"] < 2 * check["dt"]
    assert exp.output_dt / check["dt"] == round(exp.output_dt / check["dt"])
    assert check["realizations"] == [0, 1, 2] and len(check["tried"]) == 1
    ungated = {f"{k}{s}" for k in ("contact_losses", "impacts", "force_peak") for s in (1, 2)}
    assert set(check["diagnostics"]) == ungated and check["set_by"] is None
    assert set(check["gate"]) == set(kernel_metrics(2)) - ungated | set(exp.RESPONSES)
    fine = ts.simulate(train, exp, gaps, dt=check["dt"] / 8, channels=["theta5"])
    a, b = measures(exp, auto), measures(exp, fine)
    assert b.notna().all().all() and (b.oscillations >= 1.5).all()
    units = {name: unit for name, (_, unit, _) in kernel_metrics(2).items()}
    units |= exp.RESPONSES
    for name in default_gate(units):
        allowed = np.maximum(2e-3 * b[name].abs(), floor(units[name], exp))
        assert ((a[name] - b[name]).abs() <= allowed).all(), name
    # a tolerance no step meets: the check halves the step CANDIDATES times and says so
    from tolstack.dynamics.stepcheck import CANDIDATES, auto_step

    short = ts.TorquePulse(off=(0.02, 0.021), duration=0.06, output_dt=5e-4)
    strict = auto_step(train, short, gaps, tolerance=1e-12)
    assert not strict.passed and len(strict.tried) == CANDIDATES
    first = short.output_dt / math.ceil(short.output_dt / (0.9 * check["limit"]))
    assert [t["dt"] for t in strict.tried] == pytest.approx(
        [first / 2**i for i in range(CANDIDATES)], rel=1e-12
    )
    assert strict.dt == pytest.approx(first / 2**CANDIDATES, rel=1e-12)  # the finest run
    with pytest.raises(ValueError, match="`dt` = 'fast': must be a step in seconds or 'auto'"):
        ts.simulate(train, exp, gaps, dt="fast")
    with pytest.raises(ValueError, match="`dt` = True: must be a number"):
        ts.simulate(train, exp, gaps, dt=True)
    for bad, rule in ((0, "must lie in \\(0, 1\\)"), (math.nan, "must be finite")):
        with pytest.raises(ValueError, match=f"`tolerance` = {bad}: {rule}"):
            auto_step(train, short, gaps, tolerance=bad)
    with pytest.raises(ValueError, match="`train` = 'x': must be a DriveTrain"):
        auto_step("x", short, gaps)
    from tolstack.dynamics.stepcheck import failure

    assert failure("pulse", check) is None
    assert failure("pulse", strict.as_dict()).startswith(
        "the step check of pulse found no step within 1e-12 of half of it"
    )


def test_the_checked_realizations_span_the_gaps():
    gaps = np.random.default_rng(0).random((200, 3))  # any number of stages
    limits = np.linspace(2.0, 1.0, 200)  # the last row is the stiffest
    picks = spanning_realizations(gaps, limits, most=12)
    assert len(picks) == 12 and len(set(picks)) == 12
    for s in range(3):
        assert {gaps[:, s].argmin(), gaps[:, s].argmax()} <= set(picks)
    assert 199 in picks
    # the rest fill the gaps' range: no sampled point is far from a checked one
    scaled = gaps / np.ptp(gaps, axis=0)
    nearest = np.linalg.norm(scaled[:, None] - scaled[picks][None], axis=2).min(axis=1)
    assert nearest.max() < 0.6
    assert list(spanning_realizations(gaps[:2], most=16)) == [0, 1]
