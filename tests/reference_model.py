"""An independent, plain-numpy statement of the equations of docs/model.md §2 (paper eqs.
1-8 for two stages) for a train of N stages, written from the specification and not from
the kernel, for cross-checks.

Parameters come as a dict of named SI values so that no kernel index layout is used.
Runout is stated as plane geometry (docs/model.md §2, "Runout"): each stage in its own
frame, x along the line of centres from pinion to wheel, the pinion turning
counter-clockwise and the wheel clockwise (their positive senses), the drive flanks'
line of action ``n_d = (sin a, cos a)`` and the back flanks' ``n_b = (sin a, -cos a)``
(both push the wheel away); each gear's tooth circle is its axis moved by its
eccentricity vector, and each flank's clearance is the gap less what the two vectors
close along that flank's normal. The state is
``[theta_0..theta_{2N+1}, y_1..y_{2N}, omega_0..omega_{2N+1}, u_1..u_{2N}]``: motor,
the gears (stage s: pinion 2s - 1, wheel 2s), load; then the gear centres.
"""

import math

import numpy as np


def named(train, gaps, start=None):
    """Named parameters of a one-row train (public fields only) and half-gaps [m]; with
    runout, ``start`` is the initial state, at which ``gaps`` and the train's runout
    phases hold."""
    J = train.inertia
    rb = train.base_radius
    ks, kd = train.mesh_stiffness_single, train.mesh_stiffness_double
    share = train.contact_ratio - 1.0
    ct = []
    for s in range(len(ks)):
        pinion, wheel = 2 * s + 1, 2 * s + 2  # their rotations; base radii at rotation - 1
        k_mean = ks[s] + share[s] * (kd[s] - ks[s])
        m_e = 1.0 / (rb[pinion - 1] ** 2 / J[pinion] + rb[wheel - 1] ** 2 / J[wheel])
        ct.append(2 * train.mesh_damping_ratio[s] * math.sqrt(k_mean * m_e))
    P = dict(
        N=len(ks),
        J=J,
        m=train.mass,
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
        e=np.zeros(2 * len(ks)) if train.eccentricity is None else train.eccentricity,
        body_phase=np.zeros(2 * len(ks)),
        alpha=train.pressure_angle,
    )
    if start is not None and np.any(P["e"] > 0.0):
        # the runout phases hold at t = 0: fixed in each gear at its starting angle; the
        # gaps given are those at t = 0, so the cycle's mean gap adds back what the
        # starting vectors close along the line of centres
        P["body_phase"] = train.runout_phase - np.asarray(start)[1 : 2 * len(ks) + 1]
        th = np.asarray(start)[: 2 * len(ks) + 2]
        P["b"] = np.array(
            [
                b
                + (eccentric_vectors(P, s, th)[0][0] - eccentric_vectors(P, s, th)[1][0])
                * math.sin(P["alpha"][s])
                for s, b in enumerate(gaps)
            ]
        )
    return P


def eccentric_vectors(P, s, th, w=None):
    """Stage ``s``'s eccentricity vectors (pinion ``u``, wheel ``v``) in its frame at
    the rotations ``th``, and with the speeds ``w`` their time derivatives."""
    e, phi = P["e"], P["body_phase"]
    psi_p = th[2 * s + 1] + phi[2 * s]
    psi_w = th[2 * s + 2] + phi[2 * s + 1]
    # the pinion's vector at psi_p counter-clockwise from -x; the wheel's at psi_w
    # clockwise from +x
    u = e[2 * s] * np.array([-math.cos(psi_p), -math.sin(psi_p)])
    v = e[2 * s + 1] * np.array([math.cos(psi_w), -math.sin(psi_w)])
    if w is None:
        return u, v
    du = e[2 * s] * w[2 * s + 1] * np.array([math.sin(psi_p), -math.cos(psi_p)])
    dv = e[2 * s + 1] * w[2 * s + 2] * np.array([-math.sin(psi_w), -math.cos(psi_w)])
    return u, v, du, dv


