"""The two-stage gear train as a dynamic system: its physical parameters by name,
its linearised matrices, natural frequencies and the stable RK4 step (MODEL.md §2, §4).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from tolstack import reference as ref
from tolstack import validation as check
from tolstack.kernel import layout as L
from tolstack.kernel.mesh import fourier_coefficients

MESH_MODELS = {
    "rectangular": L.MESH_RECTANGULAR,
    "fourier": L.MESH_FOURIER,
    "constant": L.MESH_CONSTANT,
}
BACKLASH_MODELS = {
    "dead_zone": L.BACKLASH_DEAD_ZONE,
    "paper": L.BACKLASH_PAPER,
    "none": L.BACKLASH_NONE,
}

STABILITY_RADIUS = 2.6  # |lambda dt| of classical RK4 near the imaginary axis (MODEL.md §4)
SAFETY_FACTOR = 0.5  # fraction of the stability limit used by stable_dt
MIN_STEPS_PER_PERIOD = 6  # steps per period of the highest mode, at least

# field name -> (number of values, rule, first kernel index)
_VECTOR_FIELDS = {
    "inertia": (6, "positive", L.J0),
    "mass": (4, "positive", L.M1),
    "base_radius": (4, "positive", L.RB1),
    "shaft_stiffness": (3, "positive", L.K1),
    "shaft_damping": (3, "non_negative", L.C1),
    "bearing_stiffness": (4, "positive", L.KY1),
    "bearing_damping": (4, "non_negative", L.CY1),
    "mesh_stiffness_single": (2, "positive", L.KS1),
    "mesh_stiffness_double": (2, "positive", L.KD1),
    "contact_ratio": (2, "positive", None),
    "mesh_damping_ratio": (2, "non_negative", None),
    "pinion_teeth": (2, "positive", L.ZP1),
    "viscous_friction": (6, "non_negative", L.CV0),
    "coulomb_friction": (6, "non_negative", L.TC0),
}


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
        Friction on shafts 0 (motor) .. 5 (load): ``cv w + Tc tanh(w / w_s)``.
    friction_smoothing_speed : float  [rad/s]
        ``w_s`` of the smoothed Coulomb friction.
    mesh_stiffness_model : {"rectangular", "fourier", "constant"}
    fourier_harmonics : int
        Harmonics of the Fourier mesh stiffness.
    backlash_model : {"dead_zone", "paper", "none"}
        Symmetric dead zone (default), the paper's start-up idle angle, or no backlash.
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
    friction_smoothing_speed: float = ref.FRICTION_SMOOTHING_SPEED
    mesh_stiffness_model: str = "rectangular"
    fourier_harmonics: int = 20
    backlash_model: str = "dead_zone"
    mesh_damping: np.ndarray | None = None

    def __post_init__(self):
        for name, (k, rule, _) in _VECTOR_FIELDS.items():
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
        check.integer_at_least("fourier_harmonics", self.fourier_harmonics, 1)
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

        Mesh damping is ``mesh_damping`` when given, else MODEL.md §2's from the
        mean mesh stiffness and the equivalent mass of each pair.
        """
        p = np.zeros((n, L.NPARAM))
        for name, (k, _, first) in _VECTOR_FIELDS.items():
            if first is not None:
                p[:, first : first + k] = np.broadcast_to(getattr(self, name), (n, k))
        p[:, L.SHARE1 : L.SHARE2 + 1] = np.broadcast_to(self.contact_ratio - 1.0, (n, 2))
        p[:, L.WS] = self.friction_smoothing_speed
        zeta = np.broadcast_to(self.mesh_damping_ratio, (n, 2))
        for s, (jp, jw, rp, rw) in enumerate(
            ((L.J1, L.J2, L.RB1, L.RB2), (L.J3, L.J4, L.RB3, L.RB4))
        ):
            k_mean = p[:, L.KS1 + s] + p[:, L.SHARE1 + s] * (p[:, L.KD1 + s] - p[:, L.KS1 + s])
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
        rows = [_natural_frequencies(p, self, motor) for p in self._rows()]
        return rows[0] if self.realizations is None else np.array(rows)

    def step_limits(self, motor: str = "fixed") -> tuple[float, float]:
        """``(stability_limit, stable_dt)`` [s] from one eigen-solve per distinct row."""
        rows = [_eigen_limits(p, self, motor) for p in _unique(self)]
        limit = min(lim for lim, _ in rows)
        dt = min(
            min(SAFETY_FACTOR * lim, 2.0 * math.pi / (MIN_STEPS_PER_PERIOD * omega))
            for lim, omega in rows
        )
        return limit, dt

    def stability_limit(self, motor: str = "fixed") -> float:
        """Largest stable RK4 step [s]: ``2.6 / max|lambda|`` over the eigenvalues of
        the linearised engaged system (smallest over realizations)."""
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
        return _matrices(self._rows()[0], self, motor, mesh)


