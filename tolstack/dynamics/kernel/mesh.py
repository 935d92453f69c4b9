"""Mesh stiffness as a function of the mesh phase and the backlash force law (docs/model.md §2)."""

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
TURNS_PER_RADIAN = 1.0 / TWO_PI  # a product, not a division, in the hot loop


@njit(cache=True, error_model="numpy")
def fourier_coefficients(k_single, k_double, share, n):
    """Cosine and sine coefficients ``a_m, b_m`` (m = 1..n) of the rectangular wave that
    is ``k_double`` on the first ``share`` of each mesh period and ``k_single`` after:

    .. math:: a_m = \\frac{\\Delta k}{m\\pi}\\sin(2\\pi m s),\\quad
              b_m = \\frac{\\Delta k}{m\\pi}(1 - \\cos(2\\pi m s))
    """
    a = np.empty(n)
    b = np.empty(n)
    dk = k_double - k_single
    for m in range(1, n + 1):
        a[m - 1] = dk / (m * math.pi) * math.sin(TWO_PI * m * share)
        b[m - 1] = dk / (m * math.pi) * (1.0 - math.cos(TWO_PI * m * share))
    return a, b


@njit(cache=True, error_model="numpy")
def mean_stiffness(k_single, k_double, share):
    """Mean mesh stiffness [N/m] over a mesh period: ``k_s + share (k_d - k_s)``, the
    ``"constant"`` model and the zeroth term of the Fourier series."""
    return k_single + share * (k_double - k_single)


@njit(cache=True, error_model="numpy")
def rectangular_stiffness(phase, k_single, k_double, share):
    """Mesh stiffness [N/m] at mesh phase ``z_pinion * theta_pinion`` [rad]: ``k_double``
    on the first ``share`` (contact ratio - 1) of each mesh period, ``k_single`` after."""
    u = phase * TURNS_PER_RADIAN
    u -= np.floor(u)
    return k_double if u < share else k_single


@njit(cache=True, error_model="numpy")
def dead_zone_force(delta, ddelta, k, c, gap):
    """Mesh force [N] along the line of action and contact state of the symmetric dead
    zone (docs/model.md §2), branch-free so that a loop over realizations vectorises.

    No force while ``|delta| <= gap`` (the edge of the gap is gap: neither the elastic
    part nor the mesh damping acts there), else ``k (delta -+ gap) + c ddelta``, written
    ``k (max(delta - gap, 0) + min(delta + gap, 0))``; contact +1 on the drive flank,
    -1 on the back flank, 0 in the gap. With ``gap = 0`` this is the linear mesh except
    at the single point ``delta = 0``.
    """
    drive = 1.0 if delta > gap else 0.0
    back = 1.0 if delta < -gap else 0.0
    elastic = max(delta - gap, 0.0) + min(delta + gap, 0.0)
    return k * elastic + c * ddelta * (drive + back), drive - back


@njit(cache=True, error_model="numpy")
def linear_force(delta, ddelta, k, c):
    """No backlash: ``k delta + c ddelta``, always in contact."""
    return k * delta + c * ddelta, 1.0


# Taylor coefficients of sin (r^1, r^3, .., r^15) and cos (r^0, r^2, .., r^16); on
# |r| <= pi/8 the first term left out is below 2e-18 of the value
_S = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(8))
_C = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(9))


@njit(inline="always", cache=True, error_model="numpy")
def cos_sin(x):
    """``(cos x, sin x)`` of an angle [rad] to about 1e-15, from arithmetic only so that
    a loop over realizations vectorises (libm's are scalar calls): ``x`` less its whole
    turns, an eighth of the rest (``|r| <= pi/8``) by its Taylor series, then the
    double angle ``(c^2 - s^2, 2 s c)`` three times. The series and the doublings are
    written out: loops over the coefficients kept the lane loop from vectorising."""
    turns = x * TURNS_PER_RADIAN
    r = (turns - np.floor(turns + 0.5)) * (TWO_PI / 8.0)
    z = r * r
    s = _S[4] + z * (_S[5] + z * (_S[6] + z * _S[7]))
    s = r * (_S[0] + z * (_S[1] + z * (_S[2] + z * (_S[3] + z * s))))
    c = _C[4] + z * (_C[5] + z * (_C[6] + z * (_C[7] + z * _C[8])))
    c = _C[0] + z * (_C[1] + z * (_C[2] + z * (_C[3] + z * c)))
    c, s = (c - s) * (c + s), 2.0 * s * c
    c, s = (c - s) * (c + s), 2.0 * s * c
    return (c - s) * (c + s), 2.0 * s * c


@njit(inline="always", cache=True, error_model="numpy")
def runout_terms(psi_p, psi_w, omega_p, omega_w, widen_p, widen_w, shift_p, shift_w):
    """A mesh's runout (docs/model.md §2) from the directions ``psi`` [rad] of the
    pinion's and the wheel's eccentricities, turning at ``omega`` [rad/s], and each
    gear's ``widen = e sin(alpha_w)``, ``shift = e cos(alpha_w)`` [m]:
    the half-gap's change ``w = widen_p cos psi_p + widen_w cos psi_w`` [m], the
    deflection's ``v = shift_w sin psi_w - shift_p sin psi_p`` [m] (the once-per-revolution
    transmission error along the line of action) and their rates ``dw, dv`` [m/s]."""
    cos_p, sin_p = cos_sin(psi_p)
    cos_w, sin_w = cos_sin(psi_w)
    w = widen_p * cos_p + widen_w * cos_w
    dw = -(widen_p * sin_p * omega_p + widen_w * sin_w * omega_w)
    v = shift_w * sin_w - shift_p * sin_p
    dv = shift_w * cos_w * omega_w - shift_p * cos_p * omega_p
    return w, dw, v, dv


@njit(inline="always", cache=True, error_model="numpy")
def moving_dead_zone_force(delta, ddelta, k, c, gap, dgap):
    """:func:`dead_zone_force` of a half-gap ``gap`` [m] that changes at ``dgap`` [m/s]
    (runout): each flank's overlap damped at its own rate, the drive flank's
    ``delta - gap`` at ``ddelta - dgap``, the back flank's ``-(delta + gap)`` at
    ``-(ddelta + dgap)``. A negative ``gap`` (a mesh that jams at that moment; a study
    never simulates one) presses both flanks: a preloaded mesh, contact 0 (+1 - 1)."""
    drive = 1.0 if delta > gap else 0.0
    back = 1.0 if delta < -gap else 0.0
    elastic = max(delta - gap, 0.0) + min(delta + gap, 0.0)
    return k * elastic + c * (drive * (ddelta - dgap) + back * (ddelta + dgap)), drive - back


@njit(inline="always", cache=True, error_model="numpy")
def flank_force(delta, ddelta, k, c, gap, dgap, drive, back):
    """Mesh force [N] along the line of action and contact of the dead zone held in a
    mode (docs/model.md §2, "Events"): the drive flank closed where ``drive`` is 1, the
    back flank where ``back`` is 1 (0: open), each closed flank's overlap ``delta -+
    gap`` [m] pressed with stiffness ``k`` and damped at its rate ``ddelta -+ dgap``
    [m/s], for a half-gap ``gap`` that changes at ``dgap`` (runout; 0 without). In the
    mode that :func:`dead_zone_force` finds at ``delta`` it is that law, and on a
    step held in one mode a smooth function of the state."""
    elastic = drive * (delta - gap) + back * (delta + gap)
    return k * elastic + c * (drive * (ddelta - dgap) + back * (ddelta + dgap)), drive - back