def eccentric_force(P, s, delta, ddelta, th, w):
    """Stage ``s``'s mesh force with runout: each flank in contact where its clearance
    is below 0, pressed by ``k`` times the overlap and damped on the overlap's rate."""
    k, c, b = mesh_stiffness(P, s, P["z"][s] * th[2 * s + 1]), P["ct"][s], P["b"][s]
    a = P["alpha"][s]
    u, v, du, dv = eccentric_vectors(P, s, th, w)
    n_drive, n_back = np.array([math.sin(a), math.cos(a)]), np.array([math.sin(a), -math.cos(a)])
    if P["backlash"] == "none":  # one flank pair, along the drive line, always engaged
        return k * (delta + (u - v) @ n_drive) + c * (ddelta + (du - dv) @ n_drive)
    drive = b - delta - (u - v) @ n_drive  # clearances, and their rates
    back = b + delta - (u - v) @ n_back
    d_drive = -ddelta - (du - dv) @ n_drive
    d_back = ddelta - (du - dv) @ n_back
    force = 0.0
    if drive < 0.0:
        force += -k * drive - c * d_drive
    if back < 0.0:
        force -= -k * back - c * d_back
    return force


def size(P):
    """``(rotations, gears)`` of the train: 2N + 2 and 2N."""
    return 2 * P["N"] + 2, 2 * P["N"]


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


def frozen_force(P, s, delta, ddelta, contact, region):
    """Stage ``s``'s mesh force [N] in a frozen mode: the dead zone's branch ``contact``
    (+1 drive flank, ``k (delta - b) + c ddelta``; 0 gap, none; -1 back flank,
    ``k (delta + b) + c ddelta``) whatever ``delta`` [m] is, and the rectangular
    stiffness of mesh-phase ``region`` (:func:`region`): ``k_d`` even, ``k_s`` odd."""
    if contact == 0:
        return 0.0 * delta
    k = P["kd"][s] if region % 2 == 0 else P["ks"][s]
    return k * (delta - contact * P["b"][s]) + P["ct"][s] * ddelta


def region(P, s, phase):
    """The rectangular stiffness's region of stage ``s`` at mesh phase ``phase`` [rad]:
    ``2n`` on the double contact ``[2 pi n, 2 pi (n + share))``, ``2n + 1`` on the
    single contact after it; :func:`boundary` is where region ``m`` starts."""
    n = math.floor(phase / (2 * math.pi))
    return 2 * n + int(phase / (2 * math.pi) - n >= P["share"][s])


