"""Where an aircraft circles its target: a loiter that keeps clear of the cells.

A fixed-wing on station circles (``NAV_LOITER_UNLIM``). Centred on a target that sits on
or beside an obstacle, the circle crosses blocked cells on every lap. :func:`plan_loiter`
tries circles of a few radii (from the aircraft's smallest) centred on the target and
around it, close enough that the target stays inside the circle, and keeps the one that
crosses the fewest blocked cells (ties: the smallest offset, then the smallest radius).
Where no candidate is clear, the best one is returned with the share of its track over
blocked cells, for the report; nothing is hidden.

Two aircraft on one target at one altitude (spare agents sent to their closest target,
with no altitude layers) would circle the same circle. ``taken`` lists the circles
already given out at that altitude; a candidate is kept only if it is at least
``separation_m`` from each of them everywhere: circles whose centres are farther apart
than both radii plus the separation, or concentric ones whose radii differ by at least
the separation (their aircraft never come closer than that, whatever their phase).

:func:`plan_loiter` is for an aircraft that flies to the centre before it circles (the
paper's). ArduPlane does not: in AUTO it flies toward a ``NAV_LOITER_UNLIM`` point as a
waypoint until it is three radii from it, then joins the circle from outside with its
loiter law, turning in the circle's direction, and never passes over the centre.
:func:`plan_station` is for that aircraft. It predicts the flown track of the mission,
its last leg, the entry and a lap and a quarter of the circle
(:func:`planner.flight_model.fly_l1` with the loiter), for circles of the aircraft's
preferred radius down to its turn radius (never below: the circle it can hold), both
directions and centres around the target whose circle passes within ``reach_m`` of it
(the aircraft must come that close to count as arrived); the first, in order of
preference, whose predicted track keeps ``margin_m`` from blocked cells and comes within
``reach_m`` of the target is kept. Where none does, the best is returned with what its
track does (the ``loiter_note``). Each circle is checked on its own first (its points
``margin_m`` from the cells), so only circles that fit are flown.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import _forward_search as k
from . import _track_check as checks
from .flight_model import FlightPrefix, FlownTrack, L1Model, fly_l1, fly_prefix
from .grid import OccupancyGrid

__all__ = ["Approach", "LOITER_MARGIN_M", "LoiterPlan", "circles_separated", "first_entry_s", "plan_loiter",
           "plan_station"]

#: Candidate radii, as multiples of the smallest radius.
RADIUS_STEPS = (1.0, 1.25, 1.5, 2.0)
#: Candidate centre offsets from the target, as fractions of the radius (< 1: the target
#: stays inside the circle, within sensor range of the aircraft on every lap).
OFFSET_STEPS = (0.0, 0.3, 0.6)
#: Directions of the offset centres.
N_DIRECTIONS = 8


@dataclass(frozen=True, eq=False)
class LoiterPlan:
    """A loiter circle.

    Parameters
    ----------
    centre : ndarray of shape (2,)
        ENU m.
    radius_m : float
    direction : int
        +1 clockwise (ArduPlane's positive loiter radius), -1 counter-clockwise.
    blocked_fraction : float
        Share of the circle's track over blocked cells, in ``[0, 1]``.
    separated : bool
        Whether the circle keeps ``separation_m`` from every circle in ``taken``.
    waypoints : ndarray of shape (W, 2), optional
        :func:`plan_station`: the mission it ends, from the aircraft, its last point the
        centre (the point before it the aim, when the aircraft flies over it first).
    acceptance_m : ndarray of shape (W,), optional
        :func:`plan_station`: each waypoint's param2 (m), or None (the approach's defaults).
    approach : int
        :func:`plan_station`: which of its approaches it ends.
    track : FlownTrack, optional
        :func:`plan_station`: the predicted flight, with the entry and a lap and a quarter.
    track_note : str
        :func:`plan_station`: what the predicted flight does wrong ("" when it keeps clear
        and reaches the aim).
    clearance_m : float, optional
        :func:`plan_station`: the margin from blocked cells (m) the predicted flight keeps,
        one of its ``margins_m`` (the first where the space allows; the prediction's own
        error is of that order), 0 when it keeps none; None from :func:`plan_loiter`.
    """

    centre: np.ndarray
    radius_m: float
    direction: int
    blocked_fraction: float
    separated: bool = True
    waypoints: np.ndarray | None = None
    acceptance_m: np.ndarray | None = None
    approach: int = -1
    track: FlownTrack | None = None
    track_note: str = ""
    clearance_m: float | None = None

    @property
    def clear(self) -> bool:
        return self.blocked_fraction == 0.0 and self.separated and not self.track_note

    def summary(self) -> str:
        """One line for the log and the report."""
        turn = "" if self.direction == 1 else " counter-clockwise"
        where = f"loiter r={self.radius_m:.0f} m{turn} at ({self.centre[0]:.0f}, {self.centre[1]:.0f})"
        notes = []
        if self.blocked_fraction > 0:
            notes.append(f"{100 * self.blocked_fraction:.0f} % of it over blocked cells")
        if self.track_note:
            notes.append(self.track_note)
        if not self.separated:
            notes.append("closer than the separation minimum to another loiter at this altitude")
        return where + (": " + "; ".join(notes) if notes else "")


def circles_separated(c1, r1: float, d1: int, c2, r2: float, d2: int, separation_m: float) -> bool:
    """Whether two aircraft circling ``(c1, r1, d1)`` and ``(c2, r2, d2)`` stay apart.

    Apart circles (centres more than ``r1 + r2 + separation_m`` apart) always are;
    concentric ones are when their radii differ by at least ``separation_m``. Anything
    else may bring the two aircraft together at some phase. ``d1`` and ``d2`` (the
    directions) do not change the answer; they are taken so callers pass whole circles.
    """
    gap = math.hypot(c1[0] - c2[0], c1[1] - c2[1])
    if gap >= r1 + r2 + separation_m:
        return True
    # Two points on concentric circles are never closer than the radii's difference,
    # whichever way and however fast each circle is flown.
    return gap < 1e-6 and abs(r1 - r2) >= separation_m


def _blocked_fraction(grid: OccupancyGrid, centre, radius: float) -> float:
    geom = grid.geometry
    n = max(16, int(math.ceil(2 * math.pi * radius / (geom.cell_m / 5.0))))
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    pts = np.column_stack([centre[0] + radius * np.sin(a), centre[1] + radius * np.cos(a)])
    uv = np.ascontiguousarray(geom.to_grid_units(pts))
    return float(np.mean(k.points_hit(grid.cells_u8, uv, 0.0, -1, -1)))


def plan_loiter(grid: OccupancyGrid, target_xy, *, min_radius_m: float, direction: int = 1,
                taken=(), separation_m: float = 50.0, max_offset_m: float | None = None) -> LoiterPlan:
    """The loiter over a target that crosses the fewest blocked cells.

    Parameters
    ----------
    grid : OccupancyGrid
    target_xy : array_like of shape (2,)
        ENU m.
    min_radius_m : float, keyword-only
        The smallest circle the aircraft holds (m), > 0.
    direction : int
        +1 clockwise, -1 counter-clockwise.
    taken : iterable of (centre (2,), radius_m, direction)
        Circles already given to other aircraft at this altitude.
    separation_m : float
        The separation minimum (m).
    max_offset_m : float, optional
        Largest distance (m) of the centre from the target: the aircraft flies to the
        centre first, so within the capture radius of the target it counts as arrived.

    Returns
    -------
    LoiterPlan
        The best candidate; ``clear`` says whether it is clear of cells and of ``taken``.
    """
    if not min_radius_m > 0:
        raise ValueError("min_radius_m must be > 0")
    if direction not in (1, -1):
        raise ValueError("direction must be +1 or -1")
    target = np.asarray(target_xy, dtype=float).reshape(2)
    taken = list(taken)
    centres = np.asarray([c for c, _, _ in taken], dtype=float).reshape(-1, 2)
    radii_taken = np.asarray([r for _, r, _ in taken], dtype=float)
    gap = np.hypot(centres[:, 0] - target[0], centres[:, 1] - target[1])
    radii = [min_radius_m * s for s in RADIUS_STEPS]
    # Concentric with what is taken, one separation out: the first place a second
    # aircraft on the same target can circle it.
    radii += [float(r) + separation_m for r in radii_taken[gap < 1e-6]]
    # Only circles near the target can come within the separation minimum of a candidate
    # (centres at most reach from the target, radii at most the largest): the others are
    # apart from every one of them, and a swarm of 1,000 would test each of them 12 times.
    reach = max(OFFSET_STEPS) * max(radii)
    if max_offset_m is not None:
        reach = min(reach, float(max_offset_m))
    near = np.flatnonzero(gap < reach + max(radii) + separation_m + 1e-6 + radii_taken)
    taken = [(centres[i], float(radii_taken[i]), int(taken[i][2])) for i in near]
    best = None
    for offset in OFFSET_STEPS:
        n_dir = 1 if offset == 0.0 else N_DIRECTIONS
        for m in range(n_dir):
            ang = 2 * math.pi * m / n_dir
            for radius in sorted(radii):
                if max_offset_m is not None and offset * radius > max_offset_m:
                    continue
                centre = target + offset * radius * np.array([math.sin(ang), math.cos(ang)])
                sep = all(circles_separated(centre, radius, direction, c, r, d, separation_m) for c, r, d in taken)
                frac = _blocked_fraction(grid, centre, radius)
                key = (not sep, frac, offset, radius)
                if best is None or key < best[0]:
                    best = (key, LoiterPlan(centre, float(radius), direction, frac, sep))
                if sep and frac == 0.0 and offset == 0.0:
                    return best[1]
    return best[1]


# -- loiters joined from outside (ArduPlane's) ---------------------------------------------

#: Loiter radii tried by :func:`plan_station`, as multiples of the aircraft's turn radius
#: (the bank limit's, the smallest circle it holds), and never above its preferred radius.
TURN_RADIUS_STEPS = (1.2, 1.12, 1.05, 1.0)

#: Distances (m) the predicted loiter track keeps from blocked cells, tried in turn: the
#: first is above the loiter prediction's largest error against the simulated aircraft
#: (6.7 m over 40 random entries, tests/planner/test_loiter_station.py); the second is what
#: a circle of the turn radius in a street two turn radii wide leaves (150 m streets at
#: 25 m/s and 45 degrees: 11 m each side of the circle, less the entry's swing).
LOITER_MARGINS_M = (10.0, 5.0)
LOITER_MARGIN_M = LOITER_MARGINS_M[0]

#: A circle is flown only if it keeps the margin plus this much (m) from the cells on its
#: own: the capture swings a few metres outside the circle (2-5 m at 25 m/s and 45 degrees).
ENTRY_SWING_M = 3.0

#: Directions of the centres around the target.
STATION_DIRECTIONS = 16

#: Spacing (m) of the centre distances tried from the target.
OFFSET_STEP_M = 8.0

#: Circle samples for the check of a circle on its own.
CIRCLE_POINTS = 72

#: Laps of the circle predicted after the capture (plus :data:`ENTRY_S` for the capture).
CHECK_LAPS = 1.25
ENTRY_S = 10.0

#: Most predicted flights per approach, margin, direction and kind (twice for joined
#: circles); circles that fit nowhere: the few over the fewest blocked cells; clear but late
#: circles kept per approach and margin; predicted flights per plan in all.
PER_KIND = 8
MAX_FALLBACK = 6
MAX_CLEAR = 3
MAX_TRIALS = 96

#: A loiter whose predicted track reaches the aim more than this (s) after the mission alone
#: would is late: kept only when no clear one is on time.
ON_TIME_S = 2.0

#: A circle flown after the aim (kept as a waypoint) but not through it has its centre at
#: least this much (m) farther from the aim than its radius: the aircraft joins it from outside.
BEYOND_M = 10.0

#: ... and off to the side of the last leg by at least this bearing (rad): one straight
#: ahead is met head-on, from too close to turn onto it (predicted: it swings wide).
BEYOND_SIDE = math.pi / 4

#: The aim kept as a waypoint before a loiter through it is reached this many seconds of
#: flight before it (its param2, whole metres): about the roll-in, so the turn onto the
#: circle starts as the aircraft passes over the aim (measured at 25 m/s and a circle of the
#: turn radius: 5 m of acceptance swings 18 m outside the circle, 25 m 4 m, and passes the
#: aim 1 m off).
OVER_LEAD_S = 1.0

#: An aim this close (m) to where the aircraft is, beyond the distance at which it would be
#: reached, is not kept as a waypoint: a position or a heading a little off at the upload
#: puts it out of reach behind the aircraft, which then turns back for it (measured on the
#: campus map: an aim 24.4 m away with 25 m of acceptance, predicted reached at once, was
#: turned back for and the aircraft flew 62 m into a building).
KEEP_AIM_MARGIN_M = 15.0


@dataclass(frozen=True, eq=False)
class Approach:
    """A mission flown into a loiter, for :func:`plan_station`.

    Parameters
    ----------
    waypoints : ndarray of shape (W, 2)
        ENU m, W >= 2: from the aircraft's position to the aim, which the loiter's centre
        replaces.
    speed, bank_limit_deg, heading, turn_rate : float
        The aircraft's ground speed (m/s), bank limit (deg), heading (rad, clockwise from
        north) and turn rate (rad/s, clockwise positive) at ``waypoints[0]``.
    acceptance_m : ndarray of shape (W,), optional
        Each waypoint's param2 (m; 0: the turn distance), as :func:`fly_l1` takes them.
    model : L1Model, optional
    """

    waypoints: np.ndarray
    speed: float
    bank_limit_deg: float
    heading: float
    turn_rate: float = 0.0
    acceptance_m: np.ndarray | None = None
    model: L1Model | None = None


#: Clearance maps (:func:`_clearance_map`) of the last few grids.
_CLEARANCE: dict[int, tuple] = {}


def _clearance_map(grid: OccupancyGrid):
    """``(distance (H, W) m, x0, y0, res)``: for a raster of points ``res`` apart (a fifth of a
    cell, at most 5 m) over the grid, the distance from each to the nearest point of a
    blocked cell or of the outside of the area (within a point's spacing). Cached per grid."""
    hit = _CLEARANCE.get(id(grid))
    if hit is not None and hit[0] is grid:
        return hit[1]
    from scipy.ndimage import distance_transform_edt

    geom = grid.geometry
    sub = max(1, int(math.ceil(geom.cell_m / 5.0)))
    res = geom.cell_m / sub
    fine = np.kron(grid.blocked, np.ones((sub, sub), dtype=bool))
    fine = np.pad(fine, 1, constant_values=True)            # the outside of the area
    dist = distance_transform_edt(~fine) * res - 0.5 * res  # to the blocked points' edge, about
    out = (dist, geom.xmin - 0.5 * res, geom.ymin - 0.5 * res, res)
    if len(_CLEARANCE) >= 4:
        _CLEARANCE.pop(next(iter(_CLEARANCE)))
    _CLEARANCE[id(grid)] = (grid, out)
    return out


class _Circles:
    """The candidate circles around one aim, in order of preference (larger radius, then the
    centre nearest the bearing ``lead`` (beyond the aim on the way in), then the circle
    passing nearest the aim, or on station the centre nearest it), with their samples for
    the checks on their own.

    The centres are a polar lattice around the aim (:data:`STATION_DIRECTIONS`, every
    :data:`OFFSET_STEP_M`) and, where a clearance ``need_m`` is given and no circle of the
    lattice of a radius has its disc of the radius plus ``need_m`` free, every point of the
    clearance raster in that radius's annulus whose disc is (a lattice misses the middle of
    a street the aim is off)."""

    def __init__(self, grid: OccupancyGrid, aim, radii, reach_m, taken, separation_m, lead: float,
                 need_m: float | None = None) -> None:
        rad, off, a, unit = _lattice(tuple(float(r) for r in radii), None if reach_m is None else float(reach_m))
        aim = np.asarray(aim, dtype=float)
        centres = aim[None, :] + off[:, None] * unit
        if need_m is not None:
            dist, x0, y0, res = _clearance_map(grid)
            ci = np.clip(np.round((centres[:, 0] - x0) / res).astype(int), 0, dist.shape[1] - 1)
            ri = np.clip(np.round((centres[:, 1] - y0) / res).astype(int), 0, dist.shape[0] - 1)
            roomy = dist[ri, ci] >= rad + need_m
            extra = []
            for r in radii:
                if roomy[rad == r].any():
                    continue                       # the lattice has circles that fit: enough
                lo = 0.0 if reach_m is None else max(0.0, r - reach_m)
                hi = r + (reach_m if reach_m is not None else 0.0)
                c0, c1 = int(math.floor((aim[0] - hi - x0) / res)), int(math.ceil((aim[0] + hi - x0) / res))
                r0, r1 = int(math.floor((aim[1] - hi - y0) / res)), int(math.ceil((aim[1] + hi - y0) / res))
                c0, r0 = max(c0, 0), max(r0, 0)
                c1, r1 = min(c1, dist.shape[1] - 1), min(r1, dist.shape[0] - 1)
                if c1 < c0 or r1 < r0:
                    continue
                rr, cc = np.mgrid[r0:r1 + 1, c0:c1 + 1]
                px, py = x0 + cc * res, y0 + rr * res
                sd = np.hypot(px - aim[0], py - aim[1])
                ok = (sd >= lo) & (sd <= hi) & (dist[rr, cc] >= r + need_m - res)
                extra.append((np.full(int(ok.sum()), r), sd[ok], np.arctan2(px[ok] - aim[0], py[ok] - aim[1]),
                              np.column_stack([px[ok], py[ok]])))
            if extra:
                rad = np.concatenate([rad] + [e[0] for e in extra])
                off = np.concatenate([off] + [e[1] for e in extra])
                a = np.concatenate([a] + [e[2] for e in extra])
                centres = np.vstack([centres] + [e[3] for e in extra])
        bearing = np.where(off > 0, np.abs(np.remainder(a - lead + math.pi, 2 * math.pi) - math.pi), 0.0)
        keep = np.ones(len(rad), dtype=bool)
        for tc, tr, _ in taken:
            # circles_separated, for every candidate at once
            gap = np.hypot(centres[:, 0] - tc[0], centres[:, 1] - tc[1])
            keep &= (gap >= rad + tr + separation_m) | ((gap < 1e-6) & (np.abs(rad - tr) >= separation_m))
        # Still to reach the aim: the circle passing nearest it; on station: nearest centred.
        order = np.lexsort((np.abs(off - rad) if reach_m is not None else off, np.round(bearing, 6), -rad))
        order = order[keep[order]]
        self.grid = grid
        self.centres = centres[order]
        self.radii = rad[order]
        geom = grid.geometry
        pts = _circle_points(self.centres, self.radii).reshape(-1, 2)
        self._uv = np.ascontiguousarray(geom.to_grid_units(pts))

    def __len__(self) -> int:
        return len(self.radii)

    def clear(self, clearance_m: float) -> np.ndarray:
        """(C,) bool: no sample within ``clearance_m`` of a blocked cell (or in one)."""
        g = self.grid
        return checks.rows_clear(g.cells_u8, self._uv, len(self), CIRCLE_POINTS, float(clearance_m) / g.geometry.cell_m)

    def hits(self, clearance_m: float) -> np.ndarray:
        """(C, CIRCLE_POINTS) bool: samples within ``clearance_m`` of a blocked cell (or in one)."""
        if not len(self):
            return np.zeros((0, CIRCLE_POINTS), dtype=bool)
        g = self.grid
        return k.points_hit(g.cells_u8, self._uv, float(clearance_m) / g.geometry.cell_m, -1, -1).reshape(
            len(self), CIRCLE_POINTS)


@functools.lru_cache(maxsize=32)
def _lattice(radii: tuple, reach_m: float | None):
    """``(radius, offset, bearing, unit (N, 2))`` of the polar lattice of candidate centres
    around an aim (:class:`_Circles`), relative to it: the same for every aim, so made once
    per radii and reach. Read-only arrays."""
    ang = 2 * math.pi * np.arange(STATION_DIRECTIONS) / STATION_DIRECTIONS
    r_l, s_l, a_l = [], [], []
    for r in radii:
        lo = 0.0 if reach_m is None else max(0.0, r - reach_m)
        hi = r + (reach_m if reach_m is not None else 0.0)
        n = int(math.floor((hi - lo) / OFFSET_STEP_M)) + 1
        for s_ in np.unique(np.round(np.linspace(lo, hi, max(n, 1)), 6)):
            a = ang[:1] if s_ == 0.0 else ang
            r_l.append(np.full(len(a), r))
            s_l.append(np.full(len(a), s_))
            a_l.append(a)
    rad, off, a = np.concatenate(r_l), np.concatenate(s_l), np.concatenate(a_l)
    unit = np.column_stack([np.sin(a), np.cos(a)])
    for arr in (rad, off, a, unit):
        arr.setflags(write=False)
    return rad, off, a, unit


def _circle_points(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, CIRCLE_POINTS, endpoint=False)
    return np.stack([centres[:, None, 0] + radii[:, None] * np.sin(a)[None, :],
                     centres[:, None, 1] + radii[:, None] * np.cos(a)[None, :]], axis=-1)


def _judge(grid: OccupancyGrid, track: FlownTrack, n_wp: int, aim, reach_m, margin_m):
    """``(hits, near, reached, note, t_reach)`` of a predicted loiter flight: samples inside
    blocked cells and within ``margin_m`` of them from the leg into waypoint ``n_wp - 2`` on
    (the part the loiter changes), and whether and when (s) it comes within ``reach_m`` of
    ``aim``."""
    geom = grid.geometry
    xy = np.ascontiguousarray(track.xy, dtype=float)
    ok_r = int(math.floor((xy[0, 1] - geom.ymin) / geom.cell_m))   # the start's own cell is exempt
    ok_c = int(math.floor((xy[0, 0] - geom.xmin) / geom.cell_m))
    n_inside, n_near, first_inside, gap, first_reach = checks.loiter_hits(
        grid.cells_u8, xy, track.active, n_wp - 2, float(geom.xmin), float(geom.ymin), float(geom.cell_m),
        float(margin_m), ok_r, ok_c, float(aim[0]), float(aim[1]), -1.0 if reach_m is None else float(reach_m))
    reached = reach_m is None or gap <= reach_m
    t_reach = 0.0 if reach_m is None else (float(first_reach) * track.dt_s if reached else math.inf)
    note = ""
    if n_inside:
        i = first_inside
        where = (f"blocked cell {tuple(int(v) for v in geom.world_to_cell(xy[i]))}"
                 if geom.contains(xy[i][None, :])[0] else "the outside of the area")
        note = f"its predicted entry and circle enter {where}"
    elif n_near:
        note = f"its predicted entry and circle come within {margin_m:.0f} m of a blocked cell"
    if not reached:
        note = (note + "; " if note else "") + f"its predicted track passes its target {gap:.0f} m off"
    return n_inside, n_near, reached, note, t_reach


def first_entry_s(grid: OccupancyGrid, track: FlownTrack) -> float | None:
    """Seconds of flight along ``track`` to its first sample inside a blocked cell (or out
    of the grid); None when it enters none. The start's own cell counts as free, as in
    :func:`plan_station`'s checks (an aircraft already over a cell is not "entering" it).

    Parameters
    ----------
    grid : OccupancyGrid
    track : FlownTrack
        A predicted flight from where the aircraft is (:func:`planner.flight_model.fly_l1`).
    """
    geom = grid.geometry
    xy = np.ascontiguousarray(track.xy, dtype=float)
    ok_r = int(math.floor((xy[0, 1] - geom.ymin) / geom.cell_m))
    ok_c = int(math.floor((xy[0, 0] - geom.xmin) / geom.cell_m))
    n_inside, _, first, _, _ = checks.loiter_hits(
        grid.cells_u8, xy, np.ascontiguousarray(track.active), 0, float(geom.xmin), float(geom.ymin),
        float(geom.cell_m), 0.0, ok_r, ok_c, 0.0, 0.0, -1.0)
    return float(first) * track.dt_s if n_inside else None


def plan_station(grid: OccupancyGrid, approaches, *, turn_radius_m: float, radius_m: float,
                 reach_m: float | None, taken=(), separation_m: float = 50.0,
                 margins_m=LOITER_MARGINS_M, directions=(1, -1)) -> LoiterPlan:
    """The loiter over a target for an aircraft that joins its circle from outside (ArduPlane).

    Two kinds of mission end are tried. *Over the aim*: the aim stays a waypoint (reached
    :data:`OVER_LEAD_S` of flight before it, so the aircraft flies over it) and the loiter
    follows, on a circle through the aim tangent to the last leg there (the aircraft is on
    it, heading along it, when the loiter starts), else on one beyond the aim, joined from
    outside. *Joined*: the loiter's centre replaces the aim, on a circle passing within
    ``reach_m`` of it, joined from outside. An aim straight ahead within
    :data:`KEEP_AIM_MARGIN_M` of the distance it would be reached at is not kept (joined
    only). Margins first (:data:`LOITER_MARGINS_M`), then
    the kinds in that order and the circles in their order of preference: the first whose
    predicted track is clear and reaches the aim no more than :data:`ON_TIME_S` after the
    mission alone would is kept; if every clear one is late, the soonest. At most
    :data:`MAX_TRIALS` flights are predicted.

    Parameters
    ----------
    grid : OccupancyGrid
    approaches : sequence of Approach
        The missions the loiter may end, in order of preference (e.g. straight into the
        loiter from where the aircraft is, then the planned path); each ends at the aim.
    turn_radius_m : float, keyword-only
        The aircraft's smallest circle (m), > 0: no radius below it is tried.
    radius_m : float, keyword-only
        Its preferred radius (m), >= ``turn_radius_m``: tried first, the only one in open space.
    reach_m : float or None, keyword-only
        The circle must pass within this distance (m) of the aim, and the predicted track
        come that close (the aircraft has yet to reach its target); None: the aim may be
        anywhere inside the circle (an aircraft already on station; only joined circles).
    taken : iterable of (centre (2,), radius_m, direction)
        Circles already given to other aircraft at this altitude: never closer than
        ``separation_m`` (:func:`circles_separated`).
    separation_m : float
    margins_m : sequence of float
        Distances (m) the predicted track keeps from blocked cells, tried in turn
        (:data:`LOITER_MARGINS_M`).
    directions : sequence of {1, -1}
        The directions tried (+1 clockwise), the one the aircraft is turning first.

    Returns
    -------
    LoiterPlan
        With ``waypoints`` (the approach's, its last point the centre), ``acceptance_m``
        (per waypoint, None when the approach gave none and the aim is not kept),
        ``approach`` (its index) and the predicted ``track``; ``clear`` when the track keeps
        one of the margins from the cells and reaches the aim, else ``track_note`` says why
        (the best found: apart from ``taken``, no entry, reaching the aim, then the soonest
        there and the fewest samples in cells).
    """
    approaches = list(approaches)
    if not approaches:
        raise ValueError("plan_station needs at least one approach")
    if not (turn_radius_m > 0 and radius_m >= turn_radius_m - 1e-9):
        raise ValueError("turn_radius_m must be > 0 and radius_m >= turn_radius_m")
    margins = [float(m) for m in margins_m]
    taken = [(np.asarray(c, dtype=float), float(r), int(d)) for c, r, d in taken]
    radii = sorted({round(float(radius_m), 6)} | {round(min(radius_m, turn_radius_m * f), 6)
                                                  for f in TURN_RADIUS_STEPS}, reverse=True)
    prepared = [_prepare(grid, ap, radii=radii, reach_m=reach_m, taken=taken, separation_m=separation_m,
                         need_m=min(margins) + ENTRY_SWING_M, directions=directions) for ap in approaches]
    trials = _Trials(grid, prepared, reach_m)
    # When the mission would reach the aim without the loiter: a loiter that gets there more
    # than ON_TIME_S later is kept only if none is on time.
    due = [_due_s(p, reach_m) for p in prepared]
    late, budget = [], MAX_TRIALS
    for mi, margin in enumerate(margins):
        for ai, p in enumerate(prepared):
            clear_here = 0
            for c, r, d, keep in _candidates(p, margin):
                if budget <= 0 or clear_here >= MAX_CLEAR:
                    break
                budget -= 1
                ok, t_reach, result = trials.fly(ai, c, r, d, margin, keep)
                if not ok:
                    continue
                if t_reach <= due[ai] + ON_TIME_S:
                    return _station_plan(grid, *result, separated=True)
                clear_here += 1
                late.append((math.floor(t_reach / ON_TIME_S), mi, len(late), result))
    if late:
        # Clear but later than the mission alone: the soonest (in ON_TIME_S steps), the wider
        # margin, the preferred.
        return _station_plan(grid, *min(late, key=lambda e: e[:3])[3], separated=True)
    if trials.best is None or not trials.best[0][0]:
        # No circle fits anywhere: the few over the fewest blocked cells, reported.
        for ai, p in enumerate(prepared):
            for cs, keep in ((p.over, True), (p.circles, False)):
                if cs is None:
                    continue
                frac = cs.hits(0.0).mean(axis=1)
                for j in np.argsort(frac, kind="stable")[:MAX_FALLBACK]:
                    d = int(cs.dirs[j]) if keep else p.dirs[0]
                    trials.fly(ai, cs.centres[j], cs.radii[j], d, margins[-1], keep)
    if trials.best is None:
        # Every circle is too close to another aircraft's: the centred one, reported as such.
        ai = len(prepared) - 1
        c, r, d = prepared[ai].wps[-1].copy(), float(radius_m), prepared[ai].dirs[0]
        trials.fly(ai, c, r, d, margins[-1], False)
        sep = all(circles_separated(c, r, d, tc, tr, td, separation_m) for tc, tr, td in taken)
        return _station_plan(grid, *trials.best[1], separated=sep)
    return _station_plan(grid, *trials.best[1], separated=True)


@dataclass(frozen=True, eq=False)
class _Prepared:
    """One approach of :func:`plan_station`, ready for its trials: its waypoints (W, 2) and
    acceptance distances (W,) or None, the directions to try (the aircraft's turn first),
    the bearing ``lead`` of its last leg, the candidate circles (joined, and over the aim:
    None on station), and the flight of its shared first legs (None when it has fewer
    than four waypoints)."""

    ap: Approach
    wps: np.ndarray
    acc: np.ndarray | None
    dirs: tuple
    lead: float
    circles: "_Circles"
    over: "_Circles | None"
    prefix: FlightPrefix | None


def _prepare(grid, ap: Approach, *, radii, reach_m, taken, separation_m, need_m, directions) -> _Prepared:
    wps = np.asarray(ap.waypoints, dtype=float).reshape(-1, 2)
    if len(wps) < 2:
        raise ValueError("an approach needs at least two waypoints")
    leg = wps[-1] - wps[-2]
    lead = math.atan2(leg[0], leg[1]) if np.hypot(*leg) > 1e-6 else float(ap.heading)
    acc = None if ap.acceptance_m is None else np.asarray(ap.acceptance_m, dtype=float).reshape(len(wps))
    # The way the aircraft turns now first: reversing a turn in a street swings wide.
    dirs = tuple(sorted({int(d) for d in directions}, key=lambda d: d != (-1 if ap.turn_rate < -0.02 else 1)))
    if not dirs or any(d not in (1, -1) for d in dirs):
        raise ValueError("directions must be +1 and/or -1")
    over = _over_circles(grid, wps[-1], lead, radii, dirs, taken, separation_m) if reach_m is not None else None
    circles = _Circles(grid, wps[-1], radii, reach_m, taken, separation_m, lead, need_m=need_m)
    # Every mission tried ends this approach differently after its last but one waypoint:
    # the flight up to there is predicted once.
    prefix = None if len(wps) < 4 else fly_prefix(
        wps, upto=len(wps) - 2, speed=ap.speed, bank_limit_deg=ap.bank_limit_deg, start_heading=ap.heading,
        acceptance_m=acc, model=ap.model, start_turn_rate=ap.turn_rate)
    return _Prepared(ap, wps, acc, dirs, lead, circles, over, prefix)


def _due_s(p: _Prepared, reach_m) -> float:
    """When (s) the approach's mission alone comes within ``reach_m`` of its aim (inf: never,
    or on station)."""
    if reach_m is None:
        return math.inf
    ap = p.ap
    plain = fly_l1(p.wps, speed=ap.speed, bank_limit_deg=ap.bank_limit_deg, start_heading=ap.heading,
                   acceptance_m=p.acc, model=ap.model, start_turn_rate=ap.turn_rate, goal_radius_m=reach_m,
                   prefix=p.prefix)
    gap = np.hypot(*(plain.xy - p.wps[-1]).T)
    return float(np.argmax(gap <= reach_m)) * plain.dt_s if (gap <= reach_m).any() else math.inf


def _candidates(p: _Prepared, margin: float) -> list:
    """``(centre, radius, direction, keep_aim)`` to try at ``margin``, in order: for each
    direction (the aircraft's turn first), over the aim and on along the circle tangent to
    the last leg there; then over the aim and onto a circle beyond it, off to the side,
    joined from outside (a street's turn into the loiter is then the path's, not the
    capture's); then joined."""
    swing = margin + ENTRY_SWING_M
    circles, over = p.circles, p.over
    fit = np.flatnonzero(circles.clear(swing))
    tangent = beyond = np.zeros(0, dtype=int)
    if over is not None and len(p.wps) == 2 and float(np.hypot(*(p.wps[1] - p.wps[0]))) <= (
            OVER_LEAD_S * p.ap.speed + KEEP_AIM_MARGIN_M):
        over = None                  # straight at an aim about to be passed: joined only
    if over is not None:
        tangent = np.flatnonzero(over.clear(swing))
        rel = circles.centres[fit] - p.wps[-1]
        side = np.abs(np.remainder(np.arctan2(rel[:, 0], rel[:, 1]) - p.lead + math.pi, 2 * math.pi) - math.pi)
        beyond = fit[(np.hypot(rel[:, 0], rel[:, 1]) >= circles.radii[fit] + BEYOND_M) & (side >= BEYOND_SIDE)]
    seq = []
    for d in p.dirs:
        seq += [(over.centres[j], over.radii[j], d, True) for j in tangent if over.dirs[j] == d][:PER_KIND]
        seq += [(circles.centres[j], circles.radii[j], d, True) for j in beyond[:PER_KIND]]
        seq += [(circles.centres[j], circles.radii[j], d, False) for j in fit[:2 * PER_KIND]]
    return seq


class _Trials:
    """The predicted flights of candidate loiters of :func:`plan_station`, judged, and the
    best so far (``best``: ``(key, result)``; apart from ``taken``, no entry, reaching the
    aim, no sample within the margin, the soonest there in 2 s steps, then the fewest
    samples in cells and near them)."""

    def __init__(self, grid: OccupancyGrid, prepared: list[_Prepared], reach_m) -> None:
        self.grid, self.prepared, self.reach_m = grid, prepared, reach_m
        self.best = None

    def fly(self, ai: int, c, r, d, margin: float, keep_aim: bool):
        """``(clear, t_reach (s), result)`` of the loiter ``(c, r, d)`` ending approach ``ai``:
        with the aim kept as a waypoint before it, or with its centre in the aim's place."""
        p = self.prepared[ai]
        ap, wps, acc = p.ap, p.wps, p.acc
        if keep_aim:
            mission = np.vstack([wps, c[None, :]])
            base = np.zeros(len(wps)) if acc is None else acc
            m_acc = np.concatenate([base[:-1], [float(max(1, round(OVER_LEAD_S * ap.speed))), 0.0]])
        else:
            mission, m_acc = np.vstack([wps[:-1], c[None, :]]), acc
        track = fly_l1(mission, speed=ap.speed, bank_limit_deg=ap.bank_limit_deg, start_heading=ap.heading,
                       acceptance_m=m_acc, model=ap.model, start_turn_rate=ap.turn_rate, loiter_radius_m=float(r),
                       loiter_direction=int(d), loiter_time_s=ENTRY_S + CHECK_LAPS * 2 * math.pi * r / ap.speed,
                       prefix=p.prefix)
        hits, near, reached, note, t_reach = _judge(self.grid, track, len(mission) - int(keep_aim), wps[-1],
                                                    self.reach_m, margin)
        result = (c.copy(), float(r), int(d), mission, m_acc, ai, track, note, float(margin))
        # Where every circle enters cells, the soonest over the aim (in 2 s steps), then the fewest.
        key = (hits == 0, reached, near == 0, -math.floor(t_reach / 2.0) if reached else 0, -hits, -near)
        if self.best is None or key > self.best[0]:
            self.best = (key, result)
        return (not note), t_reach, result


def _over_circles(grid, aim, lead, radii, dirs, taken, separation_m) -> "_Circles":
    """Circles through ``aim`` tangent to the bearing ``lead`` there (centre a radius to the
    right for clockwise, to the left for counter-clockwise), and tilted by a sixteenth of a
    turn either way, in order of preference (larger radius, the aircraft's turn first)."""
    out = _Circles.__new__(_Circles)
    rows = []
    for r in radii:
        for pref, d in enumerate(dirs):
            for tilt in (0.0, math.pi / 8, -math.pi / 8):
                a = lead + d * (0.5 * math.pi + tilt)
                c = np.asarray(aim, dtype=float) + r * np.array([math.sin(a), math.cos(a)])
                if all(circles_separated(c, r, d, tc, tr, td, separation_m) for tc, tr, td in taken):
                    rows.append((-r, abs(tilt) > 0, pref, c, r, d))
    rows.sort(key=lambda e: e[:3])
    out.grid = grid
    out.centres = np.array([e[3] for e in rows]).reshape(-1, 2)
    out.radii = np.array([e[4] for e in rows], dtype=float)
    out.dirs = np.array([e[5] for e in rows], dtype=int)
    out._uv = np.ascontiguousarray(grid.geometry.to_grid_units(_circle_points(out.centres, out.radii).reshape(-1, 2)))
    return out


def _station_plan(grid, c, r, d, mission, acc, ai, track, note, margin, *, separated: bool) -> LoiterPlan:
    return LoiterPlan(c, r, d, _blocked_fraction(grid, c, r), separated, mission, acc, ai, track, note,
                      clearance_m=0.0 if note else margin)
