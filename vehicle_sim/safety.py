"""Safety truth the simulator records: closest approach, arrival, obstacle entries, separation.

Per (agent, target) pair the minimum distance and the first time the agent came within
``arrival_radius_m`` of the live target. Per agent every entry into a blocked cell of the
occupancy grid the GCS plans on (:func:`planner.grid.build_occupancy`): when, where, for
how long, how deep, and whether it was made *on station* (within ``station_radius_m`` of a
live target, where an aircraft circling a target that sits on an obstacle must cross it) or
*in transit* (every other entry: the ones a flyable plan must avoid). Between agents, the
minimum 3D distance and the time any two live agents spent closer than the separation
minimum. A pop-up obstacle (:meth:`SafetyMonitor.pop_up`) adds its cells from the time it
appears; an aircraft it appears on is not moved and its being inside is no entry: it is
listed apart (``popup_inside``: agent, time, cell, obstacle, how long and how deep), and
its next entry into a blocked cell after it has left counts as usual. Per agent the
autopilot's own decisions (:mod:`vehicle_sim.autopilot`): each
fence breach, battery failsafe and pilot mode switch, with the number of fence breaches and
the time of the first. Per landing on a NAV_LAND item (:mod:`vehicle_sim.landing`): when and
where it touched down, how far from its land point, whether inside a blocked cell, where it
stopped and when it disarmed.

An agent's *assigned* target is not known to the simulator; ``World.safety_summary``
reports, per agent, the target closest to the last point of its route (what the GCS sent
it to) next to the full matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from planner.grid import OccupancyGrid

__all__ = ["ObstacleEntry", "SafetyMonitor"]


@dataclass(frozen=True)
class ObstacleEntry:
    """Agent ``agent`` entered blocked cell ``(row, col)`` at time ``t`` (s).

    Attributes
    ----------
    on_station : bool
        A live target was within the monitor's ``station_radius_m`` at the entry.
    duration_s : float
        Time until the agent was over free space again (s); for an entry still open at the
        end, the time until the last step.
    depth_m : float
        How deep into the obstacle the agent went: the largest distance, over the cells it
        crossed in this entry, from a blocked cell's centre to the nearest free cell's
        centre, less half a cell (m; half a cell for an obstacle one cell wide).
    ended : bool
        False if the agent was still inside when the record was taken.
    """

    agent: int
    t: float
    row: int
    col: int
    on_station: bool = False
    duration_s: float = 0.0
    depth_m: float = 0.0
    ended: bool = True


class SafetyMonitor:
    """Accumulates the safety truth step by step.

    Parameters
    ----------
    grid : OccupancyGrid
    n_agents, n_targets : int
    arrival_radius_m : float
        Arrival means coming this close to a live target (m).
    start_xy : ndarray of shape (N, 2)
        Agent launch points; their cells are free by construction.
    agent_alt : ndarray of shape (N,), optional
        Altitudes (m) for the 3D separation until :meth:`update` gives others (default:
        all equal, so 2D).
    min_separation_m : float
        The separation minimum (m, 3D).
    station_radius_m : float
        Entries within this distance of a live target are on station (m).
    separation_period_s : float
        Separation is sampled at this period of simulated time (s); the time below the
        minimum is counted in these steps.
    """

    def __init__(self, grid: OccupancyGrid, n_agents: int, n_targets: int, *, arrival_radius_m: float,
                 start_xy: np.ndarray, agent_alt: np.ndarray | None = None, min_separation_m: float = 50.0,
                 station_radius_m: float = 150.0, separation_period_s: float = 0.1) -> None:
        if not (min_separation_m > 0 and station_radius_m >= 0 and separation_period_s > 0):
            raise ValueError("min_separation_m and separation_period_s must be > 0, station_radius_m >= 0")
        self.grid = grid
        self.arrival_radius_m = float(arrival_radius_m)
        self.min_separation_m = float(min_separation_m)
        self.station_radius_m = float(station_radius_m)
        self.separation_period_s = float(separation_period_s)
        self.min_dist = np.full((n_agents, n_targets), np.inf)
        self.t_min_dist = np.full((n_agents, n_targets), np.nan)
        self.t_arrival = np.full((n_agents, n_targets), np.nan)
        self._alt = np.zeros(n_agents) if agent_alt is None else np.asarray(agent_alt, dtype=float).reshape(n_agents)
        self._depth = _depths(grid)
        self._records: list[dict] = []
        self._open: dict[int, dict] = {}
        # Aircraft a pop-up obstacle appeared on: their stay inside, apart from the entries.
        self._popup: list[dict] = []
        self._popup_open: dict[int, dict] = {}
        self._in_blocked = grid.is_blocked(grid.geometry.world_to_cell(start_xy)).copy()
        self._t = 0.0
        self._next_sep = 0.0
        self.min_sep_m = np.inf
        self.t_min_sep = None
        self.min_sep_pair: tuple[int, int] | None = None
        self.time_below_sep_s = 0.0
        self.fence_breaches = np.zeros(n_agents, dtype=np.int64)
        self.t_first_breach = np.full(n_agents, np.nan)
        self._autopilot: list[dict] = []
        #: Touchdowns on NAV_LAND items, in order (:meth:`touchdown`).
        self.landings: list[dict] = []

    # -- per step ---------------------------------------------------------------------
    def update(self, t: float, agent_xy: np.ndarray, agent_alive: np.ndarray, target_xy: np.ndarray,
               target_alive: np.ndarray, *, agent_alt: np.ndarray | None = None,
               flying: np.ndarray | None = None) -> None:
        """Record one step at simulated time ``t``; positions are (N, 2) and (M, 2) ENU m,
        altitudes (N,) m (default: those given at construction). ``flying`` (N,) bool: the
        agents that have left the ground (default: all); separation is kept between live
        flying agents only (aircraft parked or rolling on the ground are not traffic)."""
        self._t = float(t)
        if agent_alt is not None:
            self._alt = np.asarray(agent_alt, dtype=float)
        near_target = self._approach(t, agent_xy, agent_alive, target_xy, target_alive)
        self._obstacles(t, agent_xy, agent_alive, near_target)
        if t + 1e-9 >= self._next_sep:
            self._next_sep = t + self.separation_period_s
            self._separation(t, agent_xy, agent_alive if flying is None else agent_alive & flying)

    def _approach(self, t, agent_xy, agent_alive, target_xy, target_alive) -> np.ndarray:
        """Update the pair matrices; returns each agent's distance to its nearest live target."""
        n = agent_xy.shape[0]
        if not target_xy.shape[0]:
            return np.full(n, np.inf)
        dx = agent_xy[:, None, 0] - target_xy[None, :, 0]
        dy = agent_xy[:, None, 1] - target_xy[None, :, 1]
        d = np.sqrt(dx * dx + dy * dy)
        live = agent_alive[:, None] & target_alive[None, :]
        closer = (d < self.min_dist) & live
        if closer.any():
            self.min_dist[closer] = d[closer]
            self.t_min_dist[closer] = t
            arrived = closer & (d <= self.arrival_radius_m) & np.isnan(self.t_arrival)
            if arrived.any():
                self.t_arrival[arrived] = t
        return np.where(live, d, np.inf).min(axis=1)

    def _obstacles(self, t, agent_xy, agent_alive, near_target) -> None:
        # Cell lookup inline (this runs at 100 Hz for every agent): same cells as
        # GridGeometry.world_to_cell, points outside the grid never count as entries.
        g = self.grid.geometry
        col = np.floor((agent_xy[:, 0] - g.xmin) / g.cell_m).astype(np.int64)
        row = np.floor((agent_xy[:, 1] - g.ymin) / g.cell_m).astype(np.int64)
        inside = (col >= 0) & (col < g.n_cols) & (row >= 0) & (row < g.n_rows)
        if not inside.all():
            col = np.where(inside, col, 0)
            row = np.where(inside, row, 0)
        blocked = self.grid.blocked[row, col] & inside & agent_alive
        changed = blocked != self._in_blocked
        for i in np.flatnonzero(blocked & ~self._in_blocked):
            rec = {"agent": int(i), "t": float(t), "row": int(row[i]), "col": int(col[i]),
                   "on_station": bool(near_target[i] <= self.station_radius_m), "t_end": None,
                   "depth_m": float(self._depth[row[i], col[i]])}
            self._records.append(rec)
            self._open[int(i)] = rec
        for i in np.flatnonzero(blocked & self._in_blocked):
            rec = self._open.get(int(i)) or self._popup_open.get(int(i))
            if rec is not None:
                rec["depth_m"] = max(rec["depth_m"], float(self._depth[row[i], col[i]]))
        for i in np.flatnonzero(changed & ~blocked):
            for rec in (self._open.pop(int(i), None), self._popup_open.pop(int(i), None)):
                if rec is not None:
                    rec["t_end"] = float(t)
        self._in_blocked = blocked

    def pop_up(self, t: float, grid: OccupancyGrid, name: str, agent_xy: np.ndarray, agent_alive: np.ndarray) -> None:
        """A pop-up obstacle ``name`` appeared at ``t``: ``grid`` (the same geometry, more
        cells blocked) is checked from now on. Each live aircraft whose cell (``agent_xy``,
        (N, 2) ENU m, where it is now) was free and is blocked now is recorded in
        ``popup_inside``, and its stay there is not an entry."""
        g = grid.geometry
        old = self.grid.blocked
        self.grid = grid
        self._depth = _depths(grid)
        col = np.floor((agent_xy[:, 0] - g.xmin) / g.cell_m).astype(np.int64)
        row = np.floor((agent_xy[:, 1] - g.ymin) / g.cell_m).astype(np.int64)
        inside = (col >= 0) & (col < g.n_cols) & (row >= 0) & (row < g.n_rows)
        col, row = np.where(inside, col, 0), np.where(inside, row, 0)
        caught = grid.blocked[row, col] & ~old[row, col] & inside & agent_alive & ~self._in_blocked
        for i in np.flatnonzero(caught):
            rec = {"agent": int(i), "t": float(t), "row": int(row[i]), "col": int(col[i]), "obstacle": str(name),
                   "t_end": None, "depth_m": float(self._depth[row[i], col[i]])}
            self._popup.append(rec)
            self._popup_open[int(i)] = rec
            self._in_blocked[i] = True

    def _separation(self, t, agent_xy, agent_alive) -> None:
        live = np.flatnonzero(agent_alive)
        if len(live) < 2:
            return
        p = np.column_stack([agent_xy[live], self._alt[live]])
        if len(live) <= 256:
            d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=2))
            np.fill_diagonal(d, np.inf)
            k = int(np.argmin(d))
            a, b = divmod(k, len(live))
            dmin = float(d[a, b])
        else:   # a large swarm: nearest neighbours by a k-d tree, not N^2 distances
            from scipy.spatial import cKDTree

            dist, idx = cKDTree(p).query(p, k=2)
            a = int(np.argmin(dist[:, 1]))
            b, dmin = int(idx[a, 1]), float(dist[a, 1])
        if dmin < self.min_sep_m:
            self.min_sep_m, self.t_min_sep = dmin, float(t)
            self.min_sep_pair = tuple(sorted((int(live[a]), int(live[b]))))
        if dmin < self.min_separation_m:
            self.time_below_sep_s += self.separation_period_s

    def autopilot_records(self) -> list[dict]:
        """Every autopilot decision so far (fence breach, battery failsafe, pilot mode switch),
        oldest first: ``agent, t, kind, mode, text`` (do not modify)."""
        return self._autopilot

    def autopilot_event(self, record: dict, *, breaches: int = 0) -> None:
        """Record one autopilot decision (``record``: ``agent, t, kind, mode, text``), which
        was ``breaches`` new fence breaches (one per fence type)."""
        self._autopilot.append(dict(record))
        if breaches:
            i = int(record["agent"])
            self.fence_breaches[i] += breaches
            if np.isnan(self.t_first_breach[i]):
                self.t_first_breach[i] = float(record["t"])

    def touchdown(self, agent: int, t: float, xy, land_xy, *, seq: int) -> None:
        """Aircraft ``agent`` touched down at ``xy`` (ENU m) at ``t`` (s), landing on NAV_LAND
        item ``seq`` at ``land_xy`` (ENU m): recorded with its distance from the land point and
        whether the cell it touched down in is blocked (the grid now, pop-ups included)."""
        geom = self.grid.geometry
        p = np.asarray(xy, dtype=float).reshape(1, 2)
        rc = geom.world_to_cell(p)[0]   # clipped into the grid: outside it, the edge cell
        blocked = bool(self.grid.is_blocked(rc))
        land = np.asarray(land_xy, dtype=float)
        self.landings.append({
            "agent": int(agent), "seq": int(seq), "t_touchdown_s": round(float(t), 3),
            "x": round(float(p[0, 0]), 3), "y": round(float(p[0, 1]), 3),
            "land_x": round(float(land[0]), 3), "land_y": round(float(land[1]), 3),
            "error_m": round(float(np.hypot(*(p[0] - land))), 3),
            "cell": [int(rc[0]), int(rc[1])], "blocked": blocked,
            "t_stopped_s": None, "stop_x": None, "stop_y": None, "t_disarmed_s": None,
        })

    def _landing_of(self, agent: int) -> dict | None:
        return next((r for r in reversed(self.landings) if r["agent"] == agent), None)

    def landing_stopped(self, agent: int, t: float, xy) -> None:
        """The roll-out of ``agent``'s last touchdown ended at ``xy`` (ENU m) at ``t`` (s)."""
        r = self._landing_of(agent)
        if r is not None:
            r.update(t_stopped_s=round(float(t), 3), stop_x=round(float(xy[0]), 3), stop_y=round(float(xy[1]), 3))

    def landing_disarmed(self, agent: int, t: float) -> None:
        """``agent`` disarmed at ``t`` (s) after its last touchdown (``LAND_DISARMDELAY``)."""
        r = self._landing_of(agent)
        if r is not None:
            r["t_disarmed_s"] = round(float(t), 3)

    # -- records ----------------------------------------------------------------------
    @property
    def popup_inside(self) -> list[dict]:
        """Each aircraft a pop-up obstacle appeared on, in order: ``agent, t, row, col,
        obstacle`` (its id), ``duration_s`` (until it was over free space again, or until
        the last step), ``depth_m`` (as an entry's) and ``ended``."""
        out = []
        for r in self._popup:
            end = r["t_end"] if r["t_end"] is not None else self._t
            out.append({"agent": r["agent"], "t": r["t"], "row": r["row"], "col": r["col"], "obstacle": r["obstacle"],
                        "duration_s": round(end - r["t"], 3), "depth_m": round(r["depth_m"], 2),
                        "ended": r["t_end"] is not None})
        return out

    @property
    def entries(self) -> list[ObstacleEntry]:
        """Every obstacle entry so far, in order of entry."""
        out = []
        for r in self._records:
            end = r["t_end"] if r["t_end"] is not None else self._t
            out.append(ObstacleEntry(agent=r["agent"], t=r["t"], row=r["row"], col=r["col"],
                                     on_station=r["on_station"], duration_s=round(end - r["t"], 3),
                                     depth_m=round(r["depth_m"], 2), ended=r["t_end"] is not None))
        return out

    def summary(self) -> dict:
        """JSON-ready summary (the simulator's ``safety.json``, less the assignment)."""
        def clean(a):
            return [[None if not np.isfinite(v) else round(float(v), 3) for v in row] for row in a]

        entries = self.entries
        transit = [e for e in entries if not e.on_station]
        return {
            "arrival_radius_m": self.arrival_radius_m,
            "min_dist_m": clean(self.min_dist),
            "t_min_dist_s": clean(self.t_min_dist),
            "t_arrival_s": clean(self.t_arrival),
            "station_radius_m": self.station_radius_m,
            "obstacle_entries": [e.__dict__ for e in entries],
            "obstacle_entries_transit": len(transit),
            "obstacle_entries_station": len(entries) - len(transit),
            "obstacle_time_transit_s": round(sum(e.duration_s for e in transit), 3),
            "obstacle_depth_transit_max_m": max((e.depth_m for e in transit), default=0.0),
            "popup_inside": self.popup_inside,
            "separation": {
                "min_separation_m": self.min_separation_m,
                "min_3d_m": None if not np.isfinite(self.min_sep_m) else round(self.min_sep_m, 3),
                "t_min_s": self.t_min_sep,
                "pair": None if self.min_sep_pair is None else list(self.min_sep_pair),
                "time_below_s": round(self.time_below_sep_s, 3),
                "sample_period_s": self.separation_period_s,
            },
            "fence_breaches": [int(v) for v in self.fence_breaches],
            "fence_first_breach_s": [None if np.isnan(v) else round(float(v), 3) for v in self.t_first_breach],
            "autopilot_events": list(self._autopilot),
        }


def _depths(grid: OccupancyGrid) -> np.ndarray:
    """Depth of each blocked cell below free space (m), for the entries' depth."""
    edt = distance_transform_edt(grid.blocked)
    return np.where(grid.blocked, (edt - 0.5) * grid.geometry.cell_m, 0.0)
