"""Progress bars where long work happens: on by default when a person watches."""

from __future__ import annotations

import sys


def interactive() -> bool:
    """Whether a person watches: stderr is a terminal, or this runs in a notebook."""
    shell = getattr(sys.modules.get("IPython"), "get_ipython", lambda: None)()
    if type(shell).__name__ == "ZMQInteractiveShell":
        return True
    return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


def bar(total: int, desc: str, progress: bool | None = None, unit: str = "it"):
    """A tqdm bar on stderr; ``progress`` None means :func:`interactive`."""
    from tqdm import tqdm

    show = interactive() if progress is None else bool(progress)
    return tqdm(total=total, desc=desc, unit=unit, disable=not show, file=sys.stderr)
