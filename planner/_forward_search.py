"""Compiled kernels of the forward (x, y, heading) search; private to ``planner``.

The public entry point is :func:`planner.flyable.forward_path`, which documents the
method. Conventions: positions are continuous grid units ``(u, v) = (col, row)``
(:meth:`planner.frames.GridGeometry.to_grid_units`), headings radians clockwise from
north, so the unit direction of heading ``psi`` is ``(sin psi, cos psi)`` in ``(u, v)``.
``blocked`` is the C-contiguous ``uint8`` mask of :class:`planner.grid.OccupancyGrid`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

TWO_PI = 2.0 * math.pi

#: Search outcomes (the kernel's ``status``).
FOUND, EXHAUSTED, BUDGET = 0, 1, 2


@_jit
def point_hits(blocked, u, v, clearance, ok_r, ok_c):
    """Whether point ``(u, v)`` lies closer than ``clearance`` (cells) to a blocked cell.

    Cells are closed squares; with ``clearance = 0`` only a point inside (or on the edge
    of) a blocked cell hits. A point outside the grid hits. Cell ``(ok_r, ok_c)`` counts
    as free (an aircraft that overshot into an obstacle may fly out of it).
    """
    n_rows, n_cols = blocked.shape
    if u < 0.0 or v < 0.0 or u > n_cols or v > n_rows:
        return True
    c0 = max(int(math.floor(u - clearance)), 0)
    c1 = min(int(math.floor(u + clearance)), n_cols - 1)
    r0 = max(int(math.floor(v - clearance)), 0)
    r1 = min(int(math.floor(v + clearance)), n_rows - 1)
    c2 = clearance * clearance
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            if not blocked[r, c] or (r == ok_r and c == ok_c):
                continue
            du = max(c - u, 0.0, u - (c + 1.0))
            dv = max(r - v, 0.0, v - (r + 1.0))
            d2 = du * du + dv * dv
            if clearance > 0.0:
                if d2 < c2:
                    return True
            elif d2 == 0.0:
                return True
    return False


@_jit
def arc_point(u0, v0, psi0, side, radius, length):
    """Position and heading after flying ``length`` (cells) from ``(u0, v0, psi0)``.

    ``side`` is +1 for a right (clockwise) turn of ``radius`` cells, -1 for a left one,
    0 for a straight line.
    """
    if side == 0:
        return u0 + length * math.sin(psi0), v0 + length * math.cos(psi0), psi0
    dpsi = side * length / radius
    psi = psi0 + dpsi
    u = u0 + side * radius * (math.cos(psi0) - math.cos(psi))
    v = v0 + side * radius * (math.sin(psi) - math.sin(psi0))
    return u, v, psi


@_jit
def _exempt(u, v, us, vs, start_free, ug, vg, goal_free):
    du = u - us
    dv = v - vs
    if du * du + dv * dv <= start_free * start_free:
        return True
    du = u - ug
    dv = v - vg
    return du * du + dv * dv <= goal_free * goal_free


@_jit
def primitive_clear(blocked, u0, v0, psi0, side, radius, length, spacing, clearance,
                    us, vs, start_free, ug, vg, goal_free, ok_r, ok_c):
    """Whether every sample (at most ``spacing`` cells apart) of a primitive is clear.

    Samples within ``start_free`` of the search's start or ``goal_free`` of its goal
    are not checked: the aircraft is where it is, and a target may sit on an obstacle.
    """
    n = max(1, int(math.ceil(length / spacing)))
    for i in range(1, n + 1):
        u, v, _ = arc_point(u0, v0, psi0, side, radius, length * i / n)
        if _exempt(u, v, us, vs, start_free, ug, vg, goal_free):
            continue
        if point_hits(blocked, u, v, clearance, ok_r, ok_c):
            return False
    return True


@_jit
def _wrap(a):
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@_jit
def turn_then_straight(blocked, u0, v0, psi0, ug, vg, radius, spacing, clearance,
                       us, vs, start_free, goal_free, ok_r, ok_c, max_len):
    """Turn toward the goal at ``radius``, then fly straight at it; clear?

    The turn goes the short way to the goal's bearing and stops once the aircraft points
    at it (the bearing from a point on a circle to an outside point sweeps past the
    heading exactly once per side). A goal inside the turning circle cannot be reached
    this way.

    Returns
    -------
    (ok, arc_len, u_t, v_t, psi_t, total_len)
        The tangent point ``(u_t, v_t)`` and the heading there, unwrapped
        (``psi0 +- arc_len / radius``).
    """
    err = _wrap(math.atan2(ug - u0, vg - v0) - psi0)
    side = 1 if err >= 0.0 else -1
    cu = u0 + side * radius * math.cos(psi0)
    cv = v0 - side * radius * math.sin(psi0)
    if (ug - cu) ** 2 + (vg - cv) ** 2 <= radius * radius:
        return False, 0.0, u0, v0, psi0, 0.0
    # Walk the arc in small steps until the goal's bearing is no longer on the turn side.
    step = min(spacing, radius * 0.05)
    arc = 0.0
    u, v, psi = u0, v0, psi0
    while side * _wrap(math.atan2(ug - u, vg - v) - psi) > 0.0 and arc < TWO_PI * radius:
        arc += step
        u, v, psi = arc_point(u0, v0, psi0, side, radius, arc)
        if not _exempt(u, v, us, vs, start_free, ug, vg, goal_free):
            if point_hits(blocked, u, v, clearance, ok_r, ok_c):
                return False, 0.0, u0, v0, psi0, 0.0
    straight = math.hypot(ug - u, vg - v)
    if arc + straight > max_len:
        return False, 0.0, u0, v0, psi0, 0.0
    bearing = math.atan2(ug - u, vg - v)
    if not primitive_clear(blocked, u, v, bearing, 0, radius, straight, spacing, clearance,
                           us, vs, start_free, ug, vg, goal_free, ok_r, ok_c):
        return False, 0.0, u0, v0, psi0, 0.0
    # The heading is returned unwrapped (psi0 + the turn), so the caller reads the arc's
    # side and size from the difference even past half a turn.
    return True, arc, u, v, psi0 + side * arc / radius, arc + straight


# -- binary min-heap on preallocated arrays -----------------------------------------------
@_jit
def _push(keys, vals, size, key, val):
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        vals[parent], vals[i] = vals[i], vals[parent]
        i = parent
    return size + 1


@_jit
def _pop(keys, vals, size):
    val = vals[0]
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[i], keys[child] = keys[child], keys[i]
        vals[i], vals[child] = vals[child], vals[i]
        i = child
    return val, size


@_jit
def _heuristic(hfield, u, v, ug, vg):
    """Distance-to-go estimate (cells): the grid field where it is known, never below
    the straight-line distance."""
    n_rows, n_cols = hfield.shape
    euclid = math.hypot(ug - u, vg - v)
    r = min(max(int(v), 0), n_rows - 1)
    c = min(max(int(u), 0), n_cols - 1)
    h = hfield[r, c]
    return h if h > euclid else euclid


@_jit
def forward_search(blocked, hfield, proximity, u0, v0, psi0, ug, vg, goal_r, radius, n_bins, spacing, clearance,
                   start_free, goal_free, weight, max_expand, max_len, turn_cost, reverse_cost, proximity_cost,
                   shot_every):
    """Weighted hybrid A* over (u, v, heading bin) with arcs of ``radius`` cells.

    Headings are ``psi0 + k * 2 pi / n_bins``: the start heading is exact and every
    primitive (left arc, straight, right arc, each of length ``radius * 2 pi / n_bins``)
    moves by a whole bin, so a node's heading is exact and only its position is rounded
    for the closed set (one entry per cell and bin). From every expanded node a
    turn-then-straight shot at the goal is tried; the first clear one ends the search.
    An arc costs ``1 + turn_cost`` times its length and reversing the turn direction
    adds ``reverse_cost`` steps, so among near-equal paths the search prefers straight
    legs to the zigzag a 22.5-degree lattice otherwise draws. A primitive ending in a
    cell of ``proximity`` p (0 far from obstacles, 1 against one) costs
    ``proximity_cost * p`` times its length more, which keeps paths in the middle of the
    free space where there is room, a margin for the guidance's own error.

    Returns
    -------
    (status, us, vs, psis, n_expanded)
        The path's node states from the start to the goal (the shot's tangent point and
        the goal last), as float64 arrays of cells and radians.
    """
    n_rows, n_cols = blocked.shape
    dpsi = TWO_PI / n_bins
    step = radius * dpsi
    ok_r = min(max(int(v0), 0), n_rows - 1)
    ok_c = min(max(int(u0), 0), n_cols - 1)
    cap = 3 * max_expand + 2
    nu = np.empty(cap)
    nv = np.empty(cap)
    nk = np.empty(cap, dtype=np.int64)
    ng = np.empty(cap)
    npar = np.empty(cap, dtype=np.int64)
    nside = np.zeros(cap, dtype=np.int64)
    closed = np.zeros((n_rows, n_cols, n_bins), dtype=np.uint8)
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    nu[0], nv[0], nk[0], ng[0], npar[0] = u0, v0, 0, 0.0, -1
    n_nodes = 1
    size = _push(keys, vals, 0, weight * _heuristic(hfield, u0, v0, ug, vg), 0)
    expanded = 0
    while size > 0:
        node, size = _pop(keys, vals, size)
        u, v, kb = nu[node], nv[node], nk[node]
        r = min(max(int(v), 0), n_rows - 1)
        c = min(max(int(u), 0), n_cols - 1)
        kk = kb % n_bins
        if closed[r, c, kk]:
            continue
        closed[r, c, kk] = 1
        expanded += 1
        psi = psi0 + kb * dpsi
        # The shot costs as much as the three primitives: near the goal try it from every
        # node, farther away from every ``shot_every``-th.
        if expanded % shot_every == 1 or shot_every == 1 or math.hypot(ug - u, vg - v) < 4.0 * radius:
            ok, arc, ut, vt, psit, total = turn_then_straight(
                blocked, u, v, psi, ug, vg, radius, spacing, clearance, u0, v0, start_free, goal_free,
                ok_r, ok_c, max_len - ng[node])
            if ok:
                return _trace(nu, nv, nk, npar, node, psi0, dpsi, ut, vt, psit, ug, vg, arc), expanded
        if expanded >= max_expand:
            return (BUDGET, np.empty(0), np.empty(0), np.empty(0)), expanded
        for side in (-1, 0, 1):
            if not primitive_clear(blocked, u, v, psi, side, radius, step, spacing, clearance,
                                   u0, v0, start_free, ug, vg, goal_free, ok_r, ok_c):
                continue
            u1, v1, _ = arc_point(u, v, psi, side, radius, step)
            if u1 < 0.0 or v1 < 0.0 or u1 >= n_cols or v1 >= n_rows:
                continue  # the start's exempt zone may reach past the grid's edge
            k1 = kb + side
            r1 = int(v1)
            c1 = int(u1)
            if closed[r1, c1, k1 % n_bins]:
                continue
            g1 = ng[node] + step
            if g1 > max_len:
                continue
            g1 += step * proximity_cost * proximity[r1, c1]
            if side != 0:
                g1 += step * turn_cost
                if side == -nside[node]:
                    g1 += step * reverse_cost
            nu[n_nodes], nv[n_nodes], nk[n_nodes], ng[n_nodes], npar[n_nodes] = u1, v1, k1, g1, node
            nside[n_nodes] = side
            size = _push(keys, vals, size, g1 + weight * _heuristic(hfield, u1, v1, ug, vg), n_nodes)
            n_nodes += 1
    return (EXHAUSTED, np.empty(0), np.empty(0), np.empty(0)), expanded


@_jit
def _trace(nu, nv, nk, npar, node, psi0, dpsi, ut, vt, psit, ug, vg, arc):
    """Node states from the start to ``node``, then the shot's tangent point and the goal."""
    depth = 0
    i = node
    while i >= 0:
        depth += 1
        i = npar[i]
    extra = 2 if arc > 0.0 else 1
    us = np.empty(depth + extra)
    vs = np.empty(depth + extra)
    ps = np.empty(depth + extra)
    i = node
    j = depth - 1
    while i >= 0:
        us[j], vs[j], ps[j] = nu[i], nv[i], psi0 + nk[i] * dpsi
        j -= 1
        i = npar[i]
    if arc > 0.0:
        us[depth], vs[depth], ps[depth] = ut, vt, psit
    us[-1], vs[-1], ps[-1] = ug, vg, psit
    return FOUND, us, vs, ps


@_jit
def points_hit(blocked, uv, clearance, ok_r, ok_c):
    """:func:`point_hits` for each row of ``uv`` (K, 2) (grid units); bool array (K,)."""
    out = np.zeros(uv.shape[0], dtype=np.bool_)
    for i in range(uv.shape[0]):
        out[i] = point_hits(blocked, uv[i, 0], uv[i, 1], clearance, ok_r, ok_c)
    return out
