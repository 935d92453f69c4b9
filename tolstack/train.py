"""The two-stage gear train as a dynamic system: its physical parameters by name,
its linearised matrices, natural frequencies and the stable RK4 step (docs/model.md §2, §6).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize

from tolstack import validation as check
from tolstack.kernel import layout as L
from tolstack.kernel.mesh import fourier_coefficients, mean_stiffness

MESH_MODELS = {
    "rectangular": L.MESH_RECTANGULAR,
    "fourier": L.MESH_FOURIER,
    "constant": L.MESH_CONSTANT,
}
BACKLASH_MODELS = {
    "dead_zone": L.BACKLASH_DEAD_ZONE,
    "paper": L.BACKLASH_DEAD_ZONE,  # the dead zone entered from the back flank
    "none": L.BACKLASH_NONE,
}

SAFETY_FACTOR = 0.5  # fraction of the stability limit used by stable_dt
MIN_STEPS_PER_PERIOD = 6  # steps per period of the highest mode, at least

# rad/s, default w_s of the smoothed Coulomb friction: a thousandth of the slowest
# operating speed of a shaft with friction in the paper's experiments (the load at
# 1.05e-3 rad/s), so that Coulomb friction is not in effect a viscous damper of slope
# T_c / w_s; halving it changes the reported response measures by less than 1 %
FRICTION_SMOOTHING_SPEED = 1e-6

_GEARS = ("gear1", "gear2", "gear3", "gear4")
_SHAFTS = ("motor", "gear1", "gear2", "gear3", "gear4", "load")
_STAGES = ("stage1", "stage2")
# field name -> (the elements it has a value for, rule, first kernel index)
_VECTOR_FIELDS = {
    "inertia": (_SHAFTS, "positive", L.J0),
    "mass": (_GEARS, "positive", L.M1),
    "base_radius": (_GEARS, "positive", L.RB1),
    "shaft_stiffness": (("shaft1", "shaft2", "shaft3"), "positive", L.K1),
    "shaft_damping": (("shaft1", "shaft2", "shaft3"), "non_negative", L.C1),
    "bearing_stiffness": (_GEARS, "positive", L.KY1),
    "bearing_damping": (_GEARS, "non_negative", L.CY1),
    "mesh_stiffness_single": (_STAGES, "positive", L.KS1),
    "mesh_stiffness_double": (_STAGES, "positive", L.KD1),
    "contact_ratio": (_STAGES, "positive", None),
    "mesh_damping_ratio": (_STAGES, "non_negative", None),
    "pinion_teeth": (_STAGES, "positive", L.ZP1),
    "viscous_friction": (_SHAFTS, "non_negative", L.CV0),
    "coulomb_friction": (_SHAFTS, "non_negative", L.TC0),
}
# the physical parameters a study can sample, with the names of their elements
ELEMENTS = {name: spec[0] for name, spec in _VECTOR_FIELDS.items() if name != "pinion_teeth"}


@dataclass(frozen=True, eq=False)
class DriveTrain:
    """Physical parameters of the 10-DOF two-stage train (SI units).

    Every vector field takes one value per element (shape ``(k,)``) or one row per
    realization (shape ``(n, k)``); :func:`tolstack.simulate` broadcasts them, so a
    study can sample any parameter: ``train.replace(bearing_stiffness=rows)``.

    Parameters
    ----------
    inertia : (6,)  [kg m^2]
        ``J0`` motor, ``J1..J4`` gears, ``J5`` load.
    mass : (4,)  [kg]
        Gear masses ``m1..m4`` on their bearings.
    base_radius : (4,)  [m]
        Base radii ``rb1..rb4``.
    shaft_stiffness, shaft_damping : (3,)  [N m/rad], [N m s/rad]
        ``k1, c1`` motor-gear 1, ``k2, c2`` gear 2-gear 3, ``k3, c3`` gear 4-load.
    bearing_stiffness, bearing_damping : (4,)  [N/m], [N s/m]
        ``ky``, ``cy`` of each gear's support along the line of action.
    mesh_stiffness_single, mesh_stiffness_double : (2,)  [N/m]
        Stage 1 and 2 mesh stiffness in single and double tooth contact.
    contact_ratio : (2,)
        Transverse contact ratio; the double-contact share is ``contact_ratio - 1``.
    mesh_damping_ratio : (2,)
        ``zeta`` of ``c_t = 2 zeta sqrt(k_mean m_e)``, ``m_e = 1/(rb_p^2/J_p + rb_w^2/J_w)``.
    mesh_damping : (2,) or None  [N s/m]
        ``c_t`` itself; when given, ``mesh_damping_ratio`` is not used.
    pinion_teeth : (2,)
        Teeth of gear 1 and gear 3, whose angle sets the mesh phase ``z theta``.
    viscous_friction, coulomb_friction : (6,)  [N m s/rad], [N m]
        Friction on shafts 0 (motor) .. 5 (load): ``cv w + Tc tanh(w / w_s)``; on the
        motor only when it is a torque-driven inertia (a fixed or speed-driven motor's
        motion is imposed).
    friction_smoothing_speed : float  [rad/s]
        ``w_s`` of the smoothed Coulomb friction; keep it well below the slowest
        operating speed of any shaft with friction (docs/model.md §2).
    mesh_stiffness_model : {"rectangular", "fourier", "constant"}
    fourier_harmonics : int
        Harmonics of the Fourier mesh stiffness.
    backlash_model : {"dead_zone", "paper", "none"}
        Symmetric dead zone (default); ``"paper"``, the paper's start-up idle angle read
        physically: the same dead zone with the teeth starting on the back flank, so
        that each pinion turns through ``2 b / r_b`` before first contact
        (docs/model.md §2); or no backlash.
    """

    inertia: np.ndarray
    mass: np.ndarray
    base_radius: np.ndarray
    shaft_stiffness: np.ndarray
    shaft_damping: np.ndarray
    bearing_stiffness: np.ndarray
    bearing_damping: np.ndarray
    mesh_stiffness_single: np.ndarray
    mesh_stiffness_double: np.ndarray
    contact_ratio: np.ndarray
    mesh_damping_ratio: np.ndarray
    pinion_teeth: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    friction_smoothing_speed: float = FRICTION_SMOOTHING_SPEED
    mesh_stiffness_model: str = "rectangular"
    fourier_harmonics: int = 20
    backlash_model: str = "dead_zone"
    mesh_damping: np.ndarray | None = None

    def __post_init__(self):
        for name, (elements, rule, _) in _VECTOR_FIELDS.items():
            k = len(elements)
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim not in (1, 2) or value.shape[-1] != k:
                raise ValueError(
                    f"`{name}` = array of shape {value.shape}: must have shape ({k},) or (n, {k})."
                )
            object.__setattr__(self, name, check.array(name, value, value.shape, rule))
        if self.mesh_damping is not None:
            value = np.asarray(self.mesh_damping, dtype=float)
            if value.ndim not in (1, 2) or value.shape[-1] != 2:
                raise ValueError(
                    f"`mesh_damping` = array of shape {value.shape}: "
                    "must have shape (2,) or (n, 2)."
                )
            object.__setattr__(
                self,
                "mesh_damping",
                check.array("mesh_damping", value, value.shape, "non_negative"),
            )
        if np.any(self.contact_ratio < 1.0) or np.any(self.contact_ratio >= 2.0):
            raise ValueError(
                f"`contact_ratio` = {self.contact_ratio.tolist()}: must lie in [1, 2) "
                "(single/double tooth contact)."
            )
        if np.any(self.mesh_stiffness_double < self.mesh_stiffness_single):
            raise ValueError(
                f"`mesh_stiffness_double` = {self.mesh_stiffness_double.tolist()}: must be >= "
                "`mesh_stiffness_single`."
            )
        object.__setattr__(
            self,
            "friction_smoothing_speed",
            check.positive("friction_smoothing_speed", self.friction_smoothing_speed),
        )
        check.one_of("mesh_stiffness_model", self.mesh_stiffness_model, tuple(MESH_MODELS))
        if np.any(self.pinion_teeth != np.round(self.pinion_teeth)):
            raise ValueError(
                f"`pinion_teeth` = {self.pinion_teeth.tolist()}: every element must be a "
                "whole number of teeth."
            )
        object.__setattr__(
            self,
            "fourier_harmonics",
            check.integer_at_least("fourier_harmonics", self.fourier_harmonics, 1),
        )
        check.one_of("backlash_model", self.backlash_model, tuple(BACKLASH_MODELS))

    def replace(self, **changes) -> DriveTrain:
        """A copy with fields changed (values or per-realization rows)."""
        return dataclasses.replace(self, **changes)

    @property
    def realizations(self) -> int | None:
        """Number of per-realization rows, or None when every field is one value."""
        fields = [getattr(self, f) for f in _VECTOR_FIELDS] + [self.mesh_damping]
        rows = {v.shape[0] for v in fields if v is not None and v.ndim == 2}
        if len(rows) > 1:
            raise ValueError(f"per-realization fields have different numbers of rows: {rows}.")
        return rows.pop() if rows else None

    def parameters(self, n: int) -> np.ndarray:
        """Kernel parameter rows, shape (n, NPARAM), SI units; half-gaps left at 0.

        Mesh damping is ``mesh_damping`` when given, else docs/model.md §2's from the
        mean mesh stiffness and the equivalent mass of each pair.
        """
        p = np.zeros((n, L.NPARAM))
        for name, (elements, _, first) in _VECTOR_FIELDS.items():
            if first is not None:
                k = len(elements)
                p[:, first : first + k] = np.broadcast_to(getattr(self, name), (n, k))
        p[:, L.SHARE1 : L.SHARE2 + 1] = np.broadcast_to(self.contact_ratio - 1.0, (n, 2))
        p[:, L.WS] = self.friction_smoothing_speed
        zeta = np.broadcast_to(self.mesh_damping_ratio, (n, 2))
        for s, (jp, jw, rp, rw) in enumerate(
            ((L.J1, L.J2, L.RB1, L.RB2), (L.J3, L.J4, L.RB3, L.RB4))
        ):
            k_mean = mean_stiffness(p[:, L.KS1 + s], p[:, L.KD1 + s], p[:, L.SHARE1 + s])
            m_e = 1.0 / (p[:, rp] ** 2 / p[:, jp] + p[:, rw] ** 2 / p[:, jw])
            p[:, L.CT1 + s] = 2.0 * zeta[:, s] * np.sqrt(k_mean * m_e)
        if self.mesh_damping is not None:
            p[:, L.CT1 : L.CT2 + 1] = np.broadcast_to(self.mesh_damping, (n, 2))
        return p

    def _rows(self) -> np.ndarray:
        return self.parameters(self.realizations or 1)

    def natural_frequencies(self, motor: str = "fixed") -> np.ndarray:
        """Undamped natural frequencies [Hz] with every mesh engaged at its stiffest,
        ascending; shape (modes,), or (n, modes) for a per-realization train.

        ``motor="fixed"`` holds ``theta0`` (fixed or speed-driven motor, 9 modes);
        ``"free"`` includes the motor inertia (10 modes, one of them rigid-body at 0).
        """
        rows = [_natural_frequencies(p, self._models, motor) for p in self._rows()]
        return rows[0] if self.realizations is None else np.array(rows)

    @property
    def _models(self) -> tuple[str, int]:
        """The switches the linearised matrices depend on besides the parameter rows."""
        return self.mesh_stiffness_model, self.fourier_harmonics

    def step_limits(self, motor: str = "fixed") -> tuple[float, float]:
        """``(stability_limit, stable_dt)`` [s]: one eigen-solve per distinct parameter
        row, remembered for the rest of the process (a study's chunks reuse its rows)."""
        rows = [_eigen_limits(p.tobytes(), *self._models, motor) for p in _unique(self)]
        limit = min(lim for lim, _ in rows)
        dt = min(
            min(SAFETY_FACTOR * lim, 2.0 * math.pi / (MIN_STEPS_PER_PERIOD * omega))
            for lim, omega in rows
        )
        return limit, dt

    def stability_limit(self, motor: str = "fixed") -> float:
        """Largest stable RK4 step [s]: the largest ``h`` with ``|R(h' lambda)| <= 1``
        for every ``0 < h' <= h`` and every eigenvalue ``lambda`` of the linearised
        engaged system (:func:`rk4_limit`; smallest over realizations)."""
        return self.step_limits(motor)[0]

    def stable_dt(self, motor: str = "fixed") -> float:
        """The RK4 step [s] tolstack uses: ``SAFETY_FACTOR`` (0.5) of the stability
        limit, and at most a ``MIN_STEPS_PER_PERIOD`` (6)-th of the highest mode's period."""
        return self.step_limits(motor)[1]

    def matrices(self, motor: str = "fixed", mesh: str = "stiffest"):
        """Mass, damping and stiffness matrices ``M, C, K`` of the linearised system.

        Degrees of freedom ``[theta0,] theta1..theta5, y1..y4``; meshes engaged with
        ``mesh="stiffest"`` or ``"mean"`` stiffness; smoothed Coulomb friction enters
        as its slope ``Tc / w_s`` at rest. Only for a train without per-realization rows.
        """
        if self.realizations is not None:
            raise ValueError("`matrices`: the train has per-realization rows; use one row.")
        return _matrices(self._rows()[0], self._models, motor, mesh)


def _unique(train: DriveTrain) -> np.ndarray:
    return np.unique(train._rows(), axis=0)


def _mesh_stiffness(p, s, models, mesh):
    ks, kd, share = p[L.KS1 + s], p[L.KD1 + s], p[L.SHARE1 + s]
    mean = mean_stiffness(ks, kd, share)
    model, harmonics = models
    if mesh == "mean" or model == "constant":
        return mean
    if model == "rectangular":
        return kd
    a, b = fourier_coefficients(ks, kd, share, harmonics)
    phase = np.linspace(0.0, 2.0 * math.pi, 4001)[:, None]
    m = np.arange(1, harmonics + 1)
    return (mean + (a * np.cos(m * phase) + b * np.sin(m * phase)).sum(axis=1)).max()


def _matrices(p, models, motor, mesh):
    check.one_of("motor", motor, ("fixed", "free"))
    check.one_of("mesh", mesh, ("stiffest", "mean"))
    n = L.NDOF
    M = np.diag(np.r_[p[L.J0 : L.J5 + 1], p[L.M1 : L.M4 + 1]])
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for (a, b), k, c in zip(
        ((L.TH0, L.TH1), (L.TH2, L.TH3), (L.TH4, L.TH5)),
        p[L.K1 : L.K3 + 1],
        p[L.C1 : L.C3 + 1],
        strict=True,
    ):
        g = np.zeros(n)
        g[a], g[b] = 1.0, -1.0
        K += k * np.outer(g, g)
        C += c * np.outer(g, g)
    for i in range(4):
        K[L.Y1 + i, L.Y1 + i] += p[L.KY1 + i]
        C[L.Y1 + i, L.Y1 + i] += p[L.CY1 + i]
    for s, (tp, tw, rp, rw, yp, yw) in enumerate(
        ((L.TH1, L.TH2, L.RB1, L.RB2, L.Y1, L.Y2), (L.TH3, L.TH4, L.RB3, L.RB4, L.Y3, L.Y4))
    ):
        g = np.zeros(n)
        g[tp], g[tw], g[yp], g[yw] = p[rp], -p[rw], -1.0, 1.0
        K += _mesh_stiffness(p, s, models, mesh) * np.outer(g, g)
        C += p[L.CT1 + s] * np.outer(g, g)
    C[:6, :6] += np.diag(p[L.CV0 : L.CV0 + 6] + p[L.TC0 : L.TC0 + 6] / p[L.WS])
    keep = slice(1, None) if motor == "fixed" else slice(None)
    return M[keep, keep], C[keep, keep], K[keep, keep]


def _natural_frequencies(p, models, motor):
    M, _, K = _matrices(p, models, motor, "stiffest")
    return _angular_frequencies(M, K) / (2.0 * math.pi)


def _angular_frequencies(M, K):
    """Undamped angular frequencies [rad/s] of ``M q'' + K q = 0``, ascending."""
    return np.sqrt(np.clip(linalg.eigh(K, M, eigvals_only=True), 0.0, None))


_MARGIN = 1e-12  # |R|^2 - 1 below this counts as bounded (rounding of an undamped mode)


def rk4_stability(z):
    """The classical RK4 stability function ``R(z) = 1 + z + z²/2 + z³/6 + z⁴/24``."""
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))