def _unique(train: DriveTrain) -> np.ndarray:
    return np.unique(train._rows(), axis=0)


def _mesh_stiffness(p, s, train, mesh):
    ks, kd, share = p[L.KS1 + s], p[L.KD1 + s], p[L.SHARE1 + s]
    mean = ks + share * (kd - ks)
    if mesh == "mean" or train.mesh_stiffness_model == "constant":
        return mean
    if train.mesh_stiffness_model == "rectangular":
        return kd
    harmonics = train.fourier_harmonics
    a, b = fourier_coefficients(ks, kd, share, harmonics)
    phase = np.linspace(0.0, 2.0 * math.pi, 4001)[:, None]
    m = np.arange(1, harmonics + 1)
    return (mean + (a * np.cos(m * phase) + b * np.sin(m * phase)).sum(axis=1)).max()


def _matrices(p, train, motor, mesh):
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
        K += _mesh_stiffness(p, s, train, mesh) * np.outer(g, g)
        C += p[L.CT1 + s] * np.outer(g, g)
    C[:6, :6] += np.diag(p[L.CV0 : L.CV0 + 6] + p[L.TC0 : L.TC0 + 6] / p[L.WS])
    keep = slice(1, None) if motor == "fixed" else slice(None)
    return M[keep, keep], C[keep, keep], K[keep, keep]


def _natural_frequencies(p, train, motor):
    M, _, K = _matrices(p, train, motor, "stiffest")
    return _angular_frequencies(M, K) / (2.0 * math.pi)


def _angular_frequencies(M, K):
    """Undamped angular frequencies [rad/s] of ``M q'' + K q = 0``, ascending."""
    return np.sqrt(np.clip(linalg.eigh(K, M, eigvals_only=True), 0.0, None))


def _eigen_limits(p, train, motor):
    """``(2.6 / max|lambda|, highest undamped angular frequency)`` of one parameter row."""
    M, C, K = _matrices(p, train, motor, "stiffest")
    n = M.shape[0]
    minv = np.diag(1.0 / np.diag(M))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -minv @ C]])
    lam = np.abs(linalg.eigvals(A)).max()
    return STABILITY_RADIUS / lam, _angular_frequencies(M, K).max()


def reference_drive() -> DriveTrain:
    """The reference drive of :mod:`tolstack.reference` as a dynamic system."""
    chain = ref.reference_chain()
    masses, gear_inertias = ref.gear_disks(chain)
    inertia = np.r_[ref.MOTOR_INERTIA, gear_inertias, ref.LOAD_INERTIA]
    base_radius = np.array([r * 1e-3 for s in chain.stages for r in s.base_radii])
    shafts = np.array(ref.shaft_stiffnesses())
    ends = ((0, 1), (2, 3), (4, 5))
    j_eff = np.array([inertia[a] * inertia[b] / (inertia[a] + inertia[b]) for a, b in ends])
    zeta = np.array([ref.SHAFT_DAMPING_RATIO, ref.SHAFT_DAMPING_RATIO, ref.COUPLING_DAMPING_RATIO])
    j_eff[2] = inertia[5]  # the coupling's damping is set on the load's mode
    bearing = np.full(4, ref.BEARING_STIFFNESS)
    width = np.array(ref.FACE_WIDTHS)
    friction_c = np.zeros(6)
    friction_c[5] = ref.LOAD_COULOMB_FRICTION
    return DriveTrain(
        inertia=inertia,
        mass=np.array(masses),
        base_radius=base_radius,
        shaft_stiffness=shafts,
        shaft_damping=2.0 * zeta * np.sqrt(shafts * j_eff),
        bearing_stiffness=bearing,
        bearing_damping=2.0 * ref.BEARING_DAMPING_RATIO * np.sqrt(bearing * np.array(masses)),
        mesh_stiffness_single=ref.SINGLE_TOOTH_STIFFNESS * width,
        mesh_stiffness_double=ref.DOUBLE_CONTACT_STIFFNESS * width,
        contact_ratio=np.array([s.contact_ratio for s in chain.stages]),
        mesh_damping_ratio=np.full(2, ref.MESH_DAMPING_RATIO),
        pinion_teeth=np.array([float(s.teeth[0]) for s in chain.stages]),
        viscous_friction=np.zeros(6),
        coulomb_friction=friction_c,
    )
