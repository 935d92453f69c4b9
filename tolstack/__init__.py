"""tolstack: gear tolerances to return difference, backlash dynamics and decisions.

The public names below are loaded on first use, so that importing one part of the
package (say :mod:`tolstack.results`) does not import the others (numba, SALib).
"""

import hashlib
import importlib
import os
import sys
import types
from pathlib import Path

# The kernel's loops over lanes have a trip count fixed at compile time; LLVM unrolls
# them fully, and only its SLP vectoriser (off in numba by default) then packs the
# unrolled lanes into SIMD instructions: 30 instead of 26 M realization-steps/s on the
# benchmark. It takes effect if numba is not imported before tolstack; results are the
# same either way (no fast-math: the same IEEE operations, packed or not).
os.environ.setdefault("NUMBA_SLP_VECTORIZE", "1")
# LLVM's tuning for AVX-512 CPUs ("prefer-256-bit") keeps the vectorisers at 256-bit
# ymm registers; the host's features without it let the lane loops use 512-bit zmm:
# 1.2-1.26x on the benchmark (issue 15, measured against the C version in the same run),
# the same bits (still IEEE, no fast-math; each lane's operations do not change). Only
# where neither NUMBA_CPU_NAME nor NUMBA_CPU_FEATURES is set, and numba is imported after.
if "NUMBA_CPU_NAME" not in os.environ and "NUMBA_CPU_FEATURES" not in os.environ:
    import llvmlite.binding as _llvm

    _features = _llvm.get_host_cpu_features().flatten()
    if "+avx512f" in _features.split(","):
        os.environ["NUMBA_CPU_NAME"] = _llvm.get_host_cpu_name()
        os.environ["NUMBA_CPU_FEATURES"] = _features + ",-prefer-256-bit"


def _kernel_cache_folder(kernel: Path) -> Path:
    """numba's cache folder for the kernel sources in the folder ``kernel``: beside it,
    under ``__pycache__``, named by the digest of every ``*.py`` in it.

    numba stamps a cached function with its own file only, so a kernel that inlines a
    helper of another file (``ensemble.py`` inlines ``friction.py``'s tanh) would load
    unchanged from the cache after that helper changed; a folder per version of the
    sources makes any change compile afresh (the folders of earlier versions stay until
    ``make clean``). Where ``NUMBA_CACHE_DIR`` is set, that folder is used as it is, with
    numba's per-file stamps only; the same where this folder cannot be written (numba
    falls back to its own folders), as in an installed copy, whose sources change only
    by a reinstall, whose new files numba's stamps see."""
    digest = hashlib.sha256()
    for path in sorted(kernel.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return kernel.parent / "__pycache__" / f"numba-{digest.hexdigest()[:16]}"


# Where NUMBA_CACHE_DIR is not set (the environment's, so that Dask workers and other
# child processes share it); numba imported before tolstack read its configuration
# already, and a kernel function takes its cache folder when it is defined.
os.environ.setdefault(
    "NUMBA_CACHE_DIR", str(_kernel_cache_folder(Path(__file__).with_name("kernel")))
)
if "numba" in sys.modules:
    sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]


_EXPORTS = {
    "Experiment": "tolstack.experiment",
    "SpeedStartup": "tolstack.experiment",
    "Step": "tolstack.experiment",
    "TorquePulse": "tolstack.experiment",
    "Chain": "tolstack.gears",
    "Stage": "tolstack.gears",
    "Gearbox": "tolstack.gearbox",
    "Load": "tolstack.gearbox",
    "Motor": "tolstack.gearbox",
    "Shaft": "tolstack.gearbox",
    "Material": "tolstack.materials",
    "MATERIALS": "tolstack.materials",
    "reference_chain": "tolstack.reference",
    "reference_gearbox": "tolstack.reference",
    "reference_drive": "tolstack.reference",
    "FolderError": "tolstack.results",
    "Results": "tolstack.results",
    "open_results": "tolstack.results",
    "EXACT_CONSTANT": "tolstack.return_difference",
    "PAPER_CONSTANT": "tolstack.return_difference",
    "ReturnDifference": "tolstack.return_difference",
    "Spread": "tolstack.return_difference",
    "return_difference": "tolstack.return_difference",
    "run_study": "tolstack.runner",
    "simulate": "tolstack.simulate",
    "Study": "tolstack.study",
    "StudyError": "tolstack.studyfile",
    "load_study": "tolstack.studyfile",
    "summarize": "tolstack.summary",
    "wilson_interval": "tolstack.summary",
    "Deviation": "tolstack.tolerance",
    "DriveTrain": "tolstack.train",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tolstack' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_EXPORTS])


class _Package(types.ModuleType):
    """The package, on which an exported function wins over the submodule of the same
    name: ``tolstack.simulate`` and ``tolstack.return_difference`` stay the functions
    when their modules are imported (the modules are in ``sys.modules``)."""

    def __setattr__(self, name, value):
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name) == value.__name__:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
