"""Paths a fixed-wing can fly: a forward search with turns, and a check of any path.

The grid planner's path (:mod:`planner.waypoints`) is a chain of cell centres pruned by
line of sight: obstacle-free as a polyline, but a 25 m/s aircraft cannot turn on a point.
It flies arcs of at least its turn radius ``R = u^2 / (g tan(bank))``
(:func:`planner.mission.turn_radius_m`), starts from the heading it has, and cuts or
overshoots every corner. This module plans for that aircraft and says where a path is
not flyable.

The flight-track model
----------------------
:func:`fillet_track` is how an autopilot that follows the line between waypoints and
anticipates its turns (ArduPlane's L1 controller) flies a waypoint list: from the start
heading it turns at ``R`` toward the first waypoint, then flies each leg straight and
joins the next leg by the arc of radius ``R`` tangent to both (the turn starts
``R tan(dpsi / 2)`` before the waypoint). A turn whose tangent points do not fit on
its legs is flown on a tighter arc here and reported as not flyable.

The forward search
------------------
:func:`forward_path` is a weighted hybrid A* (Dolgov et al., 2008) on
``(x, y, heading)``: from the aircraft's position and exact heading it expands three
primitives (left arc, straight, right arc, each ``R * 2 pi / n_bins`` long, arcs at the
planning radius), keeps one node per (cell, heading bin), and from every expanded node
tries the turn-then-straight shot at the goal, which ends the search when it is clear.
Every primitive is sampled against the cells with a clearance; the goal's surroundings
(a target over an obstacle) and the start's (an aircraft that overshot into one) are
exempt. The heuristic is the grid planner's exact shortest-path field to the target
(the one the cost matrix is read from), never below the straight-line distance. The
dense path is then simplified (Ramer-Douglas-Peucker) to the fewest waypoints whose
fillet track, at the aircraft's turn radius, is still clear of every cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _forward_search as k
from .frames import wrap_pi
from .grid import OccupancyGrid
from .waypoints import segment_clear

__all__ = ["Flyability", "ForwardPath", "LegIssue", "check_flyable", "fillet_track", "forward_path",
           "proximity_map"]


@dataclass(frozen=True)
class LegIssue:
    """Why one leg of a path is not flyable.

    Parameters
    ----------
    leg : int
        Leg index: leg ``j`` runs from waypoint ``j`` to waypoint ``j + 1``.
    reason : str
        Human-readable, e.g. ``"the turn of 135 deg at waypoint 2 enters cell (4, 7)"``.
    cell : (int, int) or None
        The first blocked cell the flown track enters on this leg, if any.
    """

    leg: int
    reason: str
    cell: tuple[int, int] | None = None


@dataclass(frozen=True)
class Flyability:
    """Result of :func:`check_flyable`.

    Parameters
    ----------
    flyable : bool
        The modelled flight track enters no blocked cell (exempt zones aside) and every
        turn fits its legs.
    issues : tuple of LegIssue
        One per leg that is not flyable, in leg order.
    turn_radius_m : float
        The radius the check assumed.
    cautions : tuple of LegIssue
        Legs of a flyable path whose modelled track keeps out of the cells only by less
        than the model's own error (``path_model = "fitted"``: a track clear only without
        :data:`planner.flight_model.FIT_MARGIN_M`): the aircraft may graze the cell named.
        Empty for a path that is not flyable (its issues say more).
    """

    flyable: bool
    issues: tuple[LegIssue, ...]
    turn_radius_m: float
    cautions: tuple[LegIssue, ...] = ()

    def caution_summary(self) -> str:
        """One line: the cautions of a flyable path, or ``""``."""
        return "; ".join(f"leg {i.leg}: {i.reason}" for i in self.cautions) if self.flyable else ""

    def summary(self) -> str:
        """One line: ``"flyable"`` or the first issues."""
        if self.flyable:
            return "flyable"
        text = "; ".join(f"leg {i.leg}: {i.reason}" for i in self.issues[:3])
        more = len(self.issues) - 3
        return text + (f"; and {more} more" if more > 0 else "")


@dataclass(frozen=True, eq=False)
class ForwardPath:
    """A path found by :func:`forward_path`.

    Parameters
    ----------
    track : ndarray of shape (K, 2)
        The searched path, densely sampled (ENU m), from the start to the goal.
    waypoints : ndarray of shape (W, 2)
        Its simplified waypoints (ENU m), start and goal included.
    length_m : float
        Length of ``track`` (m).
    expanded : int
        Nodes the search expanded.
    """

    track: np.ndarray
    waypoints: np.ndarray
    length_m: float
    expanded: int


#: A turn still fits its legs when its tangent points need up to this fraction more leg
#: than there is: the aircraft then turns that much tighter than its turn radius (5 %:
#: about 2 degrees more bank at 45). Without it the polyline of an arc flown at exactly
#: the turn radius, vertices on the arc, would never fit (tan > sin).
TIGHT_TOLERANCE = 0.05


def proximity_map(grid: OccupancyGrid, reach_m: float) -> np.ndarray:
    """Nearness of each cell to the obstacles, ``1 - d / reach_m`` clipped to ``[0, 1]``.

    ``d`` is the distance (m) from the cell's centre to the nearest blocked cell's
    centre, less half a cell (about the distance to its edge); blocked cells are 1.

    Returns
    -------
    ndarray of float64, shape (n_rows, n_cols)
    """
    from scipy.ndimage import distance_transform_edt

    if not grid.blocked.any():
        return np.zeros(grid.shape)
    d = distance_transform_edt(~grid.blocked) * grid.geometry.cell_m - 0.5 * grid.geometry.cell_m
    return np.clip(1.0 - d / max(reach_m, 1e-9), 0.0, 1.0)


def _arc(p0, psi0: float, side: int, radius: float, length: float, spacing: float) -> tuple[np.ndarray, float]:
    """Samples (n, 2) of an arc (``side`` +1 right, -1 left, 0 straight), end heading."""
    n = max(1, int(math.ceil(length / spacing)))
    s = length * np.arange(1, n + 1) / n
    if side == 0:
        pts = p0 + s[:, None] * np.array([math.sin(psi0), math.cos(psi0)])
        return pts, psi0
    psi = psi0 + side * s / radius
    pts = np.empty((n, 2))
    pts[:, 0] = p0[0] + side * radius * (math.cos(psi0) - np.cos(psi))
    pts[:, 1] = p0[1] + side * radius * (np.sin(psi) - math.sin(psi0))
    return pts, float(psi[-1])


def _bearing(a, b) -> float:
    return math.atan2(b[0] - a[0], b[1] - a[1])


def _start_turn(p0, psi0: float, target, radius: float, spacing: float):
    """Turn at ``radius`` from ``(p0, psi0)`` until pointing at ``target``.

    Returns the arc samples (n, 2), possibly empty, and whether the target lies inside
    the turning circle (then no such turn reaches it).
    """
    err = wrap_pi(_bearing(p0, target) - psi0)
    if abs(err) < 1e-9:
        return np.empty((0, 2)), False
    side = 1 if err > 0 else -1
    centre = np.array([p0[0] + side * radius * math.cos(psi0), p0[1] - side * radius * math.sin(psi0)])
    if math.hypot(*(np.asarray(target) - centre)) <= radius:
        return np.empty((0, 2)), True
    step = min(spacing, 0.05 * radius)
    pts = []
    p, psi, arc = np.asarray(p0, dtype=float), psi0, 0.0
    while side * wrap_pi(_bearing(p, target) - psi) > 0 and arc < 2 * math.pi * radius:
        arc += step
        (p,), psi = _arc(np.asarray(p0, dtype=float), psi0, side, radius, arc, arc)
        pts.append(p)
    return np.array(pts).reshape(-1, 2), False


def fillet_track(waypoints, *, turn_radius_m: float, start_heading: float | None = None,
                 spacing_m: float = 5.0) -> tuple[np.ndarray, np.ndarray, tuple[tuple[int, str], ...]]:
    """The modelled flight track of a waypoint list (see the module docstring).

    Parameters
    ----------
    waypoints : array_like of shape (W, 2)
        ENU metres, W >= 2; the first is where the aircraft is.
    turn_radius_m : float, keyword-only
        The aircraft's turn radius (m), > 0.
    start_heading : float, optional
        The aircraft's heading at the first waypoint (rad, clockwise from north); None
        starts on the first leg's bearing.
    spacing_m : float
        Largest distance between samples (m).

    Returns
    -------
    samples : ndarray of shape (K, 2)
        ENU m, from the first waypoint to the last.
    leg : ndarray of int, shape (K,)
        The leg each sample belongs to (a fillet belongs to the leg it leaves).
    tight : tuple of (int, str)
        Legs whose turns do not fit (leg index, reason).
    """
    wps = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(wps) < 2:
        raise ValueError("a flight track needs at least two waypoints")
    if not turn_radius_m > 0:
        raise ValueError("turn_radius_m must be > 0")
    radius = float(turn_radius_m)
    n_legs = len(wps) - 1
    bearings = np.array([_bearing(wps[j], wps[j + 1]) for j in range(n_legs)])
    turns = np.array([wrap_pi(bearings[j] - bearings[j - 1]) for j in range(1, n_legs)])
    tangent = radius * np.tan(np.abs(turns) / 2.0)          # at waypoints 1 .. W-2
    tight: list[tuple[int, str]] = []
    samples = [wps[:1]]
    legs = [np.zeros(1, dtype=np.int64)]
    p = wps[0].copy()
    if start_heading is not None:
        arc, inside = _start_turn(p, float(start_heading), wps[1], radius, spacing_m)
        if inside:
            tight.append((0, f"waypoint 1 lies inside the {radius:.0f} m turning circle from the start heading"))
        if len(arc):
            samples.append(arc)
            legs.append(np.zeros(len(arc), dtype=np.int64))
            p = arc[-1]
    for j in range(n_legs):
        end = wps[j + 1]
        t_in = tangent[j] if j < n_legs - 1 else 0.0
        d = math.hypot(*(end - p))
        fit = t_in <= d * (1.0 + TIGHT_TOLERANCE) + 1e-9
        if not fit:
            tight.append((j + 1, f"the turn of {math.degrees(abs(turns[j])):.0f} deg at waypoint {j + 1} needs "
                                 f"{t_in:.0f} m of leg at radius {radius:.0f} m, has {d:.0f} m"))
        t_use = min(t_in, d)
        direction = (end - p) / d if d > 0 else np.array([math.sin(bearings[j]), math.cos(bearings[j])])
        straight_end = end - direction * t_use
        n = max(1, int(math.ceil((d - t_use) / spacing_m)))
        seg = p + (straight_end - p) * (np.arange(1, n + 1) / n)[:, None]
        samples.append(seg)
        legs.append(np.full(n, j, dtype=np.int64))
        p = straight_end
        if j < n_legs - 1 and abs(turns[j]) > 1e-9:
            r = radius if fit else t_use / math.tan(abs(turns[j]) / 2.0)
            side = 1 if turns[j] > 0 else -1
            psi = math.atan2(direction[0], direction[1])
            arc, _ = _arc(p, psi, side, r, r * abs(turns[j]), spacing_m)
            samples.append(arc)
            legs.append(np.full(len(arc), j + 1, dtype=np.int64))
            p = arc[-1]
    return np.concatenate(samples), np.concatenate(legs), tuple(tight)


def check_flyable(grid: OccupancyGrid, waypoints, *, turn_radius_m: float, start_heading: float | None = None,
                  goal_free_m: float = 0.0, start_free_m: float = 0.0, spacing_m: float | None = None) -> Flyability:
    """Whether the modelled flight track of ``waypoints`` keeps out of every blocked cell.

    Parameters
    ----------
    grid : OccupancyGrid
    waypoints : array_like of shape (W, 2)
        ENU metres; the first is the aircraft's position.
    turn_radius_m : float, keyword-only
    start_heading : float, optional
        Rad, clockwise from north.
    goal_free_m, start_free_m : float
        Samples this close to the last (first) waypoint are not checked: the aircraft
        circles its target there, or starts there. The start's own cell is always exempt.
    spacing_m : float, optional
        Sample spacing (m); default a fifth of a cell.

    Returns
    -------
    Flyability
    """
    geom = grid.geometry
    spacing = geom.cell_m / 5.0 if spacing_m is None else float(spacing_m)
    wps = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    samples, leg, tight = fillet_track(wps, turn_radius_m=turn_radius_m, start_heading=start_heading,
                                       spacing_m=spacing)
    exempt = (np.hypot(*(samples - wps[0]).T) <= start_free_m) | (np.hypot(*(samples - wps[-1]).T) <= goal_free_m)
    exempt[0] = True   # where the aircraft is: it may touch a cell's corner, it does not enter it
    ok_r, ok_c = (int(v) for v in geom.world_to_cell(wps[0]))
    uv = np.ascontiguousarray(geom.to_grid_units(samples))
    hit = k.points_hit(grid.cells_u8, uv, 0.0, ok_r, ok_c) & ~exempt
    issues: dict[int, LegIssue] = {j: LegIssue(j, why) for j, why in tight}
    for i in np.flatnonzero(hit):
        j = int(leg[i])
        if j in issues and issues[j].cell is not None:
            continue
        cell = tuple(int(v) for v in geom.world_to_cell(samples[i]))
        what = "the start turn" if j == 0 and start_heading is not None and i < np.argmax(leg > 0) else f"leg {j}"
        reason = f"{what} enters blocked cell {cell}"
        if j in issues:
            reason = issues[j].reason + "; " + reason
        issues[j] = LegIssue(j, reason, cell)
    ordered = tuple(issues[j] for j in sorted(issues))
    return Flyability(not ordered, ordered, float(turn_radius_m))


def _dense(us, vs, psis, radius_cells: float, spacing_cells: float) -> np.ndarray:
    """Samples (grid units) of the search's path: its node states joined by arcs."""
    out = [np.array([[us[0], vs[0]]])]
    for i in range(len(us) - 1):
        p0 = np.array([us[i], vs[i]])
        p1 = np.array([us[i + 1], vs[i + 1]])
        dpsi = psis[i + 1] - psis[i]      # headings come unwrapped from the search
        if abs(dpsi) < 1e-9:
            n = max(1, int(math.ceil(math.hypot(*(p1 - p0)) / spacing_cells)))
            out.append(p0 + (p1 - p0) * (np.arange(1, n + 1) / n)[:, None])
            continue
        arc, _ = _arc(p0, float(psis[i]), 1 if dpsi > 0 else -1, radius_cells, radius_cells * abs(dpsi),
                      spacing_cells)
        arc[-1] = p1   # the shot's arc was walked in steps: end exactly where the search did
        out.append(arc)
    return np.concatenate(out)


