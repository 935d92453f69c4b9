"""A kernel change measured against the kernel as it is, in one process.

Copy any of ``tolstack/kernel/{ensemble,friction,mesh,excitation}.py`` into a folder
(the layout is shared with the Python side, so it stays), edit the copies, and run::

    .venv/bin/python benchmarks/kernel_ab.py FOLDER [--experiment startup] [--pairs 7]

The kernel is compiled twice, once from ``tolstack/kernel`` (A) and once with the
folder's copies in place of the modules they replace (B, not cached), and the default
study's drive runs 64 realizations through the experiment with each in turn, ``--pairs``
times (A first in even pairs, B first in odd ones). This machine's speed swings by a
third from one minute to the next; the ratio of the two calls of a pair, made seconds
apart, is what a change is judged by (an unchanged copy gives 0.77-1.22 a pair, the
median of 8 within about 5 % of 1).
It prints each side's rates, each pair's ratio B/A and the largest difference of the
load angle between them (0: the same numbers bit for bit).
"""

import argparse
import importlib
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

import tolstack as ts
from tolstack.kernel import ensemble
from tolstack.studyfile import load_study

ROOT = Path(__file__).resolve().parent.parent
KERNEL = ROOT / "tolstack" / "kernel"
DT = 6.49e-6  # s, the default study's checked step (6.49 µs)
REALIZATIONS = 64
HELPERS = ("excitation", "friction", "mesh")  # the jitted modules ensemble.py imports


def variant_integrate(folder: Path):
    """``integrate`` compiled from ``tolstack/kernel`` with ``folder``'s copies in place."""
    replaced = {p.stem for p in folder.glob("*.py")}
    unknown = replaced - {"ensemble", *HELPERS}
    if unknown:
        raise SystemExit(f"{folder}: {sorted(unknown)}: only {['ensemble', *HELPERS]} can vary")
    order = [m for m in HELPERS if m in replaced]
    for name in [*order, "ensemble"]:
        path = folder / f"{name}.py" if name in replaced else KERNEL / f"{name}.py"
        source = path.read_text().replace("cache=True", "cache=False")
        source = source.replace('"cache": True', '"cache": False')
        for other in order:
            source = source.replace(f"tolstack.kernel.{other} ", f"tolstack.kernel.b_{other} ")
        spec = importlib.util.spec_from_loader(f"tolstack.kernel.b_{name}", loader=None)
        module = importlib.util.module_from_spec(spec)
        module.__file__ = str(path)
        sys.modules[spec.name] = module
        exec(compile(source, str(path), "exec"), module.__dict__)
    return sys.modules["tolstack.kernel.b_ensemble"].integrate


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="edited copies of tolstack/kernel modules")
    parser.add_argument("--experiment", choices=("pulse", "startup"), default="pulse")
    parser.add_argument("--duration", type=float, default=15.0, help="simulated seconds")
    parser.add_argument("--pairs", type=int, default=5)
    args = parser.parse_args()
    train = load_study(ROOT / "studies" / "tolerance.toml").train
    if args.experiment == "pulse":
        experiment = ts.TorquePulse(
            torque=1.0, on=(0.0, 0.001), off=(2.0, 2.001), duration=args.duration, output_dt=5e-4
        )
    else:
        experiment = ts.SpeedStartup(omega=0.10472, duration=args.duration, output_dt=5e-4)
    gaps = np.random.default_rng(0).uniform(10e-6, 30e-6, (REALIZATIONS, 2))
    simulate = importlib.import_module("tolstack.simulate")  # the module, not the function
    sides = {"A": ensemble.integrate, "B": variant_integrate(args.folder)}
    for name, kernel in sides.items():
        simulate.integrate = kernel
        start = time.perf_counter()
        ts.simulate(train, experiment, gaps[:2], channels=(), dt=DT)
        print(f"{name}: first call (compile or cache) {time.perf_counter() - start:.1f} s")
    rates = {name: [] for name in sides}
    theta5 = {}
    for pair in range(args.pairs):
        for name, kernel in sorted(sides.items(), reverse=pair % 2 == 1):
            simulate.integrate = kernel
            start = time.perf_counter()
            ds = ts.simulate(train, experiment, gaps, channels=("theta5",), dt=DT)
            seconds = time.perf_counter() - start
            rates[name].append(REALIZATIONS * ds.attrs["steps"] / seconds / 1e6)
            theta5[name] = ds.theta5.values
    simulate.integrate = ensemble.integrate
    for name, r in rates.items():
        print(f"{name}: " + " ".join(f"{x:.1f}" for x in r) + " M realization-steps/s")
    ratios = np.array(rates["B"]) / np.array(rates["A"])
    print(
        "B/A per pair: " + " ".join(f"{x:.2f}" for x in ratios), f"(median {np.median(ratios):.2f})"
    )
    a, b = theta5["A"], theta5["B"]
    print(
        f"load angle: largest difference {np.max(np.abs(a - b)) / np.max(np.abs(a)):.2g} relative"
    )


if __name__ == "__main__":
    main()
