"""A kernel change measured against the kernel as it is, in one process and one thread.

Copy any of the jitted ``tolstack/dynamics/kernel`` modules (``ensemble.py`` and those of
``HELPERS``) into a folder (the layout is shared with the Python side, so it stays),
edit the copies, and run::

    .venv/bin/python benchmarks/kernel_ab.py FOLDER [--experiment startup] [--pairs 7]

The kernel is compiled twice, once from ``tolstack/dynamics/kernel`` (A) and once with the
folder's copies in place of the modules they replace (B, not cached). One chunk of
``LANES`` of the default study's sampled realizations (their tolerances, mesh stiffness
and load friction, as ``make study`` runs them) goes through the experiment at the
study's checked step with each side's chunk loop (``_chunk``, what one thread of
``integrate`` runs) called directly in this thread, ``--pairs`` times, A first in even
pairs and B first in odd ones. The machine's speed swings by a third from one minute to
the next; the ratio of the two calls of a pair, made seconds apart on one core, is what
a change is judged by: an unchanged copy gives 0.95-1.06 a pair, the median of 8
within 1 % of 1 (through the two threads of ``simulate`` it had given 0.77-1.22).
It prints each side's seconds, each pair's ratio A/B (above 1: B is faster) and the
largest difference of the traces and metrics between them (0: the same numbers bit for
bit).
"""

import argparse
import importlib
import importlib.util
import re
import sys
import time
from pathlib import Path

import numpy as np

import tolstack as ts
from tolstack.dynamics.kernel import ensemble
from tolstack.results import storage
from tolstack.study.file.load import load_study

ROOT = Path(__file__).resolve().parent.parent
KERNEL = ROOT / "tolstack" / "dynamics" / "kernel"
DT = 5e-4 / 77  # s, the default study's checked step: 77 steps an output interval
# the jitted modules ensemble.py imports, each after those it imports
HELPERS = ("workspace", "excitation", "friction", "mesh", "events", "record", "equations")
IMPORT = re.compile(r"from tolstack\.dynamics\.kernel\.(\w+) import")


def variant(copies: Path):
    """The kernel module compiled from ``tolstack/dynamics/kernel``, the modules in
    ``copies`` replaced, and compiled again every module the ensemble reaches that
    imports one so replaced or compiled again, so that a copy reaches every caller."""
    replaced = {p.stem for p in copies.glob("*.py")}
    unknown = replaced - {"ensemble", *HELPERS}
    if unknown:
        raise SystemExit(f"{copies}: {sorted(unknown)}: only {['ensemble', *HELPERS]} can vary")
    paths = {
        name: copies / f"{name}.py" if name in replaced else KERNEL / f"{name}.py"
        for name in [*HELPERS, "ensemble"]
    }
    imports = {name: set(IMPORT.findall(path.read_text())) for name, path in paths.items()}
    reached, todo = set(), ["ensemble"]
    while todo:
        for other in imports[todo.pop()] & set(HELPERS) - reached:
            reached.add(other)
            todo.append(other)
    order = []
    for name in HELPERS:  # each after those it imports
        if name in reached and (name in replaced or imports[name] & set(order)):
            order.append(name)
    for name in [*order, "ensemble"]:
        source = paths[name].read_text().replace("cache=True", "cache=False")
        source = source.replace('"cache": True', '"cache": False')
        for other in order:
            source = source.replace(
                f"tolstack.dynamics.kernel.{other} ", f"tolstack.dynamics.kernel.b_{other} "
            )
        spec = importlib.util.spec_from_loader(f"tolstack.dynamics.kernel.b_{name}", loader=None)
        module = importlib.util.module_from_spec(spec)
        module.__file__ = str(paths[name])
        sys.modules[spec.name] = module
        exec(compile(source, str(paths[name]), "exec"), module.__dict__)
    return sys.modules["tolstack.dynamics.kernel.b_ensemble"]


ECCENTRIC, LOCATED = 7, 8  # positions of those switches among ``integrate``'s arguments


class Yardstick:
    """A kernel from before some of today's switches (a yardstick) called with today's
    arguments: without those at the positions ``drop`` of ``integrate``'s arguments,
    which it has no place for (before runout: ``(ECCENTRIC, LOCATED)``)."""

    def __init__(self, module, drop):
        self.module, self.drop = module, drop

    def _chunk(self, stages, x0, params, lo, *rest):
        kept = [a for i, a in enumerate(rest, start=3) if i not in self.drop]
        self.module._chunk(stages, x0, params, lo, *kept)


