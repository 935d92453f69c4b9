"""Events of the mesh force law, located inside the RK4 step (docs/model.md §2, "Events").

A mesh's force law switches where a flank's overlap crosses zero (the dead zone's
edges, where the damping's force ``c ddelta`` starts or stops at once) and, with the
rectangular stiffness, where the mesh phase ``z_p theta_p`` crosses a boundary of the
double-contact share of its mesh period (the stiffness jumps by ``k_d - k_s``). RK4
across such a switch loses its order. So each stage's law is held in a *mode* for a whole
step (rows ``mode``: the drive and back flanks' contact flags, the double-contact flag
and the index of the mesh period), every RK4 stage of the step evaluates that mode's
smooth law, and the mode changes only at a located event:

- each stage's *edge functions* (rows ``edge``): the drive flank's overlap
  ``g_d = delta_e - b_e``, the back flank's ``g_b = -(delta_e + b_e)`` with their
  rates, and the mesh phase with its rate; ``delta_e``, ``b_e`` are the deflection and
  half-gap with the runout's terms (``delta + v``, ``b + w``), else ``delta``, ``b``;
- after a step each edge is written as the value ``q`` that is positive inside the
  mode (a flank's overlap, its negative where the flank is open; the phase's distance
  to either boundary of its region), and its cubic Hermite interpolant over the step,
  from ``q`` and ``h dq/dt`` at both ends, is searched for the first ``theta`` in
  (0, 1] at which it leaves (:func:`first_exit`);
- where a lane leaves, the step is done again in pieces: to the event in the old mode,
  the mode switched (an impact where a flank closes from the gap, a contact loss where
  the last one opens), then on to the end of the step, searched again
  (``ensemble._pieces``).

Each piece integrates a smooth field, and the event time is located to the
interpolant's ``O(h^4)``, so that RK4 keeps its order across contacts.
"""

import math

from numba import njit

from tolstack.dynamics.kernel.workspace import (
    EDGES,
    LANES,
    OPTIONS,
    _at,
    _dof,
    _metrics,
    _parameters,
    _rotations,
    _rows,
)

TURN = 2.0 * math.pi
NONE = 2.0  # the event fraction of a lane that keeps its mode over the step
BOUND = 4.0 / 27.0  # max of |h10|, |h11| (the Hermite basis of the slopes) on [0, 1]
BISECTIONS = 60  # halvings of a bracket of at most [0, 1]: below the doubles' spacing
WAKE = 4.0  # steps in pieces after a flank's event: the rest of its step and the next three