def forward_path(grid: OccupancyGrid, start_xy, start_heading: float, goal_xy, *, turn_radius_m: float,
                 goal_radius_m: float, heuristic: np.ndarray | None = None, plan_radius_factor: float = 1.2,
                 clearance_m: float = 0.0, start_free_m: float = 0.0, n_bins: int = 16,
                 weight: float = 1.5, max_expand: int = 20000, max_length_m: float | None = None,
                 turn_cost: float = 0.1, reverse_cost: float = 1.0, proximity: np.ndarray | None = None,
                 proximity_cost: float = 0.0, shot_every: int = 4) -> ForwardPath | None:
    """Search a path the aircraft can fly from its position and heading to the goal.

    Parameters
    ----------
    grid : OccupancyGrid
    start_xy : array_like of shape (2,)
        ENU m.
    start_heading : float
        Rad, clockwise from north.
    goal_xy : array_like of shape (2,)
        ENU m; reached within ``goal_radius_m``.
    turn_radius_m : float, keyword-only
        The aircraft's turn radius (m).
    goal_radius_m : float
        Samples this close to the goal are exempt from the cell check (the aircraft
        circles its target there) and the waypoint simplification keeps them free.
    heuristic : ndarray of float64, shape (n_rows, n_cols), optional
        Distance (cells) from each cell to the goal; negative where unknown.
    plan_radius_factor : float
        The search's arcs are this much wider than ``turn_radius_m``, a margin for the
        guidance's lag; the waypoints are still checked at ``turn_radius_m``.
    clearance_m : float
        Keep the searched path this far from blocked cells (m).
    start_free_m : float
        Samples this close to the start are not checked.
    n_bins : int
        Heading bins (primitive turn = 360 / n_bins degrees).
    weight : float
        Heuristic weight (>= 1; 1 is plain A*, larger is faster and less short).
    max_expand : int
        Expansion budget; the search gives up after it.
    max_length_m : float, optional
        Longest path accepted (m); default five times the straight-line distance plus
        a full turn.
    turn_cost, reverse_cost : float
        Steering penalties: an arc costs ``1 + turn_cost`` times its length, reversing
        the turn direction ``reverse_cost`` primitive lengths more.
    proximity : ndarray of float64, shape (n_rows, n_cols), optional
        Nearness of each cell to obstacles in ``[0, 1]`` (:func:`proximity_map`).
    proximity_cost : float
        A primitive ending in a cell of proximity ``p`` costs ``1 + proximity_cost * p``
        times its length: paths keep to the middle of the free space where there is room.
    shot_every : int
        Try the turn-then-straight shot at the goal from every ``shot_every``-th expanded
        node (and from every node within four turn radii of the goal).

    Returns
    -------
    ForwardPath or None
        None when no path was found within the budget.
    """
    if not (turn_radius_m > 0 and goal_radius_m >= 0 and plan_radius_factor >= 1.0 and weight >= 1.0):
        raise ValueError("turn_radius_m > 0, goal_radius_m >= 0, plan_radius_factor >= 1 and weight >= 1 required")
    if n_bins < 4 or max_expand < 1 or shot_every < 1:
        raise ValueError("n_bins >= 4, max_expand >= 1 and shot_every >= 1 required")
    geom = grid.geometry
    cell = geom.cell_m
    start = np.asarray(start_xy, dtype=float)
    goal = np.asarray(goal_xy, dtype=float)
    (u0, v0), (ug, vg) = geom.to_grid_units(np.array([start, goal]))
    radius = turn_radius_m * plan_radius_factor / cell
    if max_length_m is None:
        max_length_m = 5.0 * math.hypot(*(goal - start)) + 2 * math.pi * turn_radius_m * plan_radius_factor
    hfield = np.full(geom.shape, -1.0) if heuristic is None else np.ascontiguousarray(heuristic, dtype=np.float64)
    prox = np.zeros(geom.shape) if proximity is None else np.ascontiguousarray(proximity, dtype=np.float64)
    spacing = min(0.2, radius * 0.1)
    (status, us, vs, psis), expanded = k.forward_search(
        grid.cells_u8, hfield, prox, u0, v0, float(start_heading), ug, vg, goal_radius_m / cell, radius, int(n_bins),
        spacing, clearance_m / cell, start_free_m / cell, goal_radius_m / cell, float(weight), int(max_expand),
        max_length_m / cell, float(turn_cost), float(reverse_cost), float(proximity_cost), int(shot_every))
    if status != k.FOUND:
        return None
    def to_world(uv):
        return np.column_stack([geom.xmin + uv[:, 0] * cell, geom.ymin + uv[:, 1] * cell])

    track = to_world(_dense(us, vs, psis, radius, spacing))
    track[0], track[-1] = start, goal
    ends = [tuple(int(v) for v in geom.world_to_cell(p)) for p in (start, goal)]
    # The vertices lie outside the arcs: a guidance that flies at them (pursuit) flies the
    # polyline, so it must be clear too; finer pieces bring the vertices onto the arcs.
    for piece in (0.5 * math.pi, 0.25 * math.pi, 0.125 * math.pi):
        wps = to_world(_turn_vertices(us, vs, psis, radius, piece))
        wps[0], wps[-1] = start, goal
        if all(segment_clear(grid, a, b, allow_cells=ends) for a, b in zip(wps[:-1], wps[1:])):
            break
    length = float(np.sum(np.hypot(*np.diff(track, axis=0).T)))
    return ForwardPath(track, wps, length, int(expanded))