def boundary(P, s, m):
    """Mesh phase [rad] where stage ``s``'s stiffness region ``m`` starts."""
    return 2 * math.pi * (m // 2 + P["share"][s] * (m % 2))


def deflections(P, th, y):
    """Each stage's mesh deflection ``rb_p theta_p - rb_w theta_w - y_p + y_w``."""
    rb = P["rb"]
    return [
        rb[2 * s] * th[2 * s + 1] - rb[2 * s + 1] * th[2 * s + 2] - y[2 * s] + y[2 * s + 1]
        for s in range(P["N"])
    ]


def rhs(t, x, P, motor_speed=0.0, load_torque=lambda t: 0.0):
    """``dx/dt``; the motor turns at ``motor_speed`` (its angle is imposed), Coulomb
    friction ``Tc tanh(w / w_s)``, or ``Tc sign(w)`` without a smoothing speed."""
    rot, gears = size(P)
    w = x[rot + gears : rot + gears + rot]
    torque, lateral = torques(t, x, P, load_torque)
    # the smoothed law where the train has a smoothing speed; else its limit, sign(w),
    # the law of the step's too for a rotation that never stops (stick_slip: one that does)
    shape = np.tanh(w / P["ws"]) if P["ws"] else np.sign(w)
    torque = torque - P["tc"] * shape
    a = np.r_[torque / P["J"], lateral / P["m"]]
    a[0] = 0.0  # the motor's motion is imposed
    v = np.r_[motor_speed, w[1:], x[rot + gears + rot :]]
    return np.r_[v, a]


def torques(t, x, P, load_torque, motor_torque=lambda t: 0.0, mode=None):
    """Every torque [N m] on each rotation but its Coulomb friction (the motor torque
    on the motor), and each gear centre's force [N]; with ``mode``, each stage's
    ``(contact, region)``, the mesh forces of :func:`frozen_force`."""
    rot, gears = size(P)
    dof = rot + gears
    th, y, w, u = x[:rot], x[rot:dof], x[dof : dof + rot], x[dof + rot :]
    rb, k, c = P["rb"], P["k"], P["c"]
    pairs = enumerate(zip(deflections(P, th, y), deflections(P, w, u), strict=True))
    if mode is not None:
        F = [frozen_force(P, s, d, dd, *mode[s]) for s, (d, dd) in pairs]
    elif np.any(P["e"] > 0.0):
        F = [eccentric_force(P, s, d, dd, th, w) for s, (d, dd) in pairs]
    else:
        F = [mesh_force(P, s, d, dd, P["z"][s] * th[2 * s + 1]) for s, (d, dd) in pairs]
    # torque each shaft j passes from rotation 2j to rotation 2j + 1
    shaft = [
        k[j] * (th[2 * j] - th[2 * j + 1]) + c[j] * (w[2 * j] - w[2 * j + 1])
        for j in range(P["N"] + 1)
    ]
    torque = -P["cv"] * w
    torque[0] += motor_torque(t)
    for j, T in enumerate(shaft):
        torque[2 * j] -= T
        torque[2 * j + 1] += T
    for s, f in enumerate(F):
        torque[2 * s + 1] -= rb[2 * s] * f  # the pinion drives the mesh
        torque[2 * s + 2] += rb[2 * s + 1] * f  # the wheel is driven by it
    torque[-1] -= load_torque(t)
    lateral = -P["ky"] * y - P["cy"] * u + np.repeat(F, 2) * np.tile([1.0, -1.0], P["N"])
    return torque, lateral


def stick_slip(P, x0, times, motor_torque, load_torque=lambda t: 0.0, max_step=1e-5):
    """The exact Coulomb law ``T_f in Tc Sign(w)`` on every rotation with ``Tc > 0``
    under a torque-driven motor, event by event: between events each such rotation
    slips (friction ``Tc sign(w)``, its sign fixed) or sticks (``w = 0`` held, friction
    whatever balances the rest); a slipping rotation whose speed reaches 0 sticks where
    the rest of its torque is within ``Tc``, else slips on the other way; a stuck one
    breaks away where the rest of its torque reaches ``Tc``. Each piece by DOP853
    (rtol 1e-11, steps of at most ``max_step`` [s]) from ``x0`` at 0 to ``times[-1]``;
    the states at ``times`` [s], shape (state, len(times)), and the number of events."""
    from scipy import integrate

    rot, gears = size(P)
    dof = rot + gears
    rough = [i for i in range(rot) if P["tc"][i] > 0.0]

    def rest(t, x):
        return torques(t, x, P, load_torque, motor_torque)[0]

    def f(t, x, mode):
        torque, lateral = torques(t, x, P, load_torque, motor_torque)
        for i, m in zip(rough, mode, strict=True):
            torque[i] = 0.0 if m == 0 else torque[i] - m * P["tc"][i]
        return np.r_[x[dof:], torque / P["J"], lateral / P["m"]]

    def hook(i, m):
        def stops(t, x, mode):
            return x[dof + i]

        def breaks_away(t, x, mode):
            return abs(rest(t, x)[i]) - P["tc"][i]

        event = stops if m != 0 else breaks_away
        # a speed that runs through 0 against the slip; a torque that grows out of Tc
        event.terminal, event.direction = True, -m if m != 0 else 1.0
        return event

    def moving(t, x, i, stuck):
        """The mode of rotation ``i`` at rest at (t, x): a stuck one breaks away (its
        event), a stopping one sticks where the rest is within ``Tc``."""
        torque = rest(t, x)[i]
        return np.sign(torque) if stuck or abs(torque) > P["tc"][i] else 0.0

    x = np.array(x0, dtype=float)
    mode = [np.sign(x[dof + i]) or moving(0.0, x, i, False) for i in rough]
    t, pieces, events = 0.0, [], 0
    while t < times[-1]:
        sol = integrate.solve_ivp(
            f,
            (t, times[-1]),
            x,
            method="DOP853",
            rtol=1e-11,
            atol=1e-16,
            events=[hook(i, m) for i, m in zip(rough, mode, strict=True)],
            dense_output=True,
            args=(mode,),
            max_step=max_step,  # so that no event hides inside one step
        )
        pieces += _at_times(sol, times, t, sol.t[-1], first=not pieces)
        t, x = sol.t[-1], sol.y[:, -1].copy()
        if sol.status == 1:
            events += 1
            mode = list(mode)
            for k, (i, hit) in enumerate(zip(rough, sol.t_events, strict=True)):
                if hit.size:
                    x[dof + i] = 0.0
                    mode[k] = moving(t, x, i, mode[k] == 0)
    return np.concatenate(pieces, axis=1), events


def _at_times(sol, times, t0, t1, first):
    """A piece's dense output ``sol`` at the output ``times`` [s] within (t0, t1], from
    t0 itself for the ``first`` piece: a list of the one array, or empty."""
    inside = ((times >= t0) if first else (times > t0)) & (times <= t1)
    return [sol.sol(times[inside])] if inside.any() else []


def affine(P, mode, motor_speed=0.0, torque_driven=False):
    """The train in a frozen ``mode`` (:func:`frozen_force` per stage) is linear:
    ``dx/dt = A x + f0`` without the excitations; ``(A, f0)`` from :func:`torques` by
    unit states. The motor turns at ``motor_speed`` [rad/s] or, ``torque_driven``, is a
    free inertia; no Coulomb friction."""
    rot, gears = size(P)
    dof = rot + gears

    def f(x):
        torque, lateral = torques(0.0, x, P, lambda t: 0.0, mode=mode)
        a, v = np.r_[torque / P["J"], lateral / P["m"]], x[dof:].copy()
        if not torque_driven:
            a[0], v[0] = 0.0, motor_speed
        return np.r_[v, a]

    f0 = f(np.zeros(2 * dof))
    return np.column_stack([f(e) - f0 for e in np.eye(2 * dof)]), f0


def located(
    P, x0, times, motor_speed=0.0, load_torque=None, motor_torque=None, breaks=(), max_step=1e-6
):
    """The dead-zone train of rectangular mesh stiffness and no Coulomb friction, event
    by event: between events each stage's mode (its contact +1 / 0 / -1 and stiffness
    region) is frozen and the train linear (:func:`affine`), integrated by DOP853
    (rtol 1e-11, steps of at most ``max_step`` [s]); an event is an edge ``delta = +-b``
    [m] or a region boundary of the mesh phase ``z theta_p`` crossed (terminal, the mode
    switched at it), ``breaks`` [s] the excitations' kinks (the Step ends), where a piece
    ends too. The motor is torque-driven under ``motor_torque(t)`` [N m] where given,
    else turns at ``motor_speed`` [rad/s]; ``load_torque(t)`` [N m] on the load.
    Returns a dict: ``x`` the states at ``times`` [s] (from ``x0`` at 0), shape (state,
    len(times)); per stage ``impacts`` (gap into contact) and ``losses`` (contact into
    gap), ``force_peak`` [N] the peak ``|F|`` (in the new mode at each event too; the
    dense output sampled 8 times a step, its largest sample refined) and
    ``deflection_peak`` [m] the peak ``|delta|``; ``events`` their total number."""
    from scipy import integrate, optimize

    if np.any(P["tc"] > 0.0) or (P["mesh"], P["backlash"]) != ("rectangular", "dead_zone"):
        raise ValueError("located: a dead-zone, rectangular train without Coulomb friction")
    rot, gears = size(P)
    dof, N = rot + gears, P["N"]
    D = np.array(deflections(P, np.eye(2 * dof)[:rot], np.eye(2 * dof)[rot:dof]))  # delta = D x
    dD = np.c_[np.zeros((N, dof)), D[:, :dof]]  # its rate
    pinion = np.eye(2 * dof)[[2 * s + 1 for s in range(N)]] * np.asarray(P["z"])[:, None]
    load = (lambda t: 0.0) if load_torque is None else load_torque
    drive = motor_torque is not None
    systems = {}

    def system(mode):
        if mode not in systems:
            systems[mode] = affine(P, mode, motor_speed, drive)
        return systems[mode]

    def rhs(t, x, A, f0):
        dx = A @ x + f0
        dx[dof + rot - 1] -= load(t) / P["J"][-1]
        if drive:
            dx[dof] += motor_torque(t) / P["J"][0]
        return dx

    def edge(row, level, direction, s, change, closed=False):
        """The event of ``row @ x`` passing ``level`` in ``direction``; ``closed``: the
        level itself belongs to the mode left (an edge of the gap; a region's start)."""

        def g(t, x, *args):
            v = row @ x - level
            return -direction * 1e-300 if closed and v == 0.0 else v

        g.terminal, g.direction, g.change = True, direction, (s, change)
        return g

    def hooks(mode):
        out = []
        for s, (contact, m) in enumerate(mode):
            b = P["b"][s]
            if contact == 0:  # a gap closes on the drive or on the back flank
                out += [
                    edge(D[s], b, 1.0, s, ("contact", 1), closed=True),
                    edge(D[s], -b, -1.0, s, ("contact", -1), closed=True),
                ]
            else:  # a flank lets go
                out.append(edge(D[s], contact * b, -contact, s, ("contact", 0)))
            out += [  # the mesh phase leaves its stiffness region, forward or back
                edge(pinion[s], boundary(P, s, m + 1), 1.0, s, ("region", m + 1)),
                edge(pinion[s], boundary(P, s, m), -1.0, s, ("region", m - 1), closed=True),
            ]
        return out

    def peak(value, sol, t0, t1):
        """The largest ``|value(x)|`` on the piece [t0, t1]: dense samples, refined."""
        g = np.unique(np.r_[t0, sol.t[(sol.t > t0) & (sol.t < t1)], t1])
        grid = np.unique(g[:-1, None] + np.diff(g)[:, None] * np.linspace(0.0, 1.0, 9))
        v = np.abs(value(sol.sol(grid)))
        j, best = np.argmax(v, axis=1), v.max(axis=1)
        for s in range(N):
            lo, hi = grid[max(j[s] - 1, 0)], grid[min(j[s] + 1, grid.size - 1)]
            if hi > lo:
                r = optimize.minimize_scalar(
                    lambda t, s=s: -abs(value(sol.sol(t))[s]),
                    bounds=(lo, hi),
                    method="bounded",
                    options={"xatol": 1e-14},
                )
                best[s] = max(best[s], -r.fun)
        return best

    x = np.array(x0, dtype=float)
    mode = tuple(
        (int(np.sign(d)) if abs(d) > P["b"][s] else 0, region(P, s, pinion[s] @ x))
        for s, d in enumerate(D @ x)
    )
    stops = np.unique(np.r_[[b for b in breaks if 0.0 < b < times[-1]], times[-1]])
    t, pieces, events = 0.0, [], 0
    impacts, losses = np.zeros(N, dtype=int), np.zeros(N, dtype=int)
    force_peak, deflection_peak = np.zeros(N), np.zeros(N)
    while t < times[-1]:
        A, f0 = system(mode)
        events_now = hooks(mode)
        sol = integrate.solve_ivp(
            rhs,
            (t, stops[stops > t][0]),
            x,
            method="DOP853",
            rtol=1e-11,
            atol=1e-20,
            events=events_now,
            dense_output=True,
            args=(A, f0),
            max_step=max_step,
        )
        assert sol.success, sol.message
        t1 = sol.t[-1]

        def force(X, mode=mode):
            return np.array([frozen_force(P, s, D[s] @ X, dD[s] @ X, *mode[s]) for s in range(N)])

        if t1 > t:  # else an event at the piece's start
            force_peak = np.maximum(force_peak, peak(force, sol, t, t1))
            deflection_peak = np.maximum(deflection_peak, peak(lambda X: D @ X, sol, t, t1))
            pieces += _at_times(sol, times, t, t1, first=not pieces)
        t, x = t1, sol.y[:, -1].copy()
        if sol.status == 1:
            mode = [list(m) for m in mode]
            for g, hit in zip(events_now, sol.t_events, strict=True):
                if hit.size:
                    events += 1
                    s, (kind, value) = g.change
                    if kind == "contact":
                        impacts[s] += mode[s][0] == 0
                        losses[s] += value == 0
                        mode[s][0] = value
                    else:
                        mode[s][1] = value
            mode = tuple(tuple(m) for m in mode)
    return dict(
        x=np.concatenate(pieces, axis=1),
        impacts=impacts,
        losses=losses,
        force_peak=force_peak,
        deflection_peak=deflection_peak,
        events=events,
    )


def rk4(P, x0, dt, steps, every, motor_speed):
    """Classical RK4 of :func:`rhs` from ``x0`` over ``steps`` steps of ``dt`` [s] under
    a motor turning at ``motor_speed``; the states every ``every`` steps, shape
    (state, points)."""
    x, out = np.array(x0, dtype=float), [np.array(x0, dtype=float)]
    for i in range(steps):
        t = i * dt
        k1 = rhs(t, x, P, motor_speed)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1, P, motor_speed)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2, P, motor_speed)
        k4 = rhs(t + dt, x + dt * k3, P, motor_speed)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (i + 1) % every == 0:
            out.append(x)
    return np.array(out).T