@njit(inline="always", **OPTIONS)
def deflection(stages, W, row, s, ln):
    """Stage ``s``'s mesh deflection ``rb_p theta_p - rb_w theta_w - y_p + y_w`` [m] of
    the block of rows from ``row`` (a state's positions; its speeds give its rate)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    tp, yp = row + 2 * s + 1, row + _rotations(ns) + 2 * s
    return (
        W[_at(X.p + P.rb + 2 * s, ln)] * W[_at(tp, ln)]
        - W[_at(X.p + P.rb + 2 * s + 1, ln)] * W[_at(tp + 1, ln)]
        - W[_at(yp, ln)]
        + W[_at(yp + 1, ln)]
    )


@njit(inline="always", **OPTIONS)
def edges(stages, W, eccentric, dead_zone, rectangular):
    """Every stage's edge functions at the state (rows ``state``; the runout rows of
    its right-hand side's evaluation where ``eccentric``) into rows ``edge``, the ones
    they replace into ``edge_start`` (the start of the step just made). Returns whether
    any lane may have left its mode in that step by the bound of :func:`_near`, in the
    same loop (an integer count: a float sum is not reordered without fast-math, and the
    loop would not vectorise), and whether a peak of the mesh force or deflection may
    lie inside it (:func:`_force_edges`; the rectangular stiffness without runout only,
    for :func:`.record.refine`)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    dof = _dof(ns)
    near, peaky = 0, 0
    for s in range(ns):
        e, e0, r = X.edge + EDGES * s, X.edge_start + EDGES * s, X.runout + 4 * s
        for ln in range(LANES):
            for k in range(EDGES):
                W[_at(e0 + k, ln)] = W[_at(e + k, ln)]
            d = deflection(stages, W, X.state, s, ln)
            rate = deflection(stages, W, X.state + dof, s, ln)
            gap, dgap = W[_at(X.p + P.b + s, ln)], 0.0
            if len(eccentric):
                gap += W[_at(r, ln)]
                dgap = W[_at(r + 1, ln)]
                d += W[_at(r + 2, ln)]
                rate += W[_at(r + 3, ln)]
            zp = W[_at(X.p + P.zp + s, ln)]
            W[_at(e, ln)], W[_at(e + 1, ln)] = d - gap, rate - dgap
            W[_at(e + 2, ln)], W[_at(e + 3, ln)] = -(d + gap), -(rate + dgap)
            W[_at(e + 4, ln)] = zp * W[_at(X.state + 2 * s + 1, ln)]
            W[_at(e + 5, ln)] = zp * W[_at(X.state + dof + 2 * s + 1, ln)]
            h = BOUND * W[_at(X.step, ln)]
            peaky += 1 if _force_edges(stages, W, e0, e, s, h, ln, rectangular) else 0
            if dead_zone:
                gapped = W[_at(X.p + P.b + s, ln)] != 0.0
                drive = _flank_near(W, e0, e, X.mode + s, h, ln)
                back = _flank_near(W, e0 + 2, e + 2, X.mode + ns + s, h, ln)
                near += 1 if gapped & (drive | back) else 0
            if rectangular:
                near += 1 if _phase_near(stages, W, e0, e, s, h, ln) else 0
    return near > 0, peaky > 0 and rectangular and not len(eccentric)


@njit(inline="always", **OPTIONS)
def _force_edges(stages, W, start, end, s, h, ln, rectangular):
    """Stage ``s``'s mesh force and deflection with their rates at the state (the
    right-hand side's evaluation there: rows ``aux`` and ``slope``) into its edge rows
    6-9; whether either may have peaked above its running peak in the step from
    ``start`` (:func:`_near`'s bound, ``h`` its factor). In a held mode the force is
    ``(d + b)(k delta' + c delta'')`` for the closed flanks' count ``d + b`` and the
    mode's stiffness ``k``: held to the rectangular stiffness without runout (the
    Fourier stiffness's and the runout's own rates are not kept)."""
    ns = len(stages)
    X, P, M = _rows(ns), _parameters(ns), _metrics(ns)
    dof = _dof(ns)
    rate = deflection(stages, W, X.state + dof, s, ln)
    acceleration = deflection(stages, W, X.slope + dof, s, ln)
    if rectangular:
        double = W[_at(X.mode + 2 * ns + s, ln)] != 0.0
        k = W[_at(X.p + P.kd + s, ln)] if double else W[_at(X.p + P.ks + s, ln)]
    else:
        k = W[_at(X.stiff + s, ln)]
    closed = W[_at(X.mode + s, ln)] + W[_at(X.mode + ns + s, ln)]
    force, delta = W[_at(X.aux + ns + s, ln)], W[_at(X.aux + s, ln)]
    W[_at(end + 6, ln)] = force
    W[_at(end + 7, ln)] = closed * (k * rate + W[_at(X.p + P.ct + s, ln)] * acceleration)
    W[_at(end + 8, ln)], W[_at(end + 9, ln)] = delta, rate
    f_peak = max(abs(W[_at(start + 6, ln)]), abs(force)) + h * (
        abs(W[_at(start + 7, ln)]) + abs(W[_at(end + 7, ln)])
    )
    d_peak = max(abs(W[_at(start + 8, ln)]), abs(delta)) + h * (
        abs(W[_at(start + 9, ln)]) + abs(rate)
    )
    return (f_peak > W[_at(X.metric + M.force_peak + s, ln)]) | (
        d_peak > W[_at(X.metric + M.dte_peak + s, ln)]
    )