def _turn_vertices(us, vs, psis, radius: float, max_piece: float = 0.5 * math.pi) -> np.ndarray:
    """Waypoints (grid units) whose fillet track is the search's path.

    The path is straight runs joined by arcs of ``radius``; each arc (split into pieces
    of at most ``max_piece`` radians, so every vertex stays near the arc: within
    ``radius (sec(max_piece / 2) - 1)``, 41 % of it at 90 degrees) becomes the one vertex
    where the tangents at its ends meet, ``radius * tan(turn / 2)`` past its start.
    An autopilot that anticipates its turns flies that vertex as the same arc (at its
    own, tighter radius, slightly nearer the vertex); straight runs add nothing.
    """
    out = [(us[0], vs[0])]
    i, n = 0, len(us) - 1
    while i < n:
        dpsi = psis[i + 1] - psis[i]      # unwrapped: an arc may pass half a turn
        if abs(dpsi) < 1e-9:
            i += 1
            continue
        side = 1 if dpsi > 0 else -1
        j, total = i, 0.0
        while j < n:                       # the whole run of arcs turning to this side
            d = psis[j + 1] - psis[j]
            if abs(d) < 1e-9 or (d > 0) != (side > 0):
                break
            total += d
            j += 1
        pieces = max(1, int(math.ceil(abs(total) / max_piece - 1e-9)))
        theta = total / pieces
        for m in range(pieces):
            psi_a = psis[i] + m * theta
            u_a, v_a, _ = k.arc_point(us[i], vs[i], psis[i], side, radius, radius * abs(m * theta))
            t_len = radius * math.tan(abs(theta) / 2.0)
            out.append((u_a + t_len * math.sin(psi_a), v_a + t_len * math.cos(psi_a)))
        i = j
    out.append((us[-1], vs[-1]))
    return np.array(out, dtype=float)