def kernel_arguments(experiment_name: str, duration: float) -> tuple:
    """The arguments :func:`tolstack.simulate` gives the kernel's ``integrate`` for one
    chunk of the default study's sampled realizations through ``experiment_name``,
    ``duration`` s long, keeping the load angle (:func:`recorded_arguments`)."""
    study = load_study(ROOT / "studies" / "tolerance.toml")
    samples = study.samples().iloc[len(study.cases) :][: ensemble.LANES]
    spec = study.experiment(experiment_name)
    if experiment_name == "pulse":
        experiment = ts.TorquePulse(
            torque=1.0, on=(0.0, 0.001), off=(2.0, 2.001), duration=duration, output_dt=5e-4
        )
    else:
        experiment = ts.SpeedStartup(omega=0.10472, duration=duration, output_dt=5e-4)
    return recorded_arguments(
        study.train_for(samples),
        experiment,
        storage.half_gaps(samples),
        DT,
        study.gap_positions(spec, samples),
        channels=("theta5",),
    )


def recorded_arguments(train, experiment, gaps, dt, position=None, channels=()) -> tuple:
    """The kernel arguments :func:`tolstack.simulate` passes for these inputs (recorded by
    a stand-in for the kernel's ``integrate``, whose result ``simulate`` then labels and
    nobody reads)."""
    kernel_run = importlib.import_module("tolstack.dynamics.kernel_run")
    recorded = []
    kernel_run.integrate = lambda *arguments: recorded.append(arguments)
    try:
        ts.simulate(train, experiment, gaps, gap_position=position, dt=dt, channels=channels)
    finally:
        kernel_run.integrate = ensemble.integrate
    return recorded[0]


def run_chunk(module, arguments) -> tuple[float, list]:
    """Seconds of ``module._chunk`` on the recorded arguments, and its outputs."""
    stages, x0, params, *switches = arguments[:-3]
    outputs = [np.empty_like(a) for a in arguments[-3:]]
    start = time.perf_counter()
    module._chunk(stages, x0, params, 0, *switches, *outputs)
    return time.perf_counter() - start, outputs


def pairs_of_calls(sides: dict, pairs: int) -> tuple[dict, dict, dict]:
    """:func:`run_chunk` of each side (``sides``: name -> ``(module, arguments)``) once,
    which compiles it or loads it from the cache, then ``pairs`` rounds of one call of
    each back to back, the order turning each round: by side, the seconds of its first
    call, those of every call of the rounds, and its outputs."""
    first = {name: run_chunk(*side)[0] for name, side in sides.items()}
    seconds, outputs = {name: [] for name in sides}, {}
    names = list(sides)
    for pair in range(pairs):
        turn = pair % len(names)
        for name in names[turn:] + names[:turn]:
            elapsed, outputs[name] = run_chunk(*sides[name])
            seconds[name].append(elapsed)
    return first, seconds, outputs


def bit_for_bit(a, b) -> bool:
    """Whether two :func:`run_chunk` outputs (traces, metrics, status) are the same bit
    for bit."""
    return all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b, strict=True))


def with_switch(arguments, position: int) -> tuple:
    """The kernel ``arguments`` with the switch at ``position`` (``ECCENTRIC``,
    ``LOCATED``) on: ``(1,)``."""
    return (*arguments[:position], (1,), *arguments[position + 1 :])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "folder", type=Path, help="edited copies of tolstack/dynamics/kernel modules"
    )
    parser.add_argument("--experiment", choices=("pulse", "startup"), default="pulse")
    parser.add_argument(
        "--duration", type=float, default=15.0, help="simulated s (the study: pulse 15, startup 50)"
    )
    parser.add_argument("--pairs", type=int, default=5)
    args = parser.parse_args()
    arguments = kernel_arguments(args.experiment, args.duration)
    sides = {"A": (ensemble, arguments), "B": (variant(args.folder), arguments)}
    first, seconds, outputs = pairs_of_calls(sides, args.pairs)
    for name, elapsed in first.items():
        print(f"{name}: first call (compile or cache, one run) {elapsed:.1f} s")
    steps = ensemble.LANES * arguments[-6]  # n_steps
    for name, s in seconds.items():
        print(
            f"{name}: " + " ".join(f"{x:.2f}" for x in s) + f" s ({steps / np.median(s) / 1e6:.1f}"
            " M realization-steps/s on one thread)"
        )
    ratios = np.array(seconds["A"]) / np.array(seconds["B"])
    print(
        "A/B per pair: " + " ".join(f"{x:.3f}" for x in ratios), f"(median {np.median(ratios):.3f})"
    )
    difference = max(
        np.nanmax(np.abs(a - b)) / max(np.nanmax(np.abs(a)), 1e-300)
        for a, b in zip(outputs["A"][:2], outputs["B"][:2], strict=True)
    )
    print(f"traces and metrics: largest difference {difference:.2g} relative")


if __name__ == "__main__":
    main()
