"""The kernel's mesh events (the dead zone's edges, the rectangular stiffness's
switches) against an independent event-located DOP853 of docs/model.md §2
(``tests/reference_model.located``): the traces, their order in the step, the impact
counts and the peak mesh forces and deflections, with the events located inside the step
(``ts.simulate(..., locate_events=True)``), and the counts without; and the default
study's pulse at its step against a quarter of it."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import tolstack as ts
from tests import reference_model as ref
from tests.cuda_cases import STUDY
from tolstack.dynamics.kernel_run import check_events
from tolstack.dynamics.stepcheck import describe
from tolstack.results import storage
from tolstack.study.file.load import StudyError, load_study
from tolstack.study.runner import compute_chunk, run_study

ROOT = Path(__file__).resolve().parent.parent

STATE = (
    [f"theta{i}" for i in range(6)]
    + [f"y{i}" for i in range(1, 5)]
    + [f"omega{i}" for i in range(6)]
    + [f"ydot{i}" for i in range(1, 5)]
)
ANGLES, SPEEDS = [1, 2, 3, 4, 5], [11, 12, 13, 14, 15]  # theta1..5, omega1..5 in STATE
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


def run(dt, located=True):
    """The kernel's run at step ``dt`` [s], its events ``located`` inside the step or
    not (``ts.simulate``'s ``locate_events``)."""
    return ts.simulate(
        TRAIN,
        EXPERIMENT,
        GAPS,
        gap_position=POSITIONS,
        dt=dt,
        channels=STATE,
        locate_events=located,
    )


def trace_errors(ds, exact):
    """The largest error of the angles and of the speeds over every realization and
    output point, each relative to its channel's range over the reference's runs."""
    out = []
    for rows in (ANGLES, SPEEDS):
        out.append(
            max(
                max(np.abs(ds[STATE[i]].values[r] - e["x"][i]).max() for r, e in enumerate(exact))
                / max(np.abs(e["x"][i]).max() for e in exact)
                for i in rows
            )
        )
    return np.array(out)


def peak_errors(ds, exact):
    """The largest relative error of the peak |F| and of the peak |delta|, over every
    realization and stage with contact."""
    out = []
    for metric, key in (("force_peak", "force_peak"), ("dte_peak", "deflection_peak")):
        out.append(
            max(
                abs(ds[f"{metric}{s + 1}"].values[r] - e[key][s]) / e[key][s]
                for r, e in enumerate(exact)
                for s in range(2)
                if e[key][s] > 0
            )
        )
    return np.array(out)


def orders(errors):
    """Observed orders ``log2(e(h) / e(h/2))`` of errors at h, h/2, h/4 (rows)."""
    errors = np.asarray(errors)
    return np.log2(errors[:-1] / errors[1:])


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


def test_traces_at_a_small_step_agree_with_the_event_located_reference(exact):
    # h*/16 = 0.47 us: every angle within 1e-6 of its range over the 20 ms and every
    # speed within 3e-5 of its range (measured 2.8e-8 and 1.7e-5); without the events
    # located: angles 7.1e-4, speeds 0.32 (omega1, the light pinion rattling in its gap)
    errors = trace_errors(run(LIMIT / 16), exact)
    assert errors[0] < 1e-6, errors
    assert errors[1] < 3e-5, errors
    plain = trace_errors(run(LIMIT / 16, located=False), exact)
    assert (plain > 1e-4).all(), plain


def test_traces_and_peaks_converge_at_rk4_order(exact):
    # errors at h = h*/4, h*/8, h*/16 (RK4's asymptotic range: |h lambda| <= 0.71 on the
    # fastest mode) fall at 4th order once the events are located: every observed order
    # >= 3.5. Without the events located: angles 5.9e-4, 1.7e-4, 7.1e-4
    # (orders 1.8, -2.1), speeds 0.23, 0.18, 0.32 (0.33, -0.86), peak force 1.8e-3,
    # 2.5e-4, 1.5e-3 (2.9, -2.6), peak deflection 8.8e-5, 7.8e-5, 4.5e-4 (0.17, -2.5)
    runs = [run(LIMIT / f) for f in (4, 8, 16)]
    traces = np.array([trace_errors(ds, exact) for ds in runs])
    peaks = np.array([peak_errors(ds, exact) for ds in runs])
    for name, e in (("angles", traces[:, 0]), ("speeds", traces[:, 1])):
        assert (orders(e) >= 3.5).all(), (name, e, orders(e))
    for name, e in (("force_peak", peaks[:, 0]), ("dte_peak", peaks[:, 1])):
        assert (orders(e) >= 3.5).all(), (name, e, orders(e))


@pytest.mark.parametrize("located", [True, False])
def test_impact_counts_at_a_small_step_are_the_references(exact, located):
    # h*/16: every realization's impacts and contact losses, both stages, exactly the
    # reference's (28/0, 24/2, 18/4 impacts), the events located or not
    ds = run(LIMIT / 16, located)
    for r, e in enumerate(exact):
        for s in range(2):
            assert ds[f"impacts{s + 1}"].values[r] == e["impacts"][s], (r, s)
            assert ds[f"contact_losses{s + 1}"].values[r] == e["losses"][s], (r, s)
    assert sum(e["impacts"][0] for e in exact) >= 60 and sum(e["impacts"][1] for e in exact) >= 5


def test_at_the_limit_stage_2_holds_to_a_quarter_of_the_step(exact):
    # at 0.9 h* (6.67 us) against a quarter of it, with the events located: stage 2's
    # mean impacts within 5 % and its peak forces within 0.2 % (measured 0 % and 0.09 %),
    # stage 1's peak forces within 3 % (2.7 %). Stage 1's counts stay 17 % low (19.3
    # against 23.3): its light pinion's rattle rides on the fastest mode, at h omega =
    # 2.5 there, which RK4 damps by half a step whether the events are located or not
    # (docs/model.md §2 "Events"). Without the events located: stage-1 mean impacts
    # 18.7 (-20 %), stage 2 1.67 against 2.0 (-17 %), peak forces +4.1 %, +3.4 %, -1.9 %
    # (stage 1) and -0.9 %, -0.06 % (stage 2)
    coarse, fine = run(0.9 * LIMIT), run(0.9 * LIMIT / 4)
    for s in range(2):
        n = f"impacts{s + 1}"
        assert fine[n].values.mean() == pytest.approx(np.mean([e["impacts"][s] for e in exact]))
    assert coarse.impacts2.values.mean() == pytest.approx(fine.impacts2.values.mean(), rel=0.05)
    np.testing.assert_allclose(coarse.force_peak2.values, fine.force_peak2.values, rtol=2e-3)
    np.testing.assert_allclose(coarse.force_peak1.values, fine.force_peak1.values, rtol=3e-2)


@pytest.mark.slow
def test_the_default_study_at_its_step_holds_to_a_quarter_of_it():
    # the goal on the reference drive's pulse (one chunk of the default study's
    # 16 sampled gap sets, 15 s) at the study's step, 6.49 us = 0.9 x its limit, against
    # a quarter of it: mean impacts of each stage within 5 % (measured -4.6 % and 0.0 %),
    # every peak force within 0.2 % (0.089 %). Without the events located the same
    # chunk moves by -18.7 %, -11.2 % and 0.54 %
    study = load_study(ROOT / "studies" / "tolerance.toml")
    located = dataclasses.replace(study, locate_events=True)
    samples = study.samples().iloc[len(study.cases) :][:16]
    step = study.experiment("pulse").experiment.output_dt / 77  # the study's checked step
    coarse, fine = (compute_chunk(located, samples, "pulse", dt)[0] for dt in (step, step / 4))
    for s in (1, 2):
        assert fine[f"impacts{s}"].mean() > 1
        n, f = f"impacts{s}", f"force_peak{s}"
        assert coarse[n].mean() == pytest.approx(fine[n].mean(), rel=0.05), n
        np.testing.assert_allclose(coarse[f], fine[f], rtol=2e-3, err_msg=f)


def test_locate_events_is_refused_unless_a_bool_the_cpu_runs():
    with pytest.raises(ValueError, match=r"`locate_events`.*'yes'"):
        ts.simulate(TRAIN, EXPERIMENT, GAPS, locate_events="yes")
    with pytest.raises(ValueError, match=r"`locate_events` = True: the CUDA backend does not"):
        check_events("locate_events", True, "cuda")
    assert check_events("locate_events", True, "cpu") is True


def test_the_study_file_reads_locate_events_into_its_digest(tmp_path):
    path = tmp_path / "study.toml"
    digests = []
    for line in ("", "locate_events = false", "locate_events = true"):
        path.write_text(STUDY.format(backend=line))
        study = load_study(path)
        digests.append(study.digest)
        assert study.locate_events is (line == "locate_events = true")
    assert digests[0] == digests[1]  # the default, bit for bit: its results reused
    assert digests[0] != digests[2]  # located events change the numbers: not reused
    for line, rule in (
        ('locate_events = "yes"', r"run\.locate_events.*'yes'.*must be true or false"),
        ('locate_events = true\nbackend = "cuda"', r"run\.locate_events.*True.*backend = \"cpu\""),
    ):
        path.write_text(STUDY.format(backend=line))
        with pytest.raises(StudyError, match=rule):
            load_study(path)


def test_a_study_with_located_events_runs_them_and_its_check_says_so(tmp_path):
    # the tiny study at step = "auto" with the events located: every chunk's numbers are
    # ts.simulate's with locate_events=True at the checked step, and the manifest's check
    # and the report's paragraph say the events were located
    path = tmp_path / "study.toml"
    path.write_text(STUDY.format(backend='step = "auto"\nlocate_events = true'))
    study = load_study(path)
    run_study(study, tmp_path / "out", progress=False)
    manifest = json.loads((tmp_path / "out" / storage.MANIFEST).read_text())
    check = manifest["step_check"]["pulse"]
    assert check["located"] is True
    assert "the mesh events located inside it" in describe("pulse", check)
    samples = study.samples()
    spec = study.experiment("pulse")
    direct, plain = (
        ts.simulate(
            study.train_for(samples),
            spec.experiment,
            storage.half_gaps(samples),
            gap_position=study.gap_positions(spec, samples),
            dt=manifest["dt"]["pulse"],
            channels=(),
            locate_events=located,
        )
        for located in (True, False)
    )
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    table = table.loc["pulse"].sort_index()
    for metric in ("impacts1", "contact_losses2", "force_peak1", "dte_peak2", "dte_rms1"):
        np.testing.assert_array_equal(table[metric].to_numpy(), direct[metric].values, metric)
    assert not np.array_equal(plain.force_peak1.values, direct.force_peak1.values)
