"""The kernel's mesh events (the dead zone's edges, the rectangular stiffness's
switches) against an independent event-located DOP853 of docs/model.md §2
(``tests/reference_model.located``): the reference's modes, and the kernel's impact and
contact-loss counts at a small step. (Issue 29's goals for events located inside the
step, the traces' order and the counts at 0.9x the stability limit, are held to the
same reference where that kernel is built; today's kernel crosses the switches within a
step, so its traces converge at about first order there.)"""

import numpy as np
import pytest

import tolstack as ts
from tests import reference_model as ref

STATE = (
    [f"theta{i}" for i in range(6)]
    + [f"y{i}" for i in range(1, 5)]
    + [f"omega{i}" for i in range(6)]
    + [f"ydot{i}" for i in range(1, 5)]
)
# the reference drive without Coulomb friction (the load's would stick, a switch of
# its own), its motor a free 2e-6 kg m^2 inertia: 5 mN m on, reversed at 6 ms and again
# at 12 ms, rattle both meshes through their gaps (stage 1 18 to 28 impacts in 20 ms)
TRAIN = ts.reference_drive().replace(coulomb_friction=np.zeros(6))
T = 5e-3  # N m
PULSES = (
    ts.Step(0.0, 0.0, 1e-3, T),
    ts.Step(6e-3, 0.0, 7e-3, -2 * T),
    ts.Step(12e-3, 0.0, 13e-3, 2 * T),
)
EXPERIMENT = ts.Experiment(duration=0.02, output_dt=1e-4, motor="torque", motor_torque_steps=PULSES)
GAPS = np.array([[16e-6, 26e-6], [10e-6, 30e-6], [22e-6, 18e-6]])  # m, half-gaps
POSITIONS = np.array([[0.5, -0.3], [-0.6, 0.2], [0.0, 0.8]])  # inside the gaps
LIMIT = TRAIN.stability_limit("free")  # 7.561e-6 s


def motor_torque(t):
    """The pulses [N m] at ``t`` [s], Adams STEP by hand (docs/model.md §4)."""
    total = 0.0
    for p in PULSES:
        d = min(max((t - p.t0) / (p.t1 - p.t0), 0.0), 1.0)
        total += p.h0 + (p.h1 - p.h0) * d * d * (3.0 - 2.0 * d)
    return total


def start(r):
    """Realization ``r``'s initial state by docs/model.md §2: at rest, gear 1 at 0, the
    shafts untwisted, each wheel where its mesh's deflection is x_s b_s."""
    rb, x = TRAIN.base_radius, np.zeros(len(STATE))
    for s in range(2):
        x[2 * s + 2] = (rb[2 * s] * x[2 * s + 1] - POSITIONS[r, s] * GAPS[r, s]) / rb[2 * s + 1]
        x[2 * s + 3] = x[2 * s + 2]
    return x


def reference():
    """Each realization's :func:`tests.reference_model.located`."""
    times = np.arange(EXPERIMENT.output_points + 1) * EXPERIMENT.output_dt
    breaks = [v for p in PULSES for v in (p.t0, p.t1)]
    return [
        ref.located(
            ref.named(TRAIN, GAPS[r]), start(r), times, motor_torque=motor_torque, breaks=breaks
        )
        for r in range(len(GAPS))
    ]


@pytest.fixture(scope="module")
def exact():
    return reference()


def run(dt):
    return ts.simulate(TRAIN, EXPERIMENT, GAPS, gap_position=POSITIONS, dt=dt, channels=STATE)


def test_a_frozen_mode_is_the_force_law_there():
    # the reference's linear system of a mode is the spec's rhs (tests/reference_model)
    # at any state in that mode: random states about the gaps, each stage's contact and
    # stiffness region read off the state by the dead-zone and rectangular laws
    P = ref.named(TRAIN, GAPS[0])
    rng = np.random.default_rng(7)
    seen = set()
    for _ in range(40):
        x = np.r_[rng.normal(0.0, 3e-3, 10), rng.normal(0.0, 1.0, 10)]
        x[6:10] *= 1e-2  # gear centres within microns, so both meshes sit about the gap
        d = ref.deflections(P, x[:6], x[6:10])
        mode = tuple(
            (
                int(np.sign(d[s])) if abs(d[s]) > P["b"][s] else 0,
                ref.region(P, s, 18 * x[2 * s + 1]),
            )
            for s in range(2)
        )
        seen |= {m[0] for m in mode}
        A, f0 = ref.affine(P, mode)
        np.testing.assert_allclose(A @ x + f0, ref.rhs(0.0, x, P), rtol=1e-12, atol=1e-6)
    assert seen == {-1, 0, 1}


def test_impact_counts_at_a_small_step_are_the_references(exact):
    # h*/16: every realization's impacts and contact losses, both stages, exactly the
    # reference's (28/0, 24/2, 18/4 impacts)
    ds = run(LIMIT / 16)
    for r, e in enumerate(exact):
        for s in range(2):
            assert ds[f"impacts{s + 1}"].values[r] == e["impacts"][s], (r, s)
            assert ds[f"contact_losses{s + 1}"].values[r] == e["losses"][s], (r, s)
    assert sum(e["impacts"][0] for e in exact) >= 60 and sum(e["impacts"][1] for e in exact) >= 5
