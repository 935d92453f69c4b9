"""Shaft friction's smoothed sign, in a form a loop over realizations vectorises."""

import math

from numba import njit

_HALVINGS = 6  # tanh(a) is built from expm1(-2a / 2^6) by doubling
_TERMS = 17  # Taylor terms of expm1 on [-0.625, 0]: truncation below 1e-18
_SATURATION = 20.0  # tanh(20) is 1 to double precision
# |w| >= _SURELY ws guarantees that the rounded w / ws is at least _SATURATION
_SURELY = _SATURATION * (1.0 + 2.0**-50)


@njit(inline="always", cache=True, error_model="numpy")
def tanh(x):
    """``tanh(x)`` to a few ulp, from arithmetic only so that it vectorises (libm's
    ``tanh`` is a scalar call; numba here has no vector maths library).

    With ``a = min(|x|, 20)`` and ``z = -2a / 64``, ``e = expm1(z)`` by its Taylor
    series, then ``expm1(2z) = e (e + 2)`` six times gives ``e = expm1(-2a)`` without
    cancellation, and ``tanh(a) = -e / (2 + e)``.
    """
    a = min(abs(x), _SATURATION)
    z = -2.0 * a / 2.0**_HALVINGS
    e = 1.0
    for n in range(_TERMS, 1, -1):
        e = 1.0 + z * (1.0 / n) * e
    e *= z
    for _ in range(_HALVINGS):
        e = e * (e + 2.0)
    return math.copysign(-e / (2.0 + e), x)


@njit(inline="always", cache=True, error_model="numpy")
def saturated(w, ws):
    """Whether ``tanh(w / ws)`` is exactly ``copysign(1, w)``: ``|w| >= 20 ws`` with a
    margin of a few ulp, so that the rounded quotient reaches the saturation of
    :func:`tanh` (False for NaN)."""
    return abs(w) >= _SURELY * ws
