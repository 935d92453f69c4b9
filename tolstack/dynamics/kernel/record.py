"""What a chunk keeps of its run: the running metrics at every step and at every event,
and the channels at output steps, with each lane's check (the layouts of
:mod:`.layout`; impacts and contact losses are counted where they happen: at the
located events of :func:`.events.switch`, or where the events are not located, from
the contact's change between steps, :func:`accumulate`)."""

import math

import numpy as np
from numba import njit

from tolstack.dynamics.kernel import layout as L
from tolstack.dynamics.kernel.events import NONE, hermite_peak
from tolstack.dynamics.kernel.workspace import (
    EDGES,
    LANES,
    OPTIONS,
    _at,
    _channels,
    _dof,
    _metrics,
    _rotations,
    _rows,
)


@njit(inline="always", **OPTIONS)
def _peak(stages, W, s, ln):
    """Stage ``s``'s peak |mesh deflection| and |mesh force| in lane ``ln`` with the
    mesh state of the right-hand side's last evaluation (rows ``aux``)."""
    ns = len(stages)
    X, M = _rows(ns), _metrics(ns)
    peak, force = X.metric + M.dte_peak + s, X.metric + M.force_peak + s
    W[_at(peak, ln)] = max(W[_at(peak, ln)], abs(W[_at(X.aux + s, ln)]))
    W[_at(force, ln)] = max(W[_at(force, ln)], abs(W[_at(X.aux + ns + s, ln)]))


@njit(inline="always", **OPTIONS)
def peaks(stages, W, ln):
    """:func:`_peak` of every stage in lane ``ln`` (at an event)."""
    for s in range(len(stages)):
        _peak(stages, W, s, ln)


@njit(**OPTIONS)
def refine(stages, W, kind, standing):
    """The peaks of each stage's |mesh force| and |deflection| between the ends of the
    step or piece just made: their cubic Hermite interpolants over it (edge rows 6-9
    at both ends, :func:`.events.edges`) at their turning points, so that a peak inside
    a contact converges at the interpolant's ``O(h^4)``, not the samples' ``O(h^2)``.
    The lanes whose piece is of ``kind`` (row ``event + 4``), or with ``kind`` < 0 those
    of a main step not done again in pieces (row ``event + 3``, an impact's wake, 0);
    ``standing``: only those with no event in it (row ``event``)."""
    ns = len(stages)
    X, M = _rows(ns), _metrics(ns)
    for ln in range(LANES):
        if kind < 0.0:
            take = W[_at(X.event + 3, ln)] == 0.0
        else:
            take = W[_at(X.event + 4, ln)] == kind
        take &= W[_at(X.event, ln)] == NONE or not standing
        h = W[_at(X.step, ln)]
        if not take or h == 0.0:
            continue
        for s in range(ns):
            a, b = X.edge_start + EDGES * s, X.edge + EDGES * s
            for k, metric in ((6, M.force_peak), (8, M.dte_peak)):
                peak = hermite_peak(
                    W[_at(a + k, ln)],
                    W[_at(b + k, ln)],
                    h * W[_at(a + k + 1, ln)],
                    h * W[_at(b + k + 1, ln)],
                )
                row = X.metric + metric + s
                W[_at(row, ln)] = max(W[_at(row, ln)], peak)


@njit(inline="always", **OPTIONS)
def accumulate(stages, W, i, count):
    """The running metrics with the mesh state of step ``i``'s start (rows ``aux``): the
    peaks and the sum of squared deflections; where ``count`` (the events not located,
    else :func:`.events.switch` counts them), the impacts and contact losses from the
    contact's change since the last step (row ``prev``)."""
    ns = len(stages)
    X, M = _rows(ns), _metrics(ns)
    for s in range(ns):
        for ln in range(LANES):
            _peak(stages, W, s, ln)
            d = W[_at(X.aux + s, ln)]
            W[_at(X.metric + M.dte_rms + s, ln)] += d * d
    if count:
        later = 1.0 if i > 0 else 0.0
        for s in range(ns):
            for ln in range(LANES):
                now, before = W[_at(X.aux + 2 * ns + s, ln)], W[_at(X.prev + s, ln)]
                lost = 1.0 if before != 0.0 and now == 0.0 else 0.0
                closed = 1.0 if before == 0.0 and now != 0.0 else 0.0
                W[_at(X.metric + M.losses + s, ln)] += later * lost
                W[_at(X.metric + M.impacts + s, ln)] += later * closed
                W[_at(X.prev + s, ln)] = now


@njit(**OPTIONS)
def output(stages, W, failed, channels, out, lo, width, k):
    """At an output step: check each lane and write its channels (NaN once failed)."""
    ns = len(stages)
    X = _rows(ns)
    for ln in range(width):
        if failed[ln] == L.OK:
            total = 0.0
            for s in range(X.state_size):
                total += W[_at(X.state + s, ln)]
            if not math.isfinite(total):
                failed[ln] = L.NON_FINITE
            else:
                for s in range(ns):
                    if abs(W[_at(X.aux + s, ln)]) > L.DIVERGED_DEFLECTION:
                        failed[ln] = L.DIVERGED
        for j in range(channels.shape[0]):
            out[lo + ln, j, k] = np.nan if failed[ln] else W[_at(row(stages, channels[j]), ln)]


@njit(**OPTIONS)
def row(stages, c):
    """Workspace row of output channel ``c`` at an output step (state rows ``state``,
    mesh rows ``aux``)."""
    ns = len(stages)
    X, C = _rows(ns), _channels(ns)
    rot, dof = _rotations(ns), _dof(ns)
    if c < C.speed:
        return X.state + c
    if c < C.y:
        return X.state + dof + c - C.speed
    if c < C.ydot:
        return X.state + rot + c - C.y
    if c < C.delta:
        return X.state + dof + rot + c - C.ydot
    return X.aux + c - C.delta
