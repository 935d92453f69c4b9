"""The kernel with runout's terms (docs/model.md §2, "Runout") against the kernel before
them, in one process and one thread (the method of ``kernel_ab.py``)::

    .venv/bin/python benchmarks/runout_ab.py [--experiment pulse] [--duration 5] [--pairs 7]

A is the kernel of commit ``BEFORE`` (the last before runout entered the dynamics), its
``ensemble.py`` and ``mesh.py`` taken from git and compiled beside today's (the layout
is today's: the old kernel reads its blocks where they are now and leaves the runout's
alone). B is today's kernel on the same chunk of ``LANES`` of the default study's
realizations, which have no runout, so that it runs the kernel compiled without the
runout's terms. C is today's kernel on the same chunk with every gear eccentric
(``ECCENTRICITY``, phases drawn uniformly): what runout costs where a drive has it.
Pairs of calls A, B and C back to back, the order turning each pair; printed: each
side's seconds, each pair's ratios A/B and A/C (above 1: the second is faster), and
whether B's traces and metrics are A's bit for bit.
"""

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from kernel_ab import (
    ECCENTRIC,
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
from tolstack.dynamics.kernel import layout as L

BEFORE = "972a6e5"  # the kernel before runout's terms
ECCENTRICITY = 10e-6  # m, each gear's for side C
SMOOTHING = 1e-6  # rad/s, the smoothed Coulomb law's speed w_s of the kernel before runout


def before_kernel():
    """The kernel module of commit :data:`BEFORE`, compiled (not cached)."""
    folder = Path(tempfile.mkdtemp(prefix="tolstack-before-runout-"))
    for name in ("ensemble", "mesh"):
        source = subprocess.run(
            ["git", "show", f"{BEFORE}:tolstack/dynamics/kernel/{name}.py"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        (folder / f"{name}.py").write_text(source)
    return variant(folder)


def smoothed(arguments):
    """The chunk with its Coulomb friction by the smoothed law, ``w_s = SMOOTHING``: the
    kernel before runout knew no other, so every side runs it."""
    params = arguments[2].copy()
    params[:, L.parameters(len(arguments[0])).ws] = SMOOTHING
    return (*arguments[:2], params, *arguments[3:])


def eccentric(arguments):
    """The same chunk with every gear's eccentricity ``ECCENTRICITY`` at 20° and phases
    drawn uniformly, through the kernel compiled with the runout's terms."""
    stages, params = arguments[0], arguments[2].copy()
    P, gears = L.parameters(len(stages)), 2 * len(stages)
    alpha = np.radians(20.0)
    params[:, P.widen : P.widen + gears] = ECCENTRICITY * np.sin(alpha)
    params[:, P.shift : P.shift + gears] = ECCENTRICITY * np.cos(alpha)
    phases = np.random.default_rng(0).uniform(0.0, 2.0 * np.pi, (params.shape[0], gears))
    params[:, P.phase : P.phase + gears] = phases
    # the kernel's half-gaps are the cycle's means: widened by the swing, none jams
    params[:, P.b : P.b + len(stages)] += 2.0 * ECCENTRICITY * np.sin(alpha)
    return with_switch((*arguments[:2], params, *arguments[3:]), ECCENTRIC)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=("pulse", "startup"), default="pulse")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated s")
    parser.add_argument("--pairs", type=int, default=15)
    args = parser.parse_args()
    arguments = smoothed(kernel_arguments(args.experiment, args.duration))
    assert arguments[ECCENTRIC] == (), "the default study has no runout"
    sides = {
        "A": (Yardstick(before_kernel(), (ECCENTRIC, LOCATED)), arguments),
        "B": (ensemble, arguments),
        "C": (ensemble, eccentric(arguments)),
    }
    _, seconds, outputs = pairs_of_calls(sides, args.pairs)
    steps = ensemble.LANES * arguments[-6]  # n_steps
    for name, s in seconds.items():
        rate = steps / np.median(s) / 1e6
        print(f"{name}: " + " ".join(f"{x:.2f}" for x in s) + f" s ({rate:.1f} M/s one thread)")
    for other in ("B", "C"):
        ratios = np.array(seconds["A"]) / np.array(seconds[other])
        print(
            f"A/{other} per pair: " + " ".join(f"{x:.3f}" for x in ratios),
            f"(median {np.median(ratios):.3f})",
        )
    same = bit_for_bit(outputs["A"], outputs["B"])
    print(f"B's traces, metrics and status are A's bit for bit: {same}")


if __name__ == "__main__":
    main()
