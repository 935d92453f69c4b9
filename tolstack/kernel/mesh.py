"""Mesh stiffness as a function of the mesh phase and the backlash force law (MODEL.md §2)."""

import math

import numpy as np
from numba import njit

from tolstack.kernel.layout import BACKLASH_DEAD_ZONE, BACKLASH_PAPER, MESH_CONSTANT, MESH_FOURIER

TWO_PI = 2.0 * math.pi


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
def stiffness(phase, k_single, k_double, share, model, a, b):
    """Mesh stiffness [N/m] at mesh phase ``z_pinion * theta_pinion`` [rad].

    ``model`` 0: rectangular single/double contact wave; 1: its Fourier series with
    coefficients ``a, b``; 2: the constant mean ``k_single + share (k_double - k_single)``.
    """
    if model == MESH_CONSTANT:
        return k_single + share * (k_double - k_single)
    if model == MESH_FOURIER:
        k = k_single + share * (k_double - k_single)
        for m in range(a.shape[0]):
            k += a[m] * math.cos((m + 1) * phase) + b[m] * math.sin((m + 1) * phase)
        return k
    u = phase / TWO_PI
    u -= math.floor(u)
    return k_double if u < share else k_single


@njit(cache=True, error_model="numpy")
def force(delta, ddelta, k, c, gap, pinion_angle, idle_angle, model):
    """Mesh force [N] along the line of action and the contact state, branch-free in
    the realization so that a loop over realizations vectorises.

    Dead zone (``model`` 0): no force while ``|delta| < gap``, else
    ``k (delta -+ gap) + c ddelta``, written ``k (max(delta - gap, 0) + min(delta + gap, 0))``;
    contact +1 on the drive flank, -1 on the back flank, 0 in the gap. At
    ``|delta| = gap`` the elastic part is zero either way; counting that point as
    contact makes ``gap = 0`` the linear model exactly.
    Paper (1): ``k delta + c ddelta`` once the pinion has turned past ``idle_angle``,
    zero before. None (2): ``k delta + c ddelta``, always in contact.
    """
    if model == BACKLASH_DEAD_ZONE:
        drive = 1.0 if delta >= gap else 0.0
        back = 1.0 if delta <= -gap and delta < 0.0 else 0.0  # delta = gap = 0: drive
        elastic = max(delta - gap, 0.0) + min(delta + gap, 0.0)
        return k * elastic + c * ddelta * (drive + back), drive - back
    if model == BACKLASH_PAPER:
        engaged = 1.0 if pinion_angle > idle_angle else 0.0
        return engaged * (k * delta + c * ddelta), engaged
    return k * delta + c * ddelta, 1.0
