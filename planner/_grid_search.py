"""Compiled kernels of the grid searches (numba, ``nopython``); private to ``planner``.

The public, validated entry points are :mod:`planner.astar`, :mod:`planner.cost_field`
and :mod:`planner.waypoints`. Why compiled: the planner's cost matrix needs one
shortest-path field per target over grids of up to 400x400 cells within milliseconds;
a Python loop per cell is three orders of magnitude too slow and a generic graph library
(scipy's csgraph) spends most of its time on the graph it has to build first.

Conventions shared by every kernel
----------------------------------
* ``blocked`` is a C-contiguous ``uint8`` array of shape ``(n_rows, n_cols)``; a node id
  is ``row * n_cols + col``.
* Moves are 8-connected. A straight move costs 1 cell, a diagonal one sqrt(2); a
  diagonal move is allowed only when both cells it passes between are free (no corner
  cutting). Blocked cells are never entered, with one exception per search: the *end*
  cell (a target may sit on an obstacle; the paper lets targets overfly obstacles), and
  a search may also *start* from a blocked cell (an agent that overshot into one).
* Path lengths are kept exactly, as the pair ``(n_straight, n_diagonal)`` of move counts;
  the float length ``n_straight + n_diagonal * sqrt(2)`` is always computed from that
  pair by :func:`length_of`, so two searches that find the same optimum report
  bit-identical lengths whatever order they summed their moves in.
"""

from __future__ import annotations

import numba as nb
import numpy as np

SQRT2 = np.sqrt(2.0)
UNREACHED = -1
#: Hidden points in a row after which line-of-sight pruning stops looking further.
LOOKAHEAD = 12

# Neighbour offsets in a fixed order (deterministic tie-breaking everywhere).
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)

_jit = nb.njit(cache=True, nogil=True)


@_jit
def length_of(n_straight, n_diag):
    """Length in cells of a path with these move counts."""
    return n_straight + n_diag * SQRT2


@_jit
def _move_ok(blocked, r, c, dr, dc, end_r, end_c):
    """Whether the move (r, c) -> (r+dr, c+dc) is legal. The end cell may be blocked."""
    n_rows, n_cols = blocked.shape
    rr = r + dr
    cc = c + dc
    if rr < 0 or rr >= n_rows or cc < 0 or cc >= n_cols:
        return False
    if blocked[rr, cc] and not (rr == end_r and cc == end_c):
        return False
    if dr != 0 and dc != 0:
        if blocked[rr, c] or blocked[r, cc]:
            return False
    return True


# -- binary min-heap on preallocated arrays -----------------------------------------------
@_jit
def _heap_push(keys, vals, size, key, val):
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
def _heap_pop(keys, vals, size):
    """Remove the minimum; returns (key, val, new_size)."""
    key = keys[0]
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
        keys[child], keys[i] = keys[i], keys[child]
        vals[child], vals[i] = vals[i], vals[child]
        i = child
    return key, val, size