def jacobian(P):
    """State matrix of the linear system (``backlash="none"``, constant mesh, no
    Coulomb friction), by unit perturbations of the exactly linear ``rhs``."""
    n = 2 * sum(size(P))
    A = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        A[:, j] = rhs(0.0, e, P)
    A[0, :] = 0.0  # fixed motor
    A[:, 0] = np.where(np.arange(n) == 0, 0.0, A[:, 0])
    return A


def mass_and_stiffness(P):
    """Diagonal mass and the stiffness matrix ``M q'' = -K q`` of the linear system
    (fixed motor: rows and columns of rotation 0 dropped), from :func:`jacobian`."""
    dof = sum(size(P))
    M = np.r_[P["J"], P["m"]]
    K = -jacobian(P)[dof:, :dof] * M[:, None]
    return np.diag(M[1:]), K[1:, 1:]


def energy(P, x):
    """Kinetic plus elastic energy [J] of states ``x`` (4N + 2 positions and velocities,
    T) of a constant-mesh train with dead-zone (or no) backlash."""
    rot, gears = size(P)
    dof = rot + gears
    th, y, w, u = x[:rot], x[rot:dof], x[dof : dof + rot], x[dof + rot :]
    T = 0.5 * (P["J"][:, None] * w**2).sum(0) + 0.5 * (P["m"][:, None] * u**2).sum(0)
    V = 0.5 * sum(P["k"][j] * (th[2 * j] - th[2 * j + 1]) ** 2 for j in range(P["N"] + 1))
    V = V + 0.5 * (P["ky"][:, None] * y**2).sum(0)
    for s, d in enumerate(deflections(P, th, y)):
        kmean = P["ks"][s] + P["share"][s] * (P["kd"][s] - P["ks"][s])
        gap = 0.0 if P["backlash"] == "none" else P["b"][s]
        V = V + 0.5 * kmean * np.maximum(np.abs(d) - gap, 0.0) ** 2
    return T + V