def rk4_limit(lam) -> np.ndarray:
    """Exact RK4 step limit [s] of each eigenvalue ``lam`` [1/s]: the first ``h > 0``
    along the ray ``h lam`` at which ``|R(h lam)|`` reaches 1 (docs/model.md §6).

    On the imaginary axis that is ``2 sqrt(2) / |lam|``, on the negative real axis
    ``2.785 / |lam|``. An eigenvalue at 0 (a rigid-body mode) sets no limit (inf); one
    with ``Re lam > 0`` is unstable at every step (0).
    """
    lam = np.atleast_1d(np.asarray(lam, dtype=complex))
    size = np.abs(lam)
    limit = np.full(lam.shape, np.inf)
    live = size > 1e-9 * size.max(initial=0.0)
    u = lam[live] / size[live]
    # |R(s u)|^2 - 1 on a grid of s = h |lam| that brackets the region's boundary
    # (its radius is below 3.1 in every direction), then brentq on the first bracket
    s = np.linspace(0.0, 3.2, 3201)[1:]
    # (less a rounding margin, so that an undamped mode's |R| = 1 - s^6/72 + ... is not
    # taken for growth near s = 0)
    excess = np.abs(rk4_stability(s[:, None] * u)) ** 2 - 1.0 - _MARGIN
    out = np.zeros(u.shape)
    for j in range(u.size):
        above = np.nonzero(excess[:, j] > 0.0)[0]
        if above.size == 0 or above[0] == 0:
            continue  # unstable from the start (Re u > 0) or nowhere on the grid
        k = above[0]
        out[j] = optimize.brentq(
            lambda r, c=u[j]: abs(rk4_stability(r * c)) ** 2 - 1.0 - _MARGIN,
            s[k - 1],
            s[k],
            xtol=1e-15,
        )
    limit[live] = out / size[live]
    return limit


@functools.lru_cache(maxsize=4096)
def _eigen_limits(row: bytes, mesh_model: str, harmonics: int, motor: str):
    """``(exact RK4 step limit, highest undamped angular frequency)`` of one parameter
    row (its bytes, so that the result can be remembered)."""
    p = np.frombuffer(row)
    M, C, K = _matrices(p, (mesh_model, harmonics), motor, "stiffest")
    n = M.shape[0]
    minv = np.diag(1.0 / np.diag(M))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -minv @ C]])
    return float(rk4_limit(linalg.eigvals(A)).min()), _angular_frequencies(M, K).max()