@njit(inline="always", **OPTIONS)
def _phase_near(stages, W, start, end, s, h, ln):
    """Whether stage ``s``'s mesh phase (rows ``start``, ``end`` + 4, its rate the next)
    may leave its region in the step, by :func:`_near` with ``h`` its bound's factor;
    the region's bounds of :func:`_region` in arithmetic, ``2 pi (n + (1 - d) share)``
    and ``2 pi (n + share + (1 - d) (1 - share))`` for the double-contact flag ``d``."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    single = 1.0 - W[_at(X.mode + 2 * ns + s, ln)]
    cell, share = W[_at(X.mode + 3 * ns + s, ln)], W[_at(X.p + P.share + s, ln)]
    lo = TURN * (cell + single * share)
    hi = TURN * (cell + share + single * (1.0 - share))
    a, b = W[_at(start + 4, ln)], W[_at(end + 4, ln)]
    slack = h * (abs(W[_at(start + 5, ln)]) + abs(W[_at(end + 5, ln)]))
    return (min(a - lo, b - lo) < slack) | (min(hi - a, hi - b) < slack)


@njit(inline="always", **OPTIONS)
def initial_modes(stages, W):
    """Each stage's mode from its edges at the start: a flank in contact where its
    overlap is positive (the drive flank where the half-gap is 0: the linear law,
    whose flanks no event switches), double contact on the first ``share`` of the mesh
    period."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    for s in range(ns):
        e = X.edge + EDGES * s
        for ln in range(LANES):
            # without a gap both flanks' laws are the linear one: the drive flank's,
            # held (no events)
            closed = W[_at(X.p + P.b + s, ln)] == 0.0
            W[_at(X.mode + s, ln)] = 1.0 if W[_at(e, ln)] > 0.0 or closed else 0.0
            W[_at(X.mode + ns + s, ln)] = 1.0 if W[_at(e + 2, ln)] > 0.0 and not closed else 0.0
            u = W[_at(e + 4, ln)] / TURN
            cell = math.floor(u)
            double = u - cell < W[_at(X.p + P.share + s, ln)]
            W[_at(X.mode + 2 * ns + s, ln)] = 1.0 if double else 0.0
            W[_at(X.mode + 3 * ns + s, ln)] = cell


@njit(inline="always", **OPTIONS)
def _region(cell, double, share):
    """The mesh phase's region [rad] of the mode: ``[2 pi n, 2 pi (n + share))`` in
    double contact, ``[2 pi (n + share), 2 pi (n + 1))`` in single contact."""
    if double:
        return TURN * cell, TURN * (cell + share)
    return TURN * (cell + share), TURN * (cell + 1.0)


@njit(inline="always", **OPTIONS)
def _exit(stages, W, s, ln, e):
    """Edge ``e`` of stage ``s`` in lane ``ln`` as ``(q0, q1, m0, m1)``: positive inside
    the mode, at the start and end of the step, and its rate times the step ``h``.
    ``e`` 0 and 1: the drive and back flanks; 2 and 3: the phase region's lower and
    upper bounds."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    h = W[_at(X.step, ln)]
    start, end = X.edge_start + EDGES * s, X.edge + EDGES * s
    if e < 2:
        sign = 1.0 if W[_at(X.mode + e * ns + s, ln)] != 0.0 else -1.0
        a, b = start + 2 * e, end + 2 * e
        return (
            sign * W[_at(a, ln)],
            sign * W[_at(b, ln)],
            sign * h * W[_at(a + 1, ln)],
            sign * h * W[_at(b + 1, ln)],
        )
    lo, hi = _region(
        W[_at(X.mode + 3 * ns + s, ln)],
        W[_at(X.mode + 2 * ns + s, ln)] != 0.0,
        W[_at(X.p + P.share + s, ln)],
    )
    sign = 1.0 if e == 2 else -1.0
    bound = lo if e == 2 else hi
    return (
        sign * (W[_at(start + 4, ln)] - bound),
        sign * (W[_at(end + 4, ln)] - bound),
        sign * h * W[_at(start + 5, ln)],
        sign * h * W[_at(end + 5, ln)],
    )


@njit(inline="always", **OPTIONS)
def _switching_stiffness(stages, W, s, ln):
    """Whether stage ``s``'s rectangular stiffness switches at all in lane ``ln``: a
    share strictly inside (0, 1) and ``k_d != k_s``."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    share = W[_at(X.p + P.share + s, ln)]
    return 0.0 < share < 1.0 and W[_at(X.p + P.ks + s, ln)] != W[_at(X.p + P.kd + s, ln)]


