"""An independent, plain-numpy statement of the equations of docs/model.md §2 (paper eqs. 1-8),
written from the specification and not from the kernel, for cross-checks.

Parameters come as a dict of named SI values so that no kernel index layout is used.
"""

import math

import numpy as np


def named(train, gaps):
    """Named parameters of a one-row train (public fields only) and half-gaps [m]."""
    J = train.inertia
    m = train.mass
    rb = train.base_radius
    ks, kd = train.mesh_stiffness_single, train.mesh_stiffness_double
    share = train.contact_ratio - 1.0
    ct = []
    for s, (p, w) in enumerate(((1, 2), (3, 4))):
        k_mean = ks[s] + share[s] * (kd[s] - ks[s])
        m_e = 1.0 / (rb[p - 1] ** 2 / J[p] + rb[w - 1] ** 2 / J[w])
        ct.append(2 * train.mesh_damping_ratio[s] * math.sqrt(k_mean * m_e))
    return dict(
        J=J,
        m=m,
        rb=rb,
        k=train.shaft_stiffness,
        c=train.shaft_damping,
        ky=train.bearing_stiffness,
        cy=train.bearing_damping,
        ks=ks,
        kd=kd,
        share=share,
        z=train.pinion_teeth,
        ct=ct,
        b=gaps,
        cv=train.viscous_friction,
        tc=train.coulomb_friction,
        ws=train.friction_smoothing_speed,
        mesh=train.mesh_stiffness_model,
        backlash=train.backlash_model,
    )


def mesh_stiffness(P, s, phase):
    mean = P["ks"][s] + P["share"][s] * (P["kd"][s] - P["ks"][s])
    if P["mesh"] == "constant":
        return mean
    u = phase / (2 * math.pi) % 1.0
    return P["kd"][s] if u < P["share"][s] else P["ks"][s]


def mesh_force(P, s, delta, ddelta, phase):
    k, c, b = mesh_stiffness(P, s, phase), P["ct"][s], P["b"][s]
    if P["backlash"] == "none":
        return k * delta + c * ddelta
    if abs(delta) <= b:
        return 0.0
    return k * (delta - math.copysign(b, delta)) + c * ddelta


def rhs(t, x, P, motor_speed=0.0, load_torque=lambda t: 0.0):
    """State ``[th0..th5, y1..y4, w0..w5, u1..u4]``; the motor turns at ``motor_speed``."""
    th, y, w, u = x[0:6], x[6:10], x[10:16], x[16:20]
    rb, k, c, J, m = P["rb"], P["k"], P["c"], P["J"], P["m"]
    d1 = rb[0] * th[1] - rb[1] * th[2] - y[0] + y[1]
    d2 = rb[2] * th[3] - rb[3] * th[4] - y[2] + y[3]
    dd1 = rb[0] * w[1] - rb[1] * w[2] - u[0] + u[1]
    dd2 = rb[2] * w[3] - rb[3] * w[4] - u[2] + u[3]
    F1 = mesh_force(P, 0, d1, dd1, P["z"][0] * th[1])
    F2 = mesh_force(P, 1, d2, dd2, P["z"][1] * th[3])
    Tf = P["cv"] * w + P["tc"] * np.tanh(w / P["ws"])
    a = np.zeros(10)
    a[1] = (k[0] * (th[0] - th[1]) + c[0] * (w[0] - w[1]) - rb[0] * F1 - Tf[1]) / J[1]
    a[2] = (-k[1] * (th[2] - th[3]) - c[1] * (w[2] - w[3]) + rb[1] * F1 - Tf[2]) / J[2]
    a[3] = (k[1] * (th[2] - th[3]) + c[1] * (w[2] - w[3]) - rb[2] * F2 - Tf[3]) / J[3]
    a[4] = (-k[2] * (th[4] - th[5]) - c[2] * (w[4] - w[5]) + rb[3] * F2 - Tf[4]) / J[4]
    a[5] = (k[2] * (th[4] - th[5]) + c[2] * (w[4] - w[5]) - load_torque(t) - Tf[5]) / J[5]
    a[6] = (-P["ky"][0] * y[0] - P["cy"][0] * u[0] + F1) / m[0]
    a[7] = (-P["ky"][1] * y[1] - P["cy"][1] * u[1] - F1) / m[1]
    a[8] = (-P["ky"][2] * y[2] - P["cy"][2] * u[2] + F2) / m[2]
    a[9] = (-P["ky"][3] * y[3] - P["cy"][3] * u[3] - F2) / m[3]
    v = np.r_[motor_speed, w[1:], u]
    return np.r_[v, a]


def jacobian(P):
    """State matrix of the linear system (``backlash="none"``, constant mesh, no
    Coulomb friction), by unit perturbations of the exactly linear ``rhs``."""
    A = np.zeros((20, 20))
    for j in range(20):
        e = np.zeros(20)
        e[j] = 1.0
        A[:, j] = rhs(0.0, e, P)
    A[0, :] = 0.0  # fixed motor
    A[:, 0] = np.where(np.arange(20) == 0, 0.0, A[:, 0])
    return A


def energy(P, x):
    """Kinetic plus elastic energy [J] of states ``x`` (20, T) of a constant-mesh train
    with dead-zone (or no) backlash."""
    th, y, w, u = x[0:6], x[6:10], x[10:16], x[16:20]
    rb, k = P["rb"], P["k"]
    T = 0.5 * (P["J"][:, None] * w**2).sum(0) + 0.5 * (P["m"][:, None] * u**2).sum(0)
    V = 0.5 * (
        k[0] * (th[0] - th[1]) ** 2 + k[1] * (th[2] - th[3]) ** 2 + k[2] * (th[4] - th[5]) ** 2
    )
    V = V + 0.5 * (P["ky"][:, None] * y**2).sum(0)
    d = (rb[0] * th[1] - rb[1] * th[2] - y[0] + y[1], rb[2] * th[3] - rb[3] * th[4] - y[2] + y[3])
    for s in range(2):
        kmean = P["ks"][s] + P["share"][s] * (P["kd"][s] - P["ks"][s])
        gap = 0.0 if P["backlash"] == "none" else P["b"][s]
        V = V + 0.5 * kmean * np.maximum(np.abs(d[s]) - gap, 0.0) ** 2
    return T + V
