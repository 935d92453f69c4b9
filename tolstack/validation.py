"""Input checks that name the field, the value and the rule.

Every public input of tolstack is checked here before any work starts, so that a
mistake costs a clear ``ValueError`` and not a half-finished computation.
"""

from __future__ import annotations

import math

import numpy as np


def _fail(field: str, value, rule: str):
    raise ValueError(f"`{field}` = {value!r}: {rule}.")


def finite(field: str, value) -> float:
    """Return ``value`` as a float, refusing NaN, infinities and non-numbers (a bool
    included: ``True`` is not a step or a torque)."""
    if isinstance(value, (bool, np.bool_)):
        _fail(field, value, "must be a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        _fail(field, value, "must be a number")
    if not math.isfinite(x):
        _fail(field, value, "must be finite")
    return x


def positive(field: str, value) -> float:
    """Return ``value`` as a finite float that must be > 0."""
    x = finite(field, value)
    if x <= 0.0:
        _fail(field, value, "must be > 0")
    return x


def non_negative(field: str, value) -> float:
    """Return ``value`` as a finite float that must be >= 0."""
    x = finite(field, value)
    if x < 0.0:
        _fail(field, value, "must be >= 0")
    return x


def between(field: str, value, low: float, high: float) -> float:
    """Return ``value`` as a finite float in the open interval (low, high)."""
    x = finite(field, value)
    if not low < x < high:
        _fail(field, value, f"must lie in ({low:g}, {high:g})")
    return x


def integer_at_least(field: str, value, minimum: int) -> int:
    """Return ``value`` as an int that must be >= ``minimum``."""
    if isinstance(value, bool) or not float(value).is_integer():
        _fail(field, value, "must be a whole number")
    n = int(value)
    if n < minimum:
        _fail(field, value, f"must be >= {minimum}")
    return n


def one_of(field: str, value, choices) -> str:
    """Return ``value`` if it is one of ``choices``."""
    if value not in choices:
        _fail(field, value, f"must be one of {', '.join(map(repr, choices))}")
    return value


def array(field: str, value, shape: tuple[int, ...], rule: str = "finite") -> np.ndarray:
    """Return ``value`` broadcast to ``shape`` as float64, checked element-wise.

    ``rule`` is ``"finite"``, ``"positive"`` (> 0) or ``"non_negative"`` (>= 0).
    """
    a = np.asarray(value, dtype=float)
    try:
        a = np.broadcast_to(a, shape)
    except ValueError:
        _fail(field, f"array of shape {a.shape}", f"must broadcast to shape {shape}")
    bad = ~np.isfinite(a)
    if rule == "positive":
        bad |= a <= 0.0
    elif rule == "non_negative":
        bad |= a < 0.0
    if bad.any():
        first = a[np.unravel_index(np.argmax(bad), a.shape)]
        word = {"finite": "finite", "positive": "finite and > 0"}.get(rule, "finite and >= 0")
        _fail(field, float(first), f"every element must be {word}")
    return a
