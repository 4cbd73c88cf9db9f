"""The geofence: zones from the FENCE mission list, and ArduPlane's breach checks.

A vehicle's FENCE list (``mission_type`` 1) holds polygons, one item per vertex
(``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION`` 5001 / ``..._EXCLUSION`` 5002, ``param1`` =
the polygon's vertex count on every vertex), circles (``MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION``
5003 / ``..._EXCLUSION`` 5004, ``param1`` = radius in metres) and a return point (5000,
stored, not used). :func:`parse_fence_items` turns a list into :class:`FenceZones` in the
world's ENU metres once, when the list changes; :meth:`FenceZones.breached` is then one
array computation for any number of aircraft positions.

Rules (ArduPilot's ``AC_PolyFence_loader::breached``, with its default ``FENCE_OPTIONS``):
an aircraft is outside the fence when it is outside **any** inclusion zone (with several,
it must be inside all of them: their intersection) or inside any exclusion zone. Zones are
closed: a point on an edge or a vertex (within :data:`ON_EDGE_TOL_M`) is inside the zone,
so it is *not* breached for an inclusion zone and breached for an exclusion one.

:class:`FenceState` keeps, per aircraft, the breach record the autopilot reports in
``FENCE_STATUS``: which fence types are breached now (``FENCE_TYPE`` bits), how many
breaches since boot and when the last one began. No MAVLink here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "BREACH_BOUNDARY",
    "BREACH_MAXALT",
    "BREACH_NONE",
    "CMD_CIRCLE_EXCLUSION",
    "CMD_CIRCLE_INCLUSION",
    "CMD_POLYGON_EXCLUSION",
    "CMD_POLYGON_INCLUSION",
    "CMD_RETURN_POINT",
    "EMPTY_ZONES",
    "FenceError",
    "FenceState",
    "FenceZones",
    "ON_EDGE_TOL_M",
    "TYPE_ALT_MAX",
    "TYPE_CIRCLE",
    "TYPE_POLYGON",
    "breach_text",
    "parse_fence_items",
    "points_in_polygon",
]

#: ``FENCE_TYPE`` bits (ArduPilot's ``AC_FENCE_TYPE_*``).
TYPE_ALT_MAX, TYPE_CIRCLE, TYPE_POLYGON = 1, 2, 4
#: ``FENCE_STATUS.breach_type`` values (MAVLink's ``FENCE_BREACH``).
BREACH_NONE, BREACH_MAXALT, BREACH_BOUNDARY = 0, 2, 3
#: FENCE item commands (MAVLink ``MAV_CMD_NAV_FENCE_*``).
CMD_RETURN_POINT, CMD_POLYGON_INCLUSION, CMD_POLYGON_EXCLUSION = 5000, 5001, 5002
CMD_CIRCLE_INCLUSION, CMD_CIRCLE_EXCLUSION = 5003, 5004
#: A point this close to a polygon's edge (m) is on it, hence inside the zone.
ON_EDGE_TOL_M = 1e-6
#: Names of the fence types in a breach message, in ``FENCE_TYPE`` bit order.
_TYPE_NAMES = ((TYPE_ALT_MAX, "max altitude"), (TYPE_CIRCLE, "circle"), (TYPE_POLYGON, "polygon"))


class FenceError(ValueError):
    """A FENCE list that does not describe zones (names the item ``seq`` at fault)."""

    def __init__(self, seq: int, message: str) -> None:
        super().__init__(f"fence item {seq}: {message}")
        self.seq = seq


class _Polygons:
    """A set of polygons prepared for testing many points at once: each polygon's edges as
    arrays and its bounding box, so only the points inside a polygon's box are tested
    against its edges (even-odd crossings, plus the on-edge check)."""

    def __init__(self, polygons: Sequence[np.ndarray]) -> None:
        self.n = len(polygons)
        self.edges = []
        for p in polygons:
            a, b = p, np.roll(p, -1, axis=0)      # the polygon closes: last vertex -> first
            d = b - a
            len2 = (d * d).sum(axis=1)
            # Reciprocals with 0 where undefined: a horizontal edge never straddles a ray, a
            # zero-length one is its own closest point (no division at run time).
            inv_dy = np.divide(1.0, d[:, 1], out=np.zeros(len(p)), where=d[:, 1] != 0)
            inv_len2 = np.divide(1.0, len2, out=np.zeros(len(p)), where=len2 > 0)
            self.edges.append((a[:, 0], a[:, 1], b[:, 1], d[:, 0], d[:, 1], inv_dy, inv_len2))
        lo = np.array([p.min(axis=0) for p in polygons]).reshape(-1, 2) - ON_EDGE_TOL_M
        hi = np.array([p.max(axis=0) for p in polygons]).reshape(-1, 2) + ON_EDGE_TOL_M
        self.lo, self.hi = lo, hi

    def inside(self, xy: np.ndarray) -> np.ndarray:
        """(P, n) bool: point p inside (or on the boundary of) polygon k."""
        out = np.zeros((xy.shape[0], self.n), dtype=bool)
        if self.n == 0 or xy.shape[0] == 0:
            return out
        px, py = xy[:, 0:1], xy[:, 1:2]
        inbox = (px >= self.lo[:, 0]) & (px <= self.hi[:, 0]) & (py >= self.lo[:, 1]) & (py <= self.hi[:, 1])
        for k in np.flatnonzero(inbox.any(axis=0)):
            rows = np.flatnonzero(inbox[:, k])
            out[rows, k] = self._inside_one(k, xy[rows, 0:1], xy[rows, 1:2])
        return out

    def _inside_one(self, k: int, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        ax, ay, by, dx, dy, inv_dy, inv_len2 = self.edges[k]
        # Crossings of a ray towards +x: an edge straddling the point's y (half-open, so a
        # vertex on the ray is counted once) whose x there is to the right of the point.
        straddle = (ay > py) != (by > py)
        cross = straddle & (px < ax + (py - ay) * dx * inv_dy)
        odd = (cross.sum(axis=1) & 1) == 1
        # On an edge: the distance to the segment is within the tolerance (the crossing
        # test alone would put the left and bottom edges inside and the others outside).
        u = np.minimum(np.maximum(((px - ax) * dx + (py - ay) * dy) * inv_len2, 0.0), 1.0)
        ex, ey = ax + u * dx - px, ay + u * dy - py
        on = (ex * ex + ey * ey <= ON_EDGE_TOL_M * ON_EDGE_TOL_M).any(axis=1)
        return odd | on


def _circles_inside(xy: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """(P, C) bool: point p inside (or on) circle c; ``circles`` is (C, 3) ``x, y, r``."""
    d = np.hypot(xy[:, 0:1] - circles[None, :, 0], xy[:, 1:2] - circles[None, :, 1])
    return d <= circles[None, :, 2]


def points_in_polygon(points, polygon) -> np.ndarray:
    """Whether each point is inside a closed polygon (boundary included, within
    :data:`ON_EDGE_TOL_M`).

    Parameters
    ----------
    points : array_like of shape (P, 2) or (2,)
        ENU positions (m).
    polygon : array_like of shape (K, 2)
        Vertices in order (either direction), K >= 3, not repeating the first at the end
        (a repeat is harmless); concave polygons are fine, self-intersecting ones follow
        the even-odd rule.

    Returns
    -------
    ndarray of bool, shape (P,)
    """
    xy = np.atleast_2d(np.asarray(points, dtype=float))
    poly = _check_polygon(polygon, "polygon")
    return _Polygons([poly]).inside(xy)[:, 0]


def _check_polygon(vertices, what: str) -> np.ndarray:
    p = np.array(vertices, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise ValueError(f"{what} needs at least 3 vertices of (x, y)")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} vertices must be finite")
    p.setflags(write=False)
    return p


def _check_circles(circles, what: str) -> np.ndarray:
    c = np.array(circles, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(c)) or np.any(c[:, 2] <= 0):
        raise ValueError(f"{what} need finite centres and radii > 0")
    c.setflags(write=False)
    return c


@dataclass(frozen=True, eq=False)
class FenceZones:
    """A vehicle's fence zones in ENU metres (what its FENCE list describes).

    Parameters
    ----------
    inclusion, exclusion : tuple of array_like (K, 2)
        Polygons (vertices in order, K >= 3, finite).
    inclusion_circles, exclusion_circles : array_like (C, 3)
        Circles ``x, y, radius`` (m), radius > 0.

    Notes
    -----
    Frozen; compared by identity (the world groups aircraft that share one object, so one
    array computation checks them all). :attr:`key` is the content, for interning.
    """

    inclusion: tuple = ()
    exclusion: tuple = ()
    inclusion_circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    exclusion_circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    _polys: _Polygons = field(init=False, repr=False)

    def __post_init__(self) -> None:
        inc = tuple(_check_polygon(p, "an inclusion polygon") for p in self.inclusion)
        exc = tuple(_check_polygon(p, "an exclusion polygon") for p in self.exclusion)
        object.__setattr__(self, "inclusion", inc)
        object.__setattr__(self, "exclusion", exc)
        object.__setattr__(self, "inclusion_circles", _check_circles(self.inclusion_circles, "inclusion circles"))
        object.__setattr__(self, "exclusion_circles", _check_circles(self.exclusion_circles, "exclusion circles"))
        # Inclusion polygons first, then exclusion ones: one bounding-box pass for both.
        object.__setattr__(self, "_polys", _Polygons(inc + exc))

    @property
    def empty(self) -> bool:
        """No zone at all (the fence's polygon type can never be breached)."""
        return not (self.inclusion or self.exclusion or len(self.inclusion_circles) or len(self.exclusion_circles))

    @property
    def key(self) -> tuple:
        """The zones' content, hashable (equal fences have equal keys)."""
        return (tuple(p.tobytes() for p in self.inclusion), tuple(p.tobytes() for p in self.exclusion),
                self.inclusion_circles.tobytes(), self.exclusion_circles.tobytes())

    def breached(self, xy) -> np.ndarray:
        """Whether each position is outside the fence (module docstring's rules).

        Parameters
        ----------
        xy : array_like of shape (P, 2)
            ENU positions (m).

        Returns
        -------
        ndarray of bool, shape (P,)
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        out = np.zeros(xy.shape[0], dtype=bool)
        n_in = len(self.inclusion)
        if self._polys.n:
            inside = self._polys.inside(xy)
            if n_in:
                out |= ~inside[:, :n_in].all(axis=1)
            if self._polys.n > n_in:
                out |= inside[:, n_in:].any(axis=1)
        if len(self.inclusion_circles):
            out |= ~_circles_inside(xy, self.inclusion_circles).all(axis=1)
        if len(self.exclusion_circles):
            out |= _circles_inside(xy, self.exclusion_circles).any(axis=1)
        return out


#: No zones (a vehicle without a FENCE list).
EMPTY_ZONES = FenceZones()


def parse_fence_items(items: Sequence, to_xy: Callable[[np.ndarray], np.ndarray]) -> FenceZones:
    """A FENCE list as zones.

    Parameters
    ----------
    items : sequence
        The list in order; each item has ``seq``, ``command``, ``param1`` and ``lat``,
        ``lon`` (degrees), as :class:`vehicle_sim.mav.mission_server.StoredItem`.
    to_xy : callable
        ``(K, 2)`` latitude, longitude (deg) -> ``(K, 2)`` ENU (m): the vehicle's frame
        (:meth:`planner.geodesy.LocalFrame.latlon_to_xy`, as for mission items).

    Returns
    -------
    FenceZones

    Raises
    ------
    FenceError
        A polygon whose vertices do not agree on the vertex count (``param1``), or with
        fewer than 3 vertices, or cut short by the end of the list or another item; a
        circle whose radius is not > 0; a command that is not a fence item.
    """
    incl, excl, cin, cex = [], [], [], []
    k, n = 0, len(items)
    while k < n:
        it = items[k]
        cmd, p1 = int(it.command), float(it.param1)
        if cmd in (CMD_POLYGON_INCLUSION, CMD_POLYGON_EXCLUSION):
            if not (math.isfinite(p1) and p1 == int(p1) and p1 >= 3):
                raise FenceError(it.seq, f"polygon vertex count (param1) must be a whole number >= 3, got {p1:g}")
            count = int(p1)
            group = items[k:k + count]
            if len(group) < count or any(int(g.command) != cmd or float(g.param1) != p1 for g in group):
                raise FenceError(it.seq, f"polygon of {count} vertices is not {count} items of the same kind")
            xy = to_xy(np.array([[g.lat, g.lon] for g in group], dtype=float))
            (incl if cmd == CMD_POLYGON_INCLUSION else excl).append(xy)
            k += count
        elif cmd in (CMD_CIRCLE_INCLUSION, CMD_CIRCLE_EXCLUSION):
            if not (math.isfinite(p1) and p1 > 0):
                raise FenceError(it.seq, f"circle radius (param1) must be > 0, got {p1:g}")
            x, y = to_xy(np.array([it.lat, it.lon], dtype=float))
            (cin if cmd == CMD_CIRCLE_INCLUSION else cex).append((float(x), float(y), p1))
            k += 1
        elif cmd == CMD_RETURN_POINT:
            k += 1  # stored and reported; RTL flies home
        else:
            raise FenceError(it.seq, f"command {cmd} is not a fence item")
    return FenceZones(inclusion=tuple(incl), exclusion=tuple(excl),
                      inclusion_circles=np.array(cin, dtype=float).reshape(-1, 3),
                      exclusion_circles=np.array(cex, dtype=float).reshape(-1, 3))


def breach_text(types: int) -> str:
    """The STATUSTEXT of a new breach of ``types`` (``FENCE_TYPE`` bits), e.g.
    ``"Fence breached: polygon"``, ``"Fence breached: max altitude, polygon"``."""
    return "Fence breached: " + ", ".join(name for bit, name in _TYPE_NAMES if types & bit)


class FenceState:
    """The breach record of N aircraft's autopilots (what ``FENCE_STATUS`` reports).

    Parameters
    ----------
    n : int
        Number of aircraft.

    Attributes
    ----------
    zones : list of FenceZones
        Each aircraft's zones (:data:`EMPTY_ZONES` without a FENCE list).
    breaches : ndarray of uint8, shape (N,)
        ``FENCE_TYPE`` bits breached at the last check.
    count : ndarray of int64, shape (N,)
        Breaches since boot (one per fence type newly breached, as ArduPilot counts).
    breach_t : ndarray of float, shape (N,)
        Simulated time (s) the last breach began (NaN: none since boot); a breach of a
        second type while the first lasts does not move it (ArduPilot's breach time).
    """

    def __init__(self, n: int) -> None:
        self.zones: list[FenceZones] = [EMPTY_ZONES] * n
        # Each aircraft's zones as an index into the distinct ones (-1: none), so a check
        # groups the aircraft that share a fence without looking at each.
        self._zone_id = np.full(n, -1, dtype=np.int64)
        self._distinct: list[FenceZones] = []
        self._index: dict[int, int] = {}
        self.breaches = np.zeros(n, dtype=np.uint8)
        self.count = np.zeros(n, dtype=np.int64)
        self.breach_t = np.full(n, np.nan)

    def breach_type(self, i: int) -> int:
        """``FENCE_STATUS.breach_type`` of aircraft ``i`` now (ArduPilot's translation: the
        boundary wins over the altitude; :data:`BREACH_NONE` when clear)."""
        b = int(self.breaches[i])
        if b & (TYPE_CIRCLE | TYPE_POLYGON):
            return BREACH_BOUNDARY
        return BREACH_MAXALT if b & TYPE_ALT_MAX else BREACH_NONE

    def set_zones(self, i: int, zones: FenceZones) -> None:
        """Aircraft ``i``'s zones (:data:`EMPTY_ZONES`: none)."""
        self.zones[i] = zones
        if zones.empty:
            self._zone_id[i] = -1
            return
        if id(zones) not in self._index:
            self._index[id(zones)] = len(self._distinct)
            self._distinct.append(zones)        # kept: the id stays valid
        self._zone_id[i] = self._index[id(zones)]

    def clear(self, i: int) -> None:
        """The fence was disabled: nothing is breached (the count and time stay)."""
        self.breaches[i] = 0

    def restart(self, i: int) -> None:
        """A fresh autopilot: no breach, count 0."""
        self.breaches[i] = 0
        self.count[i] = 0
        self.breach_t[i] = np.nan

    def check(self, t: float, idx: np.ndarray, xy: np.ndarray, alt: np.ndarray, home_xy: np.ndarray,
              fence_type: np.ndarray, alt_max: np.ndarray, radius: np.ndarray) -> list[tuple[int, int]]:
        """Check aircraft ``idx`` (whose fence is on) and record what changed.

        Parameters
        ----------
        t : float
            Simulated time (s).
        idx : ndarray of int
            Aircraft to check.
        xy, alt, home_xy, fence_type, alt_max, radius : ndarray
            For every aircraft (N, ...): position (m), altitude above home (m), home (m),
            ``FENCE_TYPE``, ``FENCE_ALT_MAX`` (m) and ``FENCE_RADIUS`` (m).

        Returns
        -------
        list of (int, int)
            ``(aircraft, new FENCE_TYPE bits)`` for each aircraft with a new breach.
        """
        if not len(idx):
            return []
        types = fence_type[idx].astype(np.int64)
        now = np.zeros(len(idx), dtype=np.uint8)
        kinds = int(np.bitwise_or.reduce(types))   # the types any of them checks
        if kinds & TYPE_ALT_MAX:
            now[((types & TYPE_ALT_MAX) != 0) & (alt[idx] > alt_max[idx])] |= TYPE_ALT_MAX
        if kinds & TYPE_CIRCLE:
            d_home = np.hypot(*(xy[idx] - home_xy[idx]).T)
            now[((types & TYPE_CIRCLE) != 0) & (d_home > radius[idx])] |= TYPE_CIRCLE
        if kinds & TYPE_POLYGON:
            zid = self._zone_id[idx]
            ks = np.flatnonzero(((types & TYPE_POLYGON) != 0) & (zid >= 0))
            # One array computation per distinct fence (a swarm often shares one).
            for g in (np.unique(zid[ks]) if len(ks) else ()):
                m = ks[zid[ks] == g]
                now[m[self._distinct[int(g)].breached(xy[idx[m]])]] |= TYPE_POLYGON
        before = self.breaches[idx]
        new = now & ~before
        events = []
        for k in np.flatnonzero(new):
            i = int(idx[k])
            if before[k] == 0:
                self.breach_t[i] = t
            self.count[i] += bin(int(new[k])).count("1")
            events.append((i, int(new[k])))
        self.breaches[idx] = now
        return events
