"""The gear train of one to five stages as a dynamic system: its physical parameters by name,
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
from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.mesh import fourier_coefficients, mean_stiffness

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

# field name -> (the kind of element it has a value for, rule, its block of the kernel's
# parameter row (a field of tolstack.dynamics.kernel.layout.Parameters) or None)
_VECTOR_FIELDS = {
    "inertia": ("rotation", "positive", "j"),
    "mass": ("gear", "positive", "m"),
    "base_radius": ("gear", "positive", "rb"),
    "shaft_stiffness": ("shaft", "positive", "k"),
    "shaft_damping": ("shaft", "non_negative", "c"),
    "bearing_stiffness": ("gear", "positive", "ky"),
    "bearing_damping": ("gear", "non_negative", "cy"),
    "mesh_stiffness_single": ("stage", "positive", "ks"),
    "mesh_stiffness_double": ("stage", "positive", "kd"),
    "contact_ratio": ("stage", "positive", None),
    "mesh_damping_ratio": ("stage", "non_negative", None),
    "pinion_teeth": ("stage", "positive", "zp"),
    "viscous_friction": ("rotation", "non_negative", "cv"),
    "coulomb_friction": ("rotation", "non_negative", "tc"),
}
# fields that may be left out (None): name -> (kind of element, rule)
_OPTIONAL_FIELDS = {
    "mesh_damping": ("stage", "non_negative"),
    "eccentricity": ("gear", "non_negative"),
    "runout_phase": ("gear", "finite"),
    "pressure_angle": ("stage", "positive"),
}


def element_names(stages: int) -> dict[str, tuple[str, ...]]:
    """The elements of an ``n``-stage train by kind: ``rotation`` (motor, gear1..gear2n,
    load), ``gear``, ``shaft`` (shaft1..shaftn+1: motor-first pinion, between stages,
    output coupling) and ``stage`` (stage1..stagen)."""
    gears = tuple(f"gear{i}" for i in range(1, 2 * stages + 1))
    return {
        "rotation": ("motor", *gears, "load"),
        "gear": gears,
        "shaft": tuple(f"shaft{j}" for j in range(1, stages + 2)),
        "stage": tuple(f"stage{s}" for s in range(1, stages + 1)),
    }


def elements(stages: int) -> dict[str, tuple[str, ...]]:
    """The physical parameters a study can sample on an ``n``-stage train, with the
    names of their elements (every vector field but ``pinion_teeth``)."""
    names = element_names(stages)
    return {
        name: names[kind] for name, (kind, _, _) in _VECTOR_FIELDS.items() if name != "pinion_teeth"
    }


@dataclass(frozen=True, eq=False)
class DriveTrain:
    """Physical parameters of the (4N + 2)-DOF train of N stages (SI units; N = 1..5,
    10 DOF for the paper's two; docs/model.md §2).

    Every vector field takes one value per element (shape ``(k,)``) or one row per
    realization (shape ``(n, k)``); :func:`tolstack.simulate` broadcasts them, so a
    study can sample any parameter: ``train.replace(bearing_stiffness=rows)``. The
    stage count N is the length of ``contact_ratio``; stage ``s`` has pinion gear
    ``2s - 1`` and wheel gear ``2s`` (:func:`element_names`).

    Parameters
    ----------
    inertia : (2N + 2,)  [kg m^2]
        ``J0`` motor, ``J1..J2N`` gears, ``J2N+1`` load.
    mass : (2N,)  [kg]
        Gear masses ``m1..m2N`` on their bearings.
    base_radius : (2N,)  [m]
        Base radii ``rb1..rb2N``.
    shaft_stiffness, shaft_damping : (N + 1,)  [N m/rad], [N m s/rad]
        Shaft ``j`` joins rotation ``2j - 2`` to ``2j - 1``: ``k1, c1`` motor-gear 1, then
        the shafts between stages, ``k_N+1, c_N+1`` the output coupling to the load.
    bearing_stiffness, bearing_damping : (2N,)  [N/m], [N s/m]
        ``ky``, ``cy`` of each gear's support along the line of action.
    mesh_stiffness_single, mesh_stiffness_double : (N,)  [N/m]
        Each stage's mesh stiffness in single and double tooth contact.
    contact_ratio : (N,)
        Transverse contact ratio; the double-contact share is ``contact_ratio - 1``.
    mesh_damping_ratio : (N,)
        ``zeta`` of ``c_t = 2 zeta sqrt(k_mean m_e)``, ``m_e = 1/(rb_p^2/J_p + rb_w^2/J_w)``.
    mesh_damping : (N,) or None  [N s/m]
        ``c_t`` itself; when given, ``mesh_damping_ratio`` is not used.
    pinion_teeth : (N,)
        Teeth of each stage's pinion, whose angle sets the mesh phase ``z theta``.
    viscous_friction, coulomb_friction : (2N + 2,)  [N m s/rad], [N m]
        Friction on rotations 0 (motor) .. 2N + 1 (load): ``cv w`` plus Coulomb friction
        of level ``Tc`` that sticks a rotation at rest (the law of the step,
        docs/model.md §2); on the motor only when it is a torque-driven inertia (a fixed
        or speed-driven motor's motion is imposed).
    friction_smoothing_speed : float or None  [rad/s]
        None (default): the law of the step. A speed ``w_s``: the smoothed law
        ``Tc tanh(w / w_s)`` instead, whose slope ``Tc / w_s`` enters the stability
        limit; keep ``w_s`` well below the slowest operating speed of any shaft with
        friction (docs/model.md §2).
    mesh_stiffness_model : {"rectangular", "fourier", "constant"}
    fourier_harmonics : int
        Harmonics of the Fourier mesh stiffness.
    backlash_model : {"dead_zone", "paper", "none"}
        Symmetric dead zone (default); ``"paper"``, the paper's start-up idle angle read
        physically: the same dead zone with the teeth starting on the back flank, so
        that each pinion turns through ``2 b / r_b`` before first contact
        (docs/model.md §2); or no backlash.
    eccentricity : (2N,) or None  [m]
        Each gear's eccentricity ``e = F_r / 2``, half its radial runout; None: none.
        With runout the gap's width and centre follow the gears' angles (docs/model.md
        §2): ``w = sin(alpha_w) (e_p cos psi_p + e_w cos psi_w)`` on the half-gap and
        the transmission error ``v = cos(alpha_w) (e_w sin psi_w - e_p sin psi_p)`` on
        the deflection.
    runout_phase : (2N,) or None  [rad]
        The direction ``psi`` of each gear's eccentricity at t = 0, counted in the
        gear's sense of rotation from the ray along its stage's line of centres that
        points away from the mating gear (``gearG.runout_phase_rad`` of
        ``Chain.sample``; :meth:`Chain.runout_phases`); None: 0.
    pressure_angle : (N,) or None  [rad]
        Each stage's working pressure angle ``alpha_w``; needed with an eccentricity.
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
    friction_smoothing_speed: float | None = None
    mesh_stiffness_model: str = "rectangular"
    fourier_harmonics: int = 20
    backlash_model: str = "dead_zone"
    mesh_damping: np.ndarray | None = None
    eccentricity: np.ndarray | None = None
    runout_phase: np.ndarray | None = None
    pressure_angle: np.ndarray | None = None

    def __post_init__(self):
        ratio = check.numbers("contact_ratio", self.contact_ratio)
        stages = ratio.shape[-1] if ratio.ndim in (1, 2) else 0
        if not 1 <= stages <= L.MAX_STAGES:
            raise ValueError(
                f"`contact_ratio` = array of shape {ratio.shape}: must have shape (N,) or "
                f"(n, N), one value per stage, with 1 <= N <= {L.MAX_STAGES}."
            )
        names = element_names(stages)
        fields = {name: (kind, rule) for name, (kind, rule, _) in _VECTOR_FIELDS.items()}
        for name, (kind, rule) in (fields | _OPTIONAL_FIELDS).items():
            if name in _OPTIONAL_FIELDS and getattr(self, name) is None:
                continue
            k = len(names[kind])
            value = check.numbers(name, getattr(self, name))
            if value.ndim not in (1, 2) or value.shape[-1] != k:
                raise ValueError(
                    f"`{name}` = array of shape {value.shape}: must have shape ({k},) or "
                    f"(n, {k}), one value per {kind} of a {stages}-stage train."
                )
            object.__setattr__(self, name, check.array(name, value, value.shape, rule))
        if self.eccentric and self.pressure_angle is None:
            raise ValueError(
                "`pressure_angle` = None: must be given with an `eccentricity` (one working "
                "pressure angle per stage [rad]; the runout's terms need it)."
            )
        rows = self._row_counts()
        if len(rows) > 1:
            (a, first), (b, second) = list(rows.items())[:2]
            raise ValueError(
                f"`{second}` = array of {b} rows: must have the {a} per-realization rows of "
                f"`{first}` (every field given per realization needs one row each)."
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
        if self.friction_smoothing_speed is not None:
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

    @property
    def eccentric(self) -> bool:
        """Whether any gear has runout (an eccentricity above 0)."""
        return self.eccentricity is not None and bool(np.any(self.eccentricity > 0.0))

    @property
    def stages(self) -> int:
        """The number of stages N."""
        return self.contact_ratio.shape[-1]

    @property
    def elements(self) -> dict[str, tuple[str, ...]]:
        """The sampleable fields with the names of their elements (:func:`elements`)."""
        return elements(self.stages)

    def replace(self, **changes) -> DriveTrain:
        """A copy with fields changed (values or per-realization rows)."""
        return dataclasses.replace(self, **changes)

    @property
    def realizations(self) -> int | None:
        """Number of per-realization rows, or None when every field is one value."""
        return next(iter(self._row_counts()), None)  # one count: __post_init__ checks it

    def _row_counts(self) -> dict[int, str]:
        """Each number of per-realization rows given -> the first field given with it."""
        rows = {}
        for name in (*_VECTOR_FIELDS, *_OPTIONAL_FIELDS):
            value = getattr(self, name)
            if value is not None and value.ndim == 2:
                rows.setdefault(value.shape[0], name)
        return rows

    def parameters(self, n: int) -> np.ndarray:
        """Kernel parameter rows, shape (n, layout.parameters(N).size), SI units;
        half-gaps and the runout's blocks (:meth:`runout_rows`) left at 0.

        Mesh damping is ``mesh_damping`` when given, else docs/model.md §2's from the
        mean mesh stiffness and the equivalent mass of each pair.
        """
        N = self.stages
        P = L.parameters(N)
        p = np.zeros((n, P.size))
        for name, (_, _, block) in _VECTOR_FIELDS.items():
            if block is not None:
                value = getattr(self, name)
                first = getattr(P, block)
                p[:, first : first + value.shape[-1]] = np.broadcast_to(value, (n, value.shape[-1]))
        p[:, P.share : P.share + N] = np.broadcast_to(self.contact_ratio - 1.0, (n, N))
        p[:, P.ws] = self.friction_smoothing_speed or 0.0  # 0: the law of the step
        zeta = np.broadcast_to(self.mesh_damping_ratio, (n, N))
        for s in range(N):
            jp, jw, rp, rw = P.j + 2 * s + 1, P.j + 2 * s + 2, P.rb + 2 * s, P.rb + 2 * s + 1
            k_mean = mean_stiffness(p[:, P.ks + s], p[:, P.kd + s], p[:, P.share + s])
            m_e = 1.0 / (p[:, rp] ** 2 / p[:, jp] + p[:, rw] ** 2 / p[:, jw])
            p[:, P.ct + s] = 2.0 * zeta[:, s] * np.sqrt(k_mean * m_e)
        if self.mesh_damping is not None:
            p[:, P.ct : P.ct + N] = np.broadcast_to(self.mesh_damping, (n, N))
        return p

    def runout_geometry(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each gear's eccentricity [m] and its direction at t = 0 [rad], shape (n, 2N)
        each (0 where None), and each stage's working pressure angle [rad], shape (n, N),
        for ``n`` realizations: what the runout's terms are made of (docs/model.md §2)."""
        N = self.stages
        e = np.broadcast_to(0.0 if self.eccentricity is None else self.eccentricity, (n, 2 * N))
        phase = 0.0 if self.runout_phase is None else self.runout_phase
        return e, np.broadcast_to(phase, (n, 2 * N)), np.broadcast_to(self.pressure_angle, (n, N))

    def runout_rows(self, n: int, angles: np.ndarray) -> np.ndarray:
        """The kernel's runout blocks ``widen``, ``shift`` [m] and ``phase`` [rad] of
        ``n`` parameter rows, shape (n, 6N), for gears starting at ``angles`` [rad],
        shape (n, 2N): ``e sin(alpha_w)``, ``e cos(alpha_w)`` and the direction of each
        eccentricity at the gear's angle 0, so that at t = 0 it is ``runout_phase``."""
        e, psi, alpha = self.runout_geometry(n)
        alpha = np.repeat(alpha, 2, axis=1)
        return np.hstack([e * np.sin(alpha), e * np.cos(alpha), psi - angles])

    def _rows(self) -> np.ndarray:
        return self.parameters(self.realizations or 1)

    def natural_frequencies(self, motor: str = "fixed") -> np.ndarray:
        """Undamped natural frequencies [Hz] with every mesh engaged at its stiffest,
        ascending; shape (modes,), or (n, modes) for a per-realization train.

        ``motor="fixed"`` holds ``theta0`` (fixed or speed-driven motor, 4N + 1 modes);
        ``"free"`` includes the motor inertia (4N + 2 modes, one of them rigid-body at 0).
        """
        rows = [_natural_frequencies(p, self._models, motor) for p in self._rows()]
        return rows[0] if self.realizations is None else np.array(rows)

    @property
    def _models(self) -> tuple[int, str, int]:
        """The stage count and the switches the linearised matrices depend on besides
        the parameter rows."""
        return self.stages, self.mesh_stiffness_model, self.fourier_harmonics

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

        Degrees of freedom ``[theta0,] theta1..theta2N+1, y1..y2N``; meshes engaged with
        ``mesh="stiffest"`` or ``"mean"`` stiffness; the smoothed Coulomb friction (with
        a ``friction_smoothing_speed``) enters as its slope ``Tc / w_s`` at rest, the law
        of the step not at all (its slope ``1 / h`` is stable at every step ``h``). Only
        for a train without per-realization rows.
        """
        if self.realizations is not None:
            raise ValueError("`matrices`: the train has per-realization rows; use one row.")
        return _matrices(self._rows()[0], self._models, motor, mesh)


def _unique(train: DriveTrain) -> np.ndarray:
    return np.unique(train._rows(), axis=0)


def _mesh_stiffness(p, s, models, mesh):
    stages, model, harmonics = models
    P = L.parameters(stages)
    ks, kd, share = p[P.ks + s], p[P.kd + s], p[P.share + s]
    mean = mean_stiffness(ks, kd, share)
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
    stages = models[0]
    P = L.parameters(stages)
    n, rot, gears = L.degrees_of_freedom(stages), L.rotations(stages), 2 * stages
    M = np.diag(np.r_[p[P.j : P.j + rot], p[P.m : P.m + gears]])
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for j in range(stages + 1):  # shaft j + 1 joins rotations 2j and 2j + 1
        g = np.zeros(n)
        g[2 * j], g[2 * j + 1] = 1.0, -1.0
        K += p[P.k + j] * np.outer(g, g)
        C += p[P.c + j] * np.outer(g, g)
    for i in range(gears):
        K[rot + i, rot + i] += p[P.ky + i]
        C[rot + i, rot + i] += p[P.cy + i]
    for s in range(stages):
        g = np.zeros(n)
        g[2 * s + 1], g[2 * s + 2] = p[P.rb + 2 * s], -p[P.rb + 2 * s + 1]
        g[rot + 2 * s], g[rot + 2 * s + 1] = -1.0, 1.0
        K += _mesh_stiffness(p, s, models, mesh) * np.outer(g, g)
        C += p[P.ct + s] * np.outer(g, g)
    # the smoothed law's slope T_c / w_s; the law of the step (w_s = 0) has none
    slope = p[P.tc : P.tc + rot] / p[P.ws] if p[P.ws] > 0.0 else 0.0
    C[:rot, :rot] += np.diag(p[P.cv : P.cv + rot] + slope)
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
def _eigen_limits(row: bytes, stages: int, mesh_model: str, harmonics: int, motor: str):
    """``(exact RK4 step limit, highest undamped angular frequency)`` of one parameter
    row (its bytes, so that the result can be remembered)."""
    p = np.frombuffer(row)
    M, C, K = _matrices(p, (stages, mesh_model, harmonics), motor, "stiffest")
    n = M.shape[0]
    minv = np.diag(1.0 / np.diag(M))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -minv @ C]])
    return float(rk4_limit(linalg.eigvals(A)).min()), _angular_frequencies(M, K).max()
