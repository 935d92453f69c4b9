"""The package's layering: the kernel imports only numba, numpy, math, collections (for
the named tuples of its index layout) and itself, and
the dynamics and the results format load no more of the package than they need."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import tolstack

KERNEL = Path(tolstack.__file__).parent / "kernel"
ALLOWED = {"numba", "numpy", "math", "collections"}


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add("." * node.level + (node.module or ""))
    return names


@pytest.mark.parametrize("path", sorted(KERNEL.glob("*.py")), ids=lambda p: p.name)
def test_kernel_imports_only_numba_numpy_math_and_itself(path):
    for name in imported_modules(path):
        top = name.split(".")[0]
        assert top in ALLOWED or name.startswith(("tolstack.kernel", ".")), (path.name, name)


def test_the_check_sees_a_forbidden_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import math\nfrom tolstack.results import CASE\nimport pandas as pd\n")
    assert imported_modules(bad) == {"math", "tolstack.results", "pandas"}


@pytest.mark.parametrize(
    "module, absent",
    [
        ("tolstack.simulate", "SALib"),
        ("tolstack.train", "SALib"),
        ("tolstack.results", "numba"),
    ],
)
def test_importing_a_part_does_not_load_the_rest(module, absent):
    code = f"import {module}, sys; print({absent!r} in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_an_exported_function_wins_over_its_module():
    code = (
        "import tolstack.simulate, tolstack.return_difference, tolstack as ts; "
        "print(callable(ts.simulate), callable(ts.return_difference))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_numba_caches_the_kernel_per_version_of_all_its_sources(tmp_path):
    """numba stamps a cached function with its own file, and ``ensemble.py`` inlines
    ``friction.py``'s tanh: a changed tanh had run from the cache unchanged. The cache
    folder is named by the digest of all the kernel's sources, so a change to any moves
    it, and numba caches there."""
    kernel = tmp_path / "kernel"
    kernel.mkdir()
    for path in KERNEL.glob("*.py"):
        (kernel / path.name).write_bytes(path.read_bytes())
    copied = tolstack._kernel_cache_folder(kernel)
    assert copied.parent == tmp_path / "__pycache__"
    assert copied.name == tolstack._kernel_cache_folder(KERNEL).name
    friction = kernel / "friction.py"
    friction.write_text(friction.read_text() + "\n# a changed helper\n")
    assert tolstack._kernel_cache_folder(kernel).name != copied.name


@pytest.mark.parametrize("first", ["tolstack", "numba"])
def test_the_kernel_caches_in_the_digest_folder_whichever_is_imported_first(first):
    """A kernel function takes its cache folder when it is defined; numba imported
    before tolstack has read its configuration already, and still the kernel's cache
    is the digest folder (where the user has not set ``NUMBA_CACHE_DIR``)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    code = (
        f"import {first}, tolstack; from tolstack.kernel import ensemble; "
        "print(ensemble.integrate._cache._cache_path)"
    )
    path = subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    ).stdout.strip()
    assert Path(path).is_relative_to(tolstack._kernel_cache_folder(KERNEL))