@njit(inline="always", **OPTIONS)
def _flank_near(W, start, end, flag, h, ln):
    """Whether a flank's overlap (rows ``start``, ``end``, its rate the next) may cross
    zero in the step, by :func:`_near` with ``h`` its bound's factor."""
    a, b = W[_at(start, ln)], W[_at(end, ln)]
    sign = 2.0 * W[_at(flag, ln)] - 1.0
    slack = h * (abs(W[_at(start + 1, ln)]) + abs(W[_at(end + 1, ln)]))
    return min(sign * a, sign * b) < slack


@njit(inline="always", **OPTIONS)
def _near(q0, q1, m0, m1):
    """Whether the Hermite interpolant can leave (be negative): ``p(theta) >= min(q0,
    q1) - 4/27 (|m0| + |m1|)`` on [0, 1], since the value basis is a convex pair there;
    an edge at rest on 0 stays there."""
    return min(q0, q1) < BOUND * (abs(m0) + abs(m1))


@njit(inline="always", **OPTIONS)
def detect(stages, W, near, dead_zone, rectangular):
    """Each lane's first event in its step or piece (lanes with ``h > 0``): its
    fraction ``theta`` of the step and the edge ``4 s + e`` it crosses, into rows
    ``event`` (``NONE`` where it keeps its mode); the number of lanes with one.

    Where no lane is ``near`` an edge (the bound of :func:`edges`) none has one; else
    lanes are searched (:func:`search`, a call: it takes the workspace, two atomic
    operations, as much as the bound's loop, and is made only then)."""
    if near:
        return search(stages, W, dead_zone, rectangular)
    X = _rows(len(stages))
    for ln in range(LANES):
        W[_at(X.event, ln)] = NONE
    return 0


@njit(**OPTIONS)
def search(stages, W, dead_zone, rectangular):
    """:func:`detect`'s search of each lane near an edge (:func:`_near`) for its first
    exit (:func:`first_exit`)."""
    ns = len(stages)
    X, P = _rows(ns), _parameters(ns)
    found = 0
    for ln in range(LANES):
        first, which = NONE, -1.0
        if W[_at(X.step, ln)] > 0.0:
            for s in range(ns):
                for e in range(4):
                    if e < 2 and not (dead_zone and W[_at(X.p + P.b + s, ln)] != 0.0):
                        continue
                    if e >= 2 and not (rectangular and _switching_stiffness(stages, W, s, ln)):
                        continue
                    q0, q1, m0, m1 = _exit(stages, W, s, ln, e)
                    if _near(q0, q1, m0, m1):
                        theta = first_exit(q0, q1, m0, m1)
                        if theta < first:
                            first, which = theta, float(4 * s + e)
        W[_at(X.event, ln)], W[_at(X.event + 1, ln)] = first, which
        found += 1 if first < NONE else 0
    return found


@njit(inline="always", **OPTIONS)
def _hermite(q0, q1, m0, m1, t):
    """The cubic Hermite interpolant of values ``q0, q1`` and slopes ``m0, m1`` (per
    unit ``t``) at ``t`` in [0, 1]."""
    a = 2.0 * (q0 - q1) + m0 + m1
    b = 3.0 * (q1 - q0) - 2.0 * m0 - m1
    return ((a * t + b) * t + m0) * t + q0