# -- A* -------------------------------------------------------------------------------------
@_jit
def astar(blocked, start_r, start_c, goal_r, goal_c):
    """A* from start to goal with the Euclidean heuristic (in cells).

    Returns
    -------
    path : int64 array of shape (K, 2)
        ``(row, col)`` cells from start to goal inclusive; shape (0, 2) when unreachable.
    n_straight, n_diag : int
        Move counts of the path (-1, -1 when unreachable).
    """
    n_rows, n_cols = blocked.shape
    n = n_rows * n_cols
    ns = np.full(n, UNREACHED, dtype=np.int64)
    nd = np.full(n, UNREACHED, dtype=np.int64)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.uint8)
    cap = 8 * n + 1
    keys = np.empty(cap, dtype=np.float64)
    vals = np.empty(cap, dtype=np.int64)
    start = start_r * n_cols + start_c
    goal = goal_r * n_cols + goal_c
    ns[start] = 0
    nd[start] = 0
    h0 = np.sqrt(float((start_r - goal_r) ** 2 + (start_c - goal_c) ** 2))
    size = _heap_push(keys, vals, 0, h0, start)
    found = False
    while size > 0:
        _, u, size = _heap_pop(keys, vals, size)
        if closed[u]:
            continue
        closed[u] = 1
        if u == goal:
            found = True
            break
        r = u // n_cols
        c = u - r * n_cols
        for k in range(8):
            dr = _DR[k]
            dc = _DC[k]
            if not _move_ok(blocked, r, c, dr, dc, goal_r, goal_c):
                continue
            v = (r + dr) * n_cols + (c + dc)
            if closed[v]:
                continue
            diag = 1 if (dr != 0 and dc != 0) else 0
            s_new = ns[u] + 1 - diag
            d_new = nd[u] + diag
            g_new = length_of(s_new, d_new)
            if ns[v] != UNREACHED and g_new >= length_of(ns[v], nd[v]):
                continue
            ns[v] = s_new
            nd[v] = d_new
            parent[v] = u
            vr = r + dr
            vc = c + dc
            h = np.sqrt(float((vr - goal_r) ** 2 + (vc - goal_c) ** 2))
            size = _heap_push(keys, vals, size, g_new + h, v)
    if not found:
        return np.empty((0, 2), dtype=np.int64), -1, -1
    count = 1
    v = goal
    while v != start:
        v = parent[v]
        count += 1
    path = np.empty((count, 2), dtype=np.int64)
    v = goal
    for i in range(count - 1, -1, -1):
        path[i, 0] = v // n_cols
        path[i, 1] = v - (v // n_cols) * n_cols
        v = parent[v]
    return path, ns[goal], nd[goal]


# -- shortest-path field from one source (Dial's buckets, early exit) ------------------------
@_jit
def _flag_grid(blocked, goal_cells):
    """The flag bytes of :func:`distance_field`, flat, with a blocked one-cell border, and
    the number of distinct goal cells.

    The border makes neighbours plain index offsets with no bounds tests, the inner loop's
    main cost after the queue. One byte per cell keeps that loop on one array: bit 0
    blocked, bit 1 settled, bit 2 goal; a cell is entered only when it has no bit 0 or 1.
    """
    n_rows, n_cols = blocked.shape
    w = n_cols + 2
    pad = np.ones((n_rows + 2) * w, dtype=np.uint8)
    for r in range(n_rows):
        base = (r + 1) * w + 1
        for c in range(n_cols):
            pad[base + c] = blocked[r, c]
    remaining = 0
    for i in range(goal_cells.shape[0]):
        g = (goal_cells[i, 0] + 1) * w + goal_cells[i, 1] + 1
        if not pad[g] & 4:
            pad[g] |= 4
            remaining += 1
    return pad, remaining


@_jit
def _neighbour_offsets(w):
    """Flat index offsets of the 8 neighbours on a grid ``w`` cells wide, and of the two
    edge neighbours a diagonal move passes between (its row part and its column part)."""
    off = np.empty(8, dtype=np.int64)
    side_r = np.empty(8, dtype=np.int64)
    side_c = np.empty(8, dtype=np.int64)
    for kk in range(8):
        off[kk] = _DR[kk] * w + _DC[kk]
        side_r[kk] = _DR[kk] * w
        side_c[kk] = _DC[kk]
    return off, side_r, side_c


@_jit
def distance_field(blocked, src_r, src_c, goal_cells):
    """Exact 8-connected distances from ``(src_r, src_c)`` to every reachable cell.

    Dijkstra with a bucket queue instead of a heap: bucket ``b`` holds the cells whose
    tentative distance lies in ``[b, b + 1)`` cells. Every move costs at least one cell,
    so when bucket ``b`` is the lowest non-empty one its cells can no longer improve and
    are settled in any order; a move lands at most ``sqrt(2) < 2`` cells further, so three
    buckets in a ring suffice. Push and pop are O(1), which is most of the speed-up over
    a binary heap here.

    The source may be blocked (a target on an obstacle); other blocked cells are never
    entered. The search stops once every cell of ``goal_cells`` (int64, shape (G, 2)) is
    settled; pass an empty array to settle the whole reachable grid.

    Returns
    -------
    ns, nd : int32 arrays of shape (n_rows, n_cols)
        Move counts of a shortest path to each cell, ``UNREACHED`` (-1) where the cell was
        not settled (unreachable, blocked, or beyond the early exit).
    complete : bool
        True when the search ran until the queue was empty (no early exit).
    """
    # Dial's buckets, the neighbour expansion and the early exit share the bucket arrays
    # in the hottest loop of planning, so they stay one compiled loop; the set-up is apart.
    n_rows, n_cols = blocked.shape
    w = n_cols + 2
    n = (n_rows + 2) * w
    pad, remaining = _flag_grid(blocked, goal_cells)
    off, side_r, side_c = _neighbour_offsets(w)
    ns = np.full(n, UNREACHED, dtype=np.int32)
    nd = np.full(n, UNREACHED, dtype=np.int32)
    dist = np.full(n, np.inf)
    early_exit = remaining > 0
    # Bucket ring as singly linked lists over one entry pool (a cell improves at most
    # 8 times, once per neighbour, so 8n + 1 entries always suffice).
    cap = 8 * n + 1
    ent_node = np.empty(cap, dtype=np.int32)
    ent_next = np.empty(cap, dtype=np.int32)
    head = np.full(3, -1, dtype=np.int32)
    src = (src_r + 1) * w + src_c + 1
    ns[src] = 0
    nd[src] = 0
    dist[src] = 0.0
    ent_node[0] = src
    ent_next[0] = -1
    head[0] = 0
    n_ent = 1
    queued = 1
    bucket = 0
    done = False
    while queued > 0 and not done:
        slot = bucket % 3
        while head[slot] != -1:
            e = head[slot]
            head[slot] = ent_next[e]
            queued -= 1
            u = ent_node[e]
            if pad[u] & 2:
                continue
            pad[u] |= 2
            if pad[u] & 4:
                remaining -= 1
                if early_exit and remaining == 0:
                    done = True
                    break
            su = ns[u]
            du = nd[u]
            for kk in range(8):
                v = u + off[kk]
                # Blocked cells (the border included) are never entered; the source is
                # the end of every path in this field and is never re-entered.
                if pad[v] & 3:
                    continue
                diag = 1 if side_c[kk] != 0 and side_r[kk] != 0 else 0
                if diag and ((pad[u + side_r[kk]] | pad[u + side_c[kk]]) & 1):
                    continue
                s_new = su + 1 - diag
                d_new = du + diag
                g_new = length_of(s_new, d_new)
                if g_new >= dist[v]:
                    continue
                dist[v] = g_new
                ns[v] = s_new
                nd[v] = d_new
                b = int(g_new) % 3
                ent_node[n_ent] = v
                ent_next[n_ent] = head[b]
                head[b] = n_ent
                n_ent += 1
                queued += 1
        bucket += 1
    complete = (not done) or queued == 0
    if not complete:
        # Cells that were reached but not settled hold upper bounds, not distances.
        for i in range(n):
            if not pad[i] & 2:
                ns[i] = UNREACHED
                nd[i] = UNREACHED
    ns_out = ns.reshape(n_rows + 2, w)[1:-1, 1:-1].copy()
    nd_out = nd.reshape(n_rows + 2, w)[1:-1, 1:-1].copy()
    return ns_out, nd_out, complete


@_jit
def field_query(blocked, ns, nd, r, c, src_r, src_c):
    """Move counts from cell (r, c) to the field's source, (-1, -1) when unknown.

    A blocked query cell (an agent that overshot into an obstacle) is left by its best
    legal move, exactly as A* started there would.
    """
    if ns[r, c] != UNREACHED:
        return ns[r, c], nd[r, c]
    if not blocked[r, c]:
        return -1, -1
    best_s = -1
    best_d = -1
    best = np.inf
    for k in range(8):
        dr = _DR[k]
        dc = _DC[k]
        if not _move_ok(blocked, r, c, dr, dc, src_r, src_c):
            continue
        s = ns[r + dr, c + dc]
        if s == UNREACHED:
            continue
        diag = 1 if (dr != 0 and dc != 0) else 0
        s_new = s + 1 - diag
        d_new = nd[r + dr, c + dc] + diag
        g = length_of(s_new, d_new)
        if g < best:
            best = g
            best_s = s_new
            best_d = d_new
    return best_s, best_d


@_jit
def field_path(blocked, ns, nd, r, c, src_r, src_c):
    """Descend a distance field from (r, c) to its source.

    Each step goes to the first neighbour (in the fixed order) whose move counts plus the
    move equal the current cell's, so the path is a shortest one and deterministic.

    Returns
    -------
    int64 array of shape (K, 2)
        Cells from (r, c) to the source inclusive; (0, 2) when (r, c) is not reached.
    """
    s0, d0 = field_query(blocked, ns, nd, r, c, src_r, src_c)
    if s0 < 0:
        return np.empty((0, 2), dtype=np.int64)
    count = s0 + d0 + 1
    path = np.empty((count, 2), dtype=np.int64)
    path[0, 0] = r
    path[0, 1] = c
    cur_s = s0
    cur_d = d0
    cr = r
    cc = c
    for i in range(1, count):
        moved = False
        for k in range(8):
            dr = _DR[k]
            dc = _DC[k]
            if not _move_ok(blocked, cr, cc, dr, dc, src_r, src_c):
                continue
            vr = cr + dr
            vc = cc + dc
            diag = 1 if (dr != 0 and dc != 0) else 0
            if ns[vr, vc] == cur_s - 1 + diag and nd[vr, vc] == cur_d - diag:
                cr = vr
                cc = vc
                cur_s = ns[vr, vc]
                cur_d = nd[vr, vc]
                moved = True
                break
        if not moved:  # cannot happen on a consistent field; fail loudly upstream
            return np.empty((0, 2), dtype=np.int64)
        path[i, 0] = cr
        path[i, 1] = cc
    return path


# -- line of sight ----------------------------------------------------------------------------
@_jit
def _dda_clear(blocked, u0, v0, u1, v1, ok_r0, ok_c0, ok_r1, ok_c1):
    """Walk the cells a segment passes through (grid units u = col, v = row)."""
    n_rows, n_cols = blocked.shape
    c = int(np.floor(u0))
    r = int(np.floor(v0))
    c_end = int(np.floor(u1))
    r_end = int(np.floor(v1))
    du = u1 - u0
    dv = v1 - v0
    step_c = 1 if du > 0 else -1
    step_r = 1 if dv > 0 else -1
    if du != 0.0:
        t_max_u = ((c + (1 if du > 0 else 0)) - u0) / du
        t_delta_u = abs(1.0 / du)
    else:
        t_max_u = np.inf
        t_delta_u = np.inf
    if dv != 0.0:
        t_max_v = ((r + (1 if dv > 0 else 0)) - v0) / dv
        t_delta_v = abs(1.0 / dv)
    else:
        t_max_v = np.inf
        t_delta_v = np.inf
    n_steps = abs(c_end - c) + abs(r_end - r)
    for _ in range(n_steps + 1):
        if r < 0 or r >= n_rows or c < 0 or c >= n_cols:
            return False
        if blocked[r, c] and not ((r == ok_r0 and c == ok_c0) or (r == ok_r1 and c == ok_c1)):
            return False
        if r == r_end and c == c_end:
            return True
        if t_max_u < t_max_v:
            c += step_c
            t_max_u += t_delta_u
        else:
            r += step_r
            t_max_v += t_delta_v
    return True


@_jit
def segment_clear(blocked, u0, v0, u1, v1, ok_r0, ok_c0, ok_r1, ok_c1):
    """Whether a segment (grid units) touches no blocked cell, its allowed end cells aside.

    "Touches" is taken with closed cells: grazing a blocked cell's edge or passing exactly
    through its corner counts. The walk is repeated on four copies of the segment moved by
    1e-6 cell diagonally, which turns every such boundary contact into an interior crossing
    of the copy that moved towards the cell (conservative by at most 1e-6 cell).
    """
    eps = 1e-6
    for su in (-eps, eps):
        for sv in (-eps, eps):
            if not _dda_clear(blocked, u0 + su, v0 + sv, u1 + su, v1 + sv, ok_r0, ok_c0, ok_r1, ok_c1):
                return False
    return True


@_jit
def prune_path(blocked, pts, ok_r0, ok_c0, ok_r1, ok_c1):
    """Greedy line-of-sight pruning of a polyline (grid units, shape (K, 2) of (u, v)).

    From each kept point, the farthest later point in sight is kept next. Sight is not
    monotone along a grid path (a staircase around an obstacle's corner hides a few points,
    then reveals the ones beyond), so the scan goes on past hidden points and gives up
    only after ``LOOKAHEAD`` hidden points in a row, which keeps it linear in the path
    length. A step between consecutive points is always taken (it is one legal grid move),
    so the result always reaches the last point.

    Returns
    -------
    int64 array
        Indices into ``pts`` of the kept points, first and last included.
    """
    k = pts.shape[0]
    keep = np.empty(k, dtype=np.int64)
    if k == 0:
        return keep[:0]
    keep[0] = 0
    n_keep = 1
    anchor = 0
    while anchor < k - 1:
        nxt = anchor + 1
        j = anchor + 2
        misses = 0
        while j < k and misses < LOOKAHEAD:
            if segment_clear(blocked, pts[anchor, 0], pts[anchor, 1], pts[j, 0], pts[j, 1],
                             ok_r0, ok_c0, ok_r1, ok_c1):
                nxt = j
                misses = 0
            else:
                misses += 1
            j += 1
        keep[n_keep] = nxt
        n_keep += 1
        anchor = nxt
    return keep[:n_keep]


# -- danger zones: a per-cell extra cost ------------------------------------------------------
# ``penalty`` is a C-contiguous float64 array of the grid's shape, >= 0: the extra cost per
# cell of length flown inside each cell (danger_weight x the cell's cost_per_m). A move
# between two cell centres is half in each cell, so a move of length ``step`` (1 or sqrt(2)
# cells) costs ``step * (1 + (p_u + p_v) / 2)``: symmetric, so a field grown from the target
# gives the agent's cost to it. The kernels above (no zones) are not used with a penalty
# and these are not used without one, so plans without danger zones are unchanged.
@_jit
def _move_cost(diag, p_u, p_v):
    """Cost in cells of one move between cell centres with these penalties."""
    step = SQRT2 if diag else 1.0
    return step * (1.0 + 0.5 * (p_u + p_v))


@_jit
def weighted_field(blocked, penalty, src_r, src_c, goal_cells):
    """Least-cost field from ``(src_r, src_c)`` with the per-cell ``penalty``.

    Dijkstra on a binary heap (move costs are no longer multiples of a bucket width), on
    the same padded flag grid and with the same movement rules, source and early exit as
    :func:`distance_field`.

    Returns
    -------
    ns, nd : int32 arrays of shape (n_rows, n_cols)
        Move counts of the least-cost path to each cell, -1 where not settled.
    cost : float64 array of shape (n_rows, n_cols)
        Its cost in cells, ``inf`` where not settled.
    nxt : int64 array of shape (n_rows, n_cols)
        Flat index (``row * n_cols + col``) of the next cell towards the source on that
        path; -1 at the source and where not settled.
    complete : bool
    """
    n_rows, n_cols = blocked.shape
    w = n_cols + 2
    n = (n_rows + 2) * w
    pad, remaining = _flag_grid(blocked, goal_cells)
    pen = np.zeros(n)
    for r in range(n_rows):
        base = (r + 1) * w + 1
        for c in range(n_cols):
            pen[base + c] = penalty[r, c]
    off, side_r, side_c = _neighbour_offsets(w)
    ns = np.full(n, UNREACHED, dtype=np.int32)
    nd = np.full(n, UNREACHED, dtype=np.int32)
    dist = np.full(n, np.inf)
    nxt = np.full(n, -1, dtype=np.int64)
    early_exit = remaining > 0
    cap = 8 * n + 1
    keys = np.empty(cap, dtype=np.float64)
    vals = np.empty(cap, dtype=np.int64)
    src = (src_r + 1) * w + src_c + 1
    ns[src] = 0
    nd[src] = 0
    dist[src] = 0.0
    size = _heap_push(keys, vals, 0, 0.0, src)
    done = False
    while size > 0:
        _, u, size = _heap_pop(keys, vals, size)
        if pad[u] & 2:
            continue
        pad[u] |= 2
        if pad[u] & 4:
            remaining -= 1
            if early_exit and remaining == 0:
                done = True
                break
        du_ = dist[u]
        pu = pen[u]
        for kk in range(8):
            v = u + off[kk]
            if pad[v] & 3:
                continue
            diag = 1 if side_c[kk] != 0 and side_r[kk] != 0 else 0
            if diag and ((pad[u + side_r[kk]] | pad[u + side_c[kk]]) & 1):
                continue
            g_new = du_ + _move_cost(diag, pu, pen[v])
            if g_new >= dist[v]:
                continue
            dist[v] = g_new
            ns[v] = ns[u] + 1 - diag
            nd[v] = nd[u] + diag
            nxt[v] = u
            size = _heap_push(keys, vals, size, g_new, v)
    # After an early exit the last cell settled was never expanded, so the field is
    # complete only when the queue ran empty.
    complete = not done
    ns_out = np.full((n_rows, n_cols), UNREACHED, dtype=np.int32)
    nd_out = np.full((n_rows, n_cols), UNREACHED, dtype=np.int32)
    cost_out = np.full((n_rows, n_cols), np.inf)
    nxt_out = np.full((n_rows, n_cols), -1, dtype=np.int64)
    for r in range(n_rows):
        base = (r + 1) * w + 1
        for c in range(n_cols):
            i = base + c
            if complete or pad[i] & 2:
                ns_out[r, c] = ns[i]
                nd_out[r, c] = nd[i]
                cost_out[r, c] = dist[i] if ns[i] != UNREACHED else np.inf
                j = nxt[i]
                if j >= 0 and ns[i] != UNREACHED:
                    nxt_out[r, c] = (j // w - 1) * n_cols + (j % w - 1)
    return ns_out, nd_out, cost_out, nxt_out, complete


@_jit
def weighted_query(blocked, penalty, ns, nd, cost, r, c, src_r, src_c):
    """Move counts, cost (cells) and first step from cell (r, c) to a weighted field's source.

    Returns ``(n_straight, n_diag, cost, first)``: ``first`` is the flat index of the
    neighbour a blocked query cell leaves by (its best legal move, as for
    :func:`field_query`), -1 when the cell is settled itself; ``(-1, -1, inf, -1)`` when
    unknown.
    """
    n_cols = blocked.shape[1]
    if ns[r, c] != UNREACHED:
        return ns[r, c], nd[r, c], cost[r, c], -1
    if not blocked[r, c]:
        return -1, -1, np.inf, -1
    best_s = -1
    best_d = -1
    best = np.inf
    first = -1
    for k in range(8):
        dr = _DR[k]
        dc = _DC[k]
        if not _move_ok(blocked, r, c, dr, dc, src_r, src_c):
            continue
        vr = r + dr
        vc = c + dc
        s = ns[vr, vc]
        if s == UNREACHED:
            continue
        diag = 1 if (dr != 0 and dc != 0) else 0
        g = cost[vr, vc] + _move_cost(diag, penalty[r, c], penalty[vr, vc])
        if g < best:
            best = g
            best_s = s + 1 - diag
            best_d = nd[vr, vc] + diag
            first = vr * n_cols + vc
    return best_s, best_d, best, first


@_jit
def weighted_path(blocked, penalty, ns, nd, cost, nxt, r, c, src_r, src_c):
    """The least-cost path from (r, c) to a weighted field's source, by its next-cell links.

    Returns an int64 array of shape (K, 2), (0, 2) when (r, c) is not reached.
    """
    n_cols = blocked.shape[1]
    s0, d0, _, first = weighted_query(blocked, penalty, ns, nd, cost, r, c, src_r, src_c)
    if s0 < 0:
        return np.empty((0, 2), dtype=np.int64)
    count = s0 + d0 + 1
    path = np.empty((count, 2), dtype=np.int64)
    path[0, 0] = r
    path[0, 1] = c
    cur = first if first >= 0 else nxt[r, c]
    for i in range(1, count):
        if cur < 0:   # cannot happen on a consistent field; fail loudly upstream
            return np.empty((0, 2), dtype=np.int64)
        cr = cur // n_cols
        cc = cur - cr * n_cols
        path[i, 0] = cr
        path[i, 1] = cc
        cur = nxt[cr, cc]
    return path


@_jit
def astar_weighted(blocked, penalty, start_r, start_c, goal_r, goal_c):
    """:func:`astar` with the per-cell ``penalty``: the least-cost path.

    The Euclidean heuristic stays admissible and consistent (a move never costs less than
    its length). Returns ``(path, n_straight, n_diag, cost)``, cost in cells (``inf`` and
    -1 counts when unreachable).
    """
    n_rows, n_cols = blocked.shape
    n = n_rows * n_cols
    ns = np.full(n, UNREACHED, dtype=np.int64)
    nd = np.full(n, UNREACHED, dtype=np.int64)
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.uint8)
    cap = 8 * n + 1
    keys = np.empty(cap, dtype=np.float64)
    vals = np.empty(cap, dtype=np.int64)
    start = start_r * n_cols + start_c
    goal = goal_r * n_cols + goal_c
    ns[start] = 0
    nd[start] = 0
    g[start] = 0.0
    h0 = np.sqrt(float((start_r - goal_r) ** 2 + (start_c - goal_c) ** 2))
    size = _heap_push(keys, vals, 0, h0, start)
    found = False
    while size > 0:
        _, u, size = _heap_pop(keys, vals, size)
        if closed[u]:
            continue
        closed[u] = 1
        if u == goal:
            found = True
            break
        r = u // n_cols
        c = u - r * n_cols
        for k in range(8):
            dr = _DR[k]
            dc = _DC[k]
            if not _move_ok(blocked, r, c, dr, dc, goal_r, goal_c):
                continue
            vr = r + dr
            vc = c + dc
            v = vr * n_cols + vc
            if closed[v]:
                continue
            diag = 1 if (dr != 0 and dc != 0) else 0
            g_new = g[u] + _move_cost(diag, penalty[r, c], penalty[vr, vc])
            if g_new >= g[v]:
                continue
            g[v] = g_new
            ns[v] = ns[u] + 1 - diag
            nd[v] = nd[u] + diag
            parent[v] = u
            h = np.sqrt(float((vr - goal_r) ** 2 + (vc - goal_c) ** 2))
            size = _heap_push(keys, vals, size, g_new + h, v)
    if not found:
        return np.empty((0, 2), dtype=np.int64), -1, -1, np.inf
    count = 1
    v = goal
    while v != start:
        v = parent[v]
        count += 1
    path = np.empty((count, 2), dtype=np.int64)
    v = goal
    for i in range(count - 1, -1, -1):
        path[i, 0] = v // n_cols
        path[i, 1] = v - (v // n_cols) * n_cols
        v = parent[v]
    return path, ns[goal], nd[goal], g[goal]


@_jit
def _penalty_at(penalty, r, c):
    n_rows, n_cols = penalty.shape
    if r < 0 or r >= n_rows or c < 0 or c >= n_cols:
        return 0.0
    return penalty[r, c]


@_jit
def segment_danger(penalty, u0, v0, u1, v1):
    """Integral of ``penalty`` along a segment (grid units), in cells x penalty.

    The segment is cut where it crosses the grid's lines; each piece lies in the cell of
    its midpoint (outside the grid: 0). A piece that runs along a grid line counts with
    the larger penalty of the two cells it separates.
    """
    du = u1 - u0
    dv = v1 - v0
    length = np.sqrt(du * du + dv * dv)
    if length == 0.0:
        return 0.0
    n_u = 0
    n_v = 0
    ku0 = 0
    kv0 = 0
    if du != 0.0:
        ku0 = int(np.floor(min(u0, u1))) + 1
        ku1 = int(np.ceil(max(u0, u1))) - 1
        n_u = max(0, ku1 - ku0 + 1)
    if dv != 0.0:
        kv0 = int(np.floor(min(v0, v1))) + 1
        kv1 = int(np.ceil(max(v0, v1))) - 1
        n_v = max(0, kv1 - kv0 + 1)
    ts = np.empty(n_u + n_v + 2)
    ts[0] = 0.0
    m = 1
    for i in range(n_u):
        ts[m] = (ku0 + i - u0) / du
        m += 1
    for i in range(n_v):
        ts[m] = (kv0 + i - v0) / dv
        m += 1
    ts[m] = 1.0
    ts = np.sort(ts)
    total = 0.0
    for i in range(ts.shape[0] - 1):
        ta = ts[i]
        tb = ts[i + 1]
        if not tb > ta:
            continue
        tm = 0.5 * (ta + tb)
        um = u0 + tm * du
        vm = v0 + tm * dv
        c = int(np.floor(um))
        r = int(np.floor(vm))
        p = _penalty_at(penalty, r, c)
        if du == 0.0 and um == np.floor(um):
            p = max(p, _penalty_at(penalty, r, c - 1))
        if dv == 0.0 and vm == np.floor(vm):
            p = max(p, _penalty_at(penalty, r - 1, c))
        total += p * (tb - ta)
    return total * length


@_jit
def prune_path_danger(blocked, penalty, pts, ok_r0, ok_c0, ok_r1, ok_c1):
    """:func:`prune_path` where a shortcut must also fly no more danger than the chain.

    A later point is in sight from the anchor when the segment is clear of blocked cells
    (:func:`segment_clear`) and its :func:`segment_danger` is at most that of the chain
    between the two points (measured the same way, plus 1e-9 relative).
    """
    k = pts.shape[0]
    keep = np.empty(k, dtype=np.int64)
    if k == 0:
        return keep[:0]
    cum = np.zeros(k)
    for i in range(1, k):
        cum[i] = cum[i - 1] + segment_danger(penalty, pts[i - 1, 0], pts[i - 1, 1], pts[i, 0], pts[i, 1])
    keep[0] = 0
    n_keep = 1
    anchor = 0
    while anchor < k - 1:
        nxt = anchor + 1
        j = anchor + 2
        misses = 0
        while j < k and misses < LOOKAHEAD:
            ok = segment_clear(blocked, pts[anchor, 0], pts[anchor, 1], pts[j, 0], pts[j, 1],
                               ok_r0, ok_c0, ok_r1, ok_c1)
            if ok:
                chain = cum[j] - cum[anchor]
                ok = segment_danger(penalty, pts[anchor, 0], pts[anchor, 1], pts[j, 0], pts[j, 1]) \
                    <= chain + 1e-9 * (1.0 + chain)
            if ok:
                nxt = j
                misses = 0
            else:
                misses += 1
            j += 1
        keep[n_keep] = nxt
        n_keep += 1
        anchor = nxt
    return keep[:n_keep]
