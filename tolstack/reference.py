"""The reference drive: every assumed value of the paper's drive, with its reason.

The paper gives only the first pinion (18 teeth), the overall ratio (100) and the
motion of its two experiments. Everything else below is an assumption for a
precision space actuator, written down once here and reused by the return-difference
study and the dynamics.

Geometry
    Two stages of 18/180 teeth: equal stage ratios (10 x 10) split a ratio of 100 with
    the least total gear size, and 18 teeth is the smallest 20° standard pinion
    free of undercut. Module 0.5 mm on both stages (fine-pitch instrument gearing,
    gears of 90 mm); face width 5 mm on stage 1 and 8 mm on stage 2, which carries
    ten times the torque.
Tolerances
    Radial tooth-thickness deviations (double-flank centre-distance shift, µm,
    backlash-opening) of a fine-mechanics fit: pinions tighter than wheels, stage 2
    looser than stage 1; centre distances ±10 / ±12 µm from a bored aluminium
    housing. They put the chain's probable maximum at about 5.8 arcmin, the value
    the paper reports (5.842').
Masses and inertias
    Solid steel disks (7850 kg/m³) of pitch diameter and face width; motor rotor
    2e-6 kg m² (a small brushless motor); load 5 kg m² (a deployable appendage
    on the output shaft).
Stiffness
    Mesh: ISO 6336 single-tooth stiffness c' = 14 N/(mm µm) per face width in
    single contact and 24.5 N/(mm µm) in double contact, so the mean over the
    contact ratio is ISO's c_gamma = c'(0.75 eps + 0.25) = 21.5 N/(mm µm).
    Bearings 2e7 N/m radially per gear (preloaded miniature ball bearings).
    Shafts G J_p / L of steel (G = 79.3 GPa): motor shaft d 4 mm L 20 mm,
    intermediate shaft d 6 mm L 15 mm. The load hangs on a torsionally soft output
    coupling of 400 N m/rad (a bellows coupling to the appendage), so that the paper's
    1 N m pulse twists it by 2.5 mrad, about twice the output backlash: the regime of
    the paper's Fig. 4, where the released load swings through the gap.
Damping
    Mesh damping ratio 0.05 (c_t = 2 zeta sqrt(k_mean m_e), docs/model.md §2), bearing
    damping ratio 0.05 on each gear mass, shaft damping ratio 0.02 on each shaft's
    two-inertia mode, and 0.05 for the output coupling on the load's mode.
Friction
    Only at the load's revolute joint (the paper adds friction to the rotating
    pairs; on the light gear shafts it would be negligible and numerically stiff):
    Coulomb 0.005 N m (a sealed payload bearing) smoothed over w_s = 1e-6 rad/s (the
    default of tolstack.train: a thousandth of the load's 1.05e-3 rad/s in experiment
    1), no viscous part.
"""

from __future__ import annotations

import math

import numpy as np

from tolstack.gears import Chain, Stage
from tolstack.tolerance import Deviation
from tolstack.train import DriveTrain

STEEL_DENSITY = 7850.0  # kg/m^3
SHEAR_MODULUS = 79.3e9  # Pa, steel
SINGLE_TOOTH_STIFFNESS = 14e9  # N/m per m of face width (ISO 6336 c')
DOUBLE_CONTACT_STIFFNESS = 24.5e9  # N/m per m of face width
BEARING_STIFFNESS = 2e7  # N/m
MESH_DAMPING_RATIO = 0.05
BEARING_DAMPING_RATIO = 0.05
SHAFT_DAMPING_RATIO = 0.02
COUPLING_STIFFNESS = 400.0  # N m/rad, output coupling to the load (k3)
COUPLING_DAMPING_RATIO = 0.05
MOTOR_INERTIA = 2e-6  # kg m^2
LOAD_INERTIA = 5.0  # kg m^2
LOAD_COULOMB_FRICTION = 0.005  # N m
FACE_WIDTHS = (5e-3, 8e-3)  # m, stage 1 and stage 2
SHAFTS = ((4e-3, 20e-3), (6e-3, 15e-3))  # (diameter, length) m of the shafts of k1, k2


def reference_chain() -> Chain:
    """The reference drive's two stages with their tolerances (see module docstring)."""
    s1 = Stage(
        module=0.5,
        teeth=(18, 180),
        pressure_angle=20.0,
        thickness=(Deviation(upper=30, lower=10), Deviation(upper=40, lower=15)),
        centre_distance=Deviation.symmetric(10),
    )
    s2 = Stage(
        module=0.5,
        teeth=(18, 180),
        pressure_angle=20.0,
        thickness=(Deviation(upper=45, lower=20), Deviation(upper=60, lower=25)),
        centre_distance=Deviation.symmetric(12),
    )
    return Chain([s1, s2])


def gear_disks(chain: Chain) -> tuple[list[float], list[float]]:
    """Masses [kg] and polar inertias [kg m^2] of the four gears as solid steel disks
    of pitch diameter and the stage's face width."""
    masses, inertias = [], []
    for stage, width in zip(chain.stages, FACE_WIDTHS, strict=True):
        for r_mm in stage.pitch_radii:
            r = r_mm * 1e-3
            m = STEEL_DENSITY * math.pi * r * r * width
            masses.append(m)
            inertias.append(0.5 * m * r * r)
    return masses, inertias


def shaft_stiffnesses() -> list[float]:
    """Torsional stiffness [N m/rad] ``k1, k2`` of the steel shafts (``G pi d^4 / 32 L``)
    and ``k3`` of the output coupling."""
    shafts = [SHEAR_MODULUS * math.pi * d**4 / (32.0 * length) for d, length in SHAFTS]
    return [*shafts, COUPLING_STIFFNESS]


def reference_drive() -> DriveTrain:
    """The reference drive as a dynamic system (see the module docstring)."""
    chain = reference_chain()
    masses, gear_inertias = gear_disks(chain)
    inertia = np.r_[MOTOR_INERTIA, gear_inertias, LOAD_INERTIA]
    base_radius = np.array([r * 1e-3 for s in chain.stages for r in s.base_radii])
    shafts = np.array(shaft_stiffnesses())
    ends = ((0, 1), (2, 3), (4, 5))
    j_eff = np.array([inertia[a] * inertia[b] / (inertia[a] + inertia[b]) for a, b in ends])
    zeta = np.array([SHAFT_DAMPING_RATIO, SHAFT_DAMPING_RATIO, COUPLING_DAMPING_RATIO])
    j_eff[2] = inertia[5]  # the coupling's damping is set on the load's mode
    bearing = np.full(4, BEARING_STIFFNESS)
    width = np.array(FACE_WIDTHS)
    friction_c = np.zeros(6)
    friction_c[5] = LOAD_COULOMB_FRICTION
    return DriveTrain(
        inertia=inertia,
        mass=np.array(masses),
        base_radius=base_radius,
        shaft_stiffness=shafts,
        shaft_damping=2.0 * zeta * np.sqrt(shafts * j_eff),
        bearing_stiffness=bearing,
        bearing_damping=2.0 * BEARING_DAMPING_RATIO * np.sqrt(bearing * np.array(masses)),
        mesh_stiffness_single=SINGLE_TOOTH_STIFFNESS * width,
        mesh_stiffness_double=DOUBLE_CONTACT_STIFFNESS * width,
        contact_ratio=np.array([s.contact_ratio for s in chain.stages]),
        mesh_damping_ratio=np.full(2, MESH_DAMPING_RATIO),
        pinion_teeth=np.array([float(s.teeth[0]) for s in chain.stages]),
        viscous_friction=np.zeros(6),
        coulomb_friction=friction_c,
    )