@njit(inline="always", **OPTIONS)
def turning_points(q0, q1, m0, m1):
    """The cubic Hermite interpolant's turning points, the roots of ``3 a t^2 + 2 b t +
    m0``, in order (``NONE`` for each one it lacks)."""
    a = 2.0 * (q0 - q1) + m0 + m1
    b = 3.0 * (q1 - q0) - 2.0 * m0 - m1
    t1, t2 = NONE, NONE
    if a != 0.0:
        disc = b * b - 3.0 * a * m0
        if disc > 0.0:
            root = math.sqrt(disc)
            r1, r2 = (-b - root) / (3.0 * a), (-b + root) / (3.0 * a)
            t1, t2 = min(r1, r2), max(r1, r2)
    elif b != 0.0:
        t1 = -m0 / (2.0 * b)
    return t1, t2


@njit(inline="always", **OPTIONS)
def hermite_peak(q0, q1, m0, m1):
    """The largest ``|p|`` of the cubic Hermite interpolant at its turning points
    within (0, 1) (its ends are the samples themselves); 0 where it has none."""
    peak = 0.0
    for t in turning_points(q0, q1, m0, m1):
        if 0.0 < t < 1.0:
            peak = max(peak, abs(_hermite(q0, q1, m0, m1, t)))
    return peak


@njit(**OPTIONS)
def first_exit(q0, q1, m0, m1):
    """The first ``theta`` in [0, 1] past which the cubic Hermite interpolant of an edge
    (values ``q0``, ``q1`` and slopes ``m0``, ``m1`` per step) is negative, just past
    the crossing (the piece to it ends on the new side); ``NONE`` if it stays
    non-negative. Outside at both ends (a mode that no longer holds): 0, switch at once;
    outside at the start only (a mode just switched, round-off): taken as on the edge.

    The interval is split at the interpolant's turning points, so that it is monotone
    on each part; the first part that ends negative holds the crossing, bisected."""
    if q0 < 0.0 and q1 < 0.0:
        return 0.0
    q0 = max(q0, 0.0)
    t1, t2 = turning_points(q0, q1, m0, m1)
    lo = 0.0
    for hi in (t1, t2, 1.0):
        if not lo < hi <= 1.0:
            continue
        if _hermite(q0, q1, m0, m1, hi) < 0.0:
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                if _hermite(q0, q1, m0, m1, mid) < 0.0:
                    hi = mid
                else:
                    lo = mid
            return hi
        lo = hi
    return NONE


@njit(**OPTIONS)
def switch(stages, W, ln):
    """Lane ``ln``'s mode across its event (rows ``event``): a flank's contact flag
    flipped, counted as an impact where the mesh closes from the gap and a contact loss
    where it opens into it; or the phase into the neighbouring region."""
    ns = len(stages)
    X, M = _rows(ns), _metrics(ns)
    which = int(W[_at(X.event + 1, ln)])
    s, e = which // 4, which % 4
    drive, back = X.mode + s, X.mode + ns + s
    if e < 2:
        W[_at(X.event + 3, ln)] = WAKE
        before = W[_at(drive, ln)] + W[_at(back, ln)]
        flag = drive if e == 0 else back
        W[_at(flag, ln)] = 1.0 - W[_at(flag, ln)]
        after = W[_at(drive, ln)] + W[_at(back, ln)]
        if before == 0.0 and after != 0.0:
            W[_at(X.metric + M.impacts + s, ln)] += 1.0
        if before != 0.0 and after == 0.0:
            W[_at(X.metric + M.losses + s, ln)] += 1.0
        return
    double, cell = X.mode + 2 * ns + s, X.mode + 3 * ns + s
    was_double = W[_at(double, ln)] != 0.0
    if e == 2 and was_double:
        W[_at(cell, ln)] -= 1.0
    if e == 3 and not was_double:
        W[_at(cell, ln)] += 1.0
    W[_at(double, ln)] = 0.0 if was_double else 1.0
