"""Mesh events located inside the RK4 step (docs/model.md §2, "Events") against the
kernel before them, in one process and one thread (the method of ``kernel_ab.py``)::

    .venv/bin/python benchmarks/events.py [--duration 3] [--pairs 7]

A is the kernel before events were located, kept verbatim as a yardstick in
``benchmarks/unlocated/`` (its ``ensemble.py`` and ``workspace.py``). B is today's
kernel without the events located (``locate_events=False``, the default), C today's
with them, each on one chunk of ``LANES`` of the default study's sampled realizations
through its pulse at the study's checked step. Pairs of calls A, B and C back to back,
the order turning each pair; printed: each side's seconds, each pair's ratios B/A and
C/A (above 1: the second is slower) and whether B's traces and metrics are A's bit for
bit. Then what the located events buy on that chunk over the whole 15 s pulse: the mean
impact counts and the peak mesh forces at the step against a quarter of it, without and
with them; and the three-stage study's start-up step as ``step = "auto"`` chooses it,
without and with them (``studies/three_stage.toml``; a few minutes).
"""

import argparse
import dataclasses
from pathlib import Path

import numpy as np
from kernel_ab import (
    DT,
    LOCATED,
    ROOT,
    Yardstick,
    bit_for_bit,
    kernel_arguments,
    pairs_of_calls,
    variant,
    with_switch,
)

from tolstack.dynamics.kernel import ensemble
from tolstack.dynamics.stepcheck import auto_steps
from tolstack.results import storage
from tolstack.study.file.load import load_study
from tolstack.study.runner import compute_chunk, spec_gate


def timing(duration: float, pairs: int) -> None:
    """The A/B/C pairs of the module docstring."""
    arguments = kernel_arguments("pulse", duration)
    yardstick = Yardstick(variant(Path(__file__).resolve().parent / "unlocated"), (LOCATED,))
    sides = {"A": (yardstick, arguments), "B": (ensemble, arguments)}
    sides["C"] = (ensemble, with_switch(arguments, LOCATED))
    _, seconds, outputs = pairs_of_calls(sides, pairs)
    steps = ensemble.LANES * arguments[-6]  # n_steps
    print(f"default study's pulse, {duration:g} s at {DT * 1e6:.3f} µs, one chunk, one thread:")
    for name, s in seconds.items():
        rate = steps / np.median(s) / 1e6
        print(f"  {name}: " + " ".join(f"{x:.2f}" for x in s) + f" s ({rate:.1f} M/s)")
    for other in ("B", "C"):
        ratios = np.array(seconds[other]) / np.array(seconds["A"])
        print(
            f"  {other}/A per pair: " + " ".join(f"{x:.3f}" for x in ratios),
            f"(median {np.median(ratios):.3f})",
        )
    same = bit_for_bit(outputs["A"], outputs["B"])
    print(f"  B's traces, metrics and status are A's bit for bit: {same}")


def convergence() -> None:
    """Mean impacts and peak forces of the default study's chunk at its step against a
    quarter of it, the events located or not."""
    study = load_study(ROOT / "studies" / "tolerance.toml")
    samples = study.samples().iloc[len(study.cases) :][: ensemble.LANES]
    print(f"default study's pulse, 15 s, one chunk: step {DT * 1e6:.3f} µs against a quarter")
    for flag in (False, True):
        chosen = dataclasses.replace(study, locate_events=flag)
        coarse, fine = (compute_chunk(chosen, samples, "pulse", dt)[0] for dt in (DT, DT / 4))
        moved = [
            f"impacts{s} {coarse[f'impacts{s}'].mean() / fine[f'impacts{s}'].mean() - 1:+.1%}"
            for s in (1, 2)
        ]
        peaks = max(
            (coarse[f"force_peak{s}"] / fine[f"force_peak{s}"] - 1).abs().max() for s in (1, 2)
        )
        print(f"  locate_events={flag}: mean {', '.join(moved)}; peak forces at most {peaks:.3%}")


def three_stage_startup() -> None:
    """The start-up step of ``studies/three_stage.toml`` that ``step = "auto"`` picks."""
    study = dataclasses.replace(load_study(ROOT / "studies" / "three_stage.toml"), step="auto")
    samples = study.simulated(study.samples())
    spec = study.experiment("startup")
    case = (
        study.train_for(samples),
        spec.experiment,
        storage.half_gaps(samples),
        study.gap_positions(spec, samples),
        spec_gate(study, spec.name),
    )
    print("three-stage study's start-up, step = 'auto':")
    for flag in (False, True):
        check = auto_steps([case], study.step_tolerance, flag)[0]
        tried = ", ".join(f"{t['dt'] * 1e6:.3g} µs ({t['ratio']:.3g})" for t in check.tried)
        print(
            f"  locate_events={flag}: {check.dt * 1e6:.3g} µs "
            f"({'passed' if check.passed else 'no step passed: the finest run'}), set by "
            f"{check.set_by}; tried (worst / allowed) {tried}; {check.seconds:.0f} s"
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="simulated s, timing")
    parser.add_argument("--pairs", type=int, default=7)
    args = parser.parse_args()
    timing(args.duration, args.pairs)
    convergence()
    three_stage_startup()


if __name__ == "__main__":
    main()
