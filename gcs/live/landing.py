"""``[run] on_complete = "land"``: each vehicle lands at its launch point once the mission is complete.

The landing site of a vehicle is where the ground station knows it was launched: its
scenario agent's start position (``[[agents]] x, y``, which is also where ArduPilot's home
item is put). A fixed-wing lands along a straight line, so each site gets a landing line
(:func:`choose_approach`): the agent's launch heading first (the direction its takeoff
would have rolled), then the reverse, then every 30 degrees; the first line whose final
approach (from the final approach point, ``alt / tan(slope)`` before the site, for the
slopes in :data:`FINAL_SLOPES_DEG`), the alignment leg before it and the roll-out after the
site lie in the area and cross no blocked cell of the brain's grid (the scenario's obstacles
and the ones reported since). The path from where the vehicle is to the alignment point is
the brain's planner's (:meth:`planner.stat.StatPlanner.paths`, on the same grid): around
the obstacles, never a straight line over them.

:func:`land_vehicles` uploads each vehicle's landing mission
(:func:`gcs.missions.landing.build_landing_mission`) through the mission transaction, then
switches it to AUTO and starts the mission, each step checked by its answer, and
:class:`LandingWatch` follows each vehicle until it is heard disarmed on the ground, or the
wait ends: ``disarmed``, ``touched down`` (on the ground but still armed),
``timed out``, or why it was not landed (``failed: ...``, ``no approach``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.waypoints import segment_clear

from ..missions.landing import build_landing_mission

__all__ = ["ALIGN_M", "Approach", "FINAL_SLOPES_DEG", "LANDING_WAIT_S", "LandingWatch", "ROLLOUT_M",
           "TOUCHDOWN_ALT_M", "choose_approach", "land_vehicles", "landing_mission", "landing_route"]

#: Glide slopes (deg) the final approach is laid out for, shallowest first: a steeper one
#: only where a longer final does not fit (ArduPlane glides from the previous waypoint's
#: altitude, so the final's length sets the slope).
FINAL_SLOPES_DEG = (5.0, 7.0, 10.0)
#: Alignment leg (m) on the landing line before the final approach point, so the aircraft
#: has turned onto the line before it starts down (about two loiter diameters).
ALIGN_M = 300.0
#: Ground kept clear after the site (m): the roll-out (within the area).
ROLLOUT_M = 200.0
#: Wall seconds the ground station waits for every vehicle to land and disarm (and at most
#: what ``--wall-timeout`` leaves).
LANDING_WAIT_S = 600.0
#: Wall seconds each upload, and each command, may take.
STEP_S = 30.0
#: Heard at or below this height above home (m): on the ground.
TOUCHDOWN_ALT_M = 1.0
_EPS_M = 1e-3


@dataclass(frozen=True)
class Approach:
    """A landing line at one site.

    Parameters
    ----------
    site_xy : tuple of float
        The landing site (ENU m).
    bearing_deg : float
        Direction flown on the final (deg clockwise from north).
    final_xy, align_xy : tuple of float
        The final approach point (``final_m`` before the site) and the alignment point
        (:data:`ALIGN_M` before that), ENU m.
    final_m : float
        Length of the final (m, > 0).
    """

    site_xy: tuple[float, float]
    bearing_deg: float
    final_xy: tuple[float, float]
    align_xy: tuple[float, float]
    final_m: float

    def __post_init__(self) -> None:
        if not self.final_m > 0:
            raise ValueError("final_m must be > 0")
        if not all(math.isfinite(v) for v in (*self.site_xy, *self.final_xy, *self.align_xy, self.bearing_deg)):
            raise ValueError("an approach's points and bearing must be finite")


def _in_bounds(xy: np.ndarray, bounds) -> bool:
    xmin, ymin, xmax, ymax = bounds
    return bool(xmin <= xy[0] <= xmax and ymin <= xy[1] <= ymax)


def _ray_end(site: np.ndarray, u: np.ndarray, length: float, bounds) -> np.ndarray:
    """Where the ray from ``site`` along ``u`` leaves the area, or ``length`` (m) along it."""
    xmin, ymin, xmax, ymax = bounds
    t = length
    for k, (lo, hi) in enumerate(((xmin, xmax), (ymin, ymax))):
        if u[k] > 1e-12:
            t = min(t, (hi - _EPS_M - site[k]) / u[k])
        elif u[k] < -1e-12:
            t = min(t, (lo + _EPS_M - site[k]) / u[k])
    return site + max(t, 0.0) * u


def choose_approach(grid, site_xy, *, alt_m: float, heading_deg: float, bounds) -> Approach | None:
    """The first clear landing line at ``site_xy`` (module docstring), or None.

    Parameters
    ----------
    grid : planner.grid.OccupancyGrid
        The blocked cells (the brain's: obstacles reported during the run included).
    site_xy : array_like of shape (2,)
        The landing site (ENU m).
    alt_m : float
        The altitude the final starts from (m above home, > 0).
    heading_deg : float
        The launch heading (deg clockwise from north): tried first.
    bounds : tuple of float
        The area ``(xmin, ymin, xmax, ymax)`` (ENU m).
    """
    site = np.asarray(site_xy, dtype=float).reshape(2)
    geom = grid.geometry
    if not _in_bounds(site, bounds) or bool(grid.is_blocked(geom.world_to_cell(site))):
        return None
    own = [tuple(int(v) for v in geom.world_to_cell(site))]
    tries = [heading_deg, heading_deg + 180.0] + [heading_deg + d for d in range(30, 360, 30) if d != 180]
    for slope in FINAL_SLOPES_DEG:
        final_m = alt_m / math.tan(math.radians(slope))
        for b in tries:
            u = np.array([math.sin(math.radians(b)), math.cos(math.radians(b))])
            final, align = site - final_m * u, site - (final_m + ALIGN_M) * u
            if not (_in_bounds(final, bounds) and _in_bounds(align, bounds)):
                continue
            roll = _ray_end(site, u, ROLLOUT_M, bounds)
            if segment_clear(grid, align, site, allow_cells=own) and segment_clear(grid, site, roll, allow_cells=own):
                return Approach((float(site[0]), float(site[1])), float(b % 360.0), (float(final[0]), float(final[1])),
                                (float(align[0]), float(align[1])), float(final_m))
    return None


def landing_route(planner, here_xy, approach: Approach) -> np.ndarray | None:
    """The waypoints (ENU m) from the vehicle at ``here_xy`` (not included) to the final
    approach point: ``planner``'s path (a :class:`planner.stat.StatPlanner`, the brain's) to
    the alignment point, then the final approach point. None when there is no path."""
    here = np.asarray(here_xy, dtype=float).reshape(1, 2)
    try:
        plans = planner.paths(here, np.array([approach.align_xy]), [(0, 0)])
    except ValueError:   # the vehicle is outside the planning grid
        return None
    if not plans:
        return None
    wps = np.asarray(plans[0].waypoints, dtype=float)
    return np.vstack([wps[1:], np.array([approach.final_xy])])


@dataclass
class _Landing:
    """One vehicle's landing as the watch follows it (wall times from the start)."""

    sysid: int
    site_xy: tuple[float, float]
    result: str = "landing"
    detail: str = ""
    touchdown_s: float | None = None
    disarmed_s: float | None = None
    touchdown_error_m: float | None = None
    stop_error_m: float | None = None
    was_armed: bool = True

    def record(self) -> dict:
        return {"result": self.result, "detail": self.detail, "site": [round(v, 1) for v in self.site_xy],
                "touchdown_s": self.touchdown_s, "disarmed_s": self.disarmed_s,
                "touchdown_error_m": self.touchdown_error_m, "stop_error_m": self.stop_error_m}


@dataclass
class LandingWatch:
    """The landing of each vehicle, from what its telemetry says (module docstring).

    Parameters
    ----------
    frame : planner.geodesy.LocalFrame
        To place the vehicles' positions in ENU.
    t0 : float
        Wall clock (s) the landings were sent at.
    """

    frame: object
    t0: float
    vehicles: dict[int, _Landing] = field(default_factory=dict)

    def add(self, sysid: int, site_xy, *, result: str = "landing", detail: str = "") -> None:
        """Follow vehicle ``sysid`` landing at ``site_xy`` (ENU m); another ``result`` is final."""
        self.vehicles[sysid] = _Landing(sysid, (float(site_xy[0]), float(site_xy[1])), result, detail)

    def pending(self) -> list[int]:
        return [s for s, v in self.vehicles.items() if v.result in ("landing", "touched down")]

    def update(self, snapshots: dict, now: float) -> list[tuple[int, str, str]]:
        """Changes since the last call: ``(sysid, result, text)`` for each vehicle that touched
        down or disarmed (``snapshots``: the hub's ``VehicleSnapshot`` by sysid)."""
        out = []
        for s in self.pending():
            v, snap = self.vehicles[s], snapshots.get(s)
            if snap is None or snap.lat is None:
                continue
            err = self._error(v, snap)
            low = snap.alt_rel_m is not None and snap.alt_rel_m <= TOUCHDOWN_ALT_M
            if v.result == "landing" and (low or not snap.armed):
                v.result, v.touchdown_s, v.touchdown_error_m = "touched down", round(now - self.t0, 2), err
                out.append((s, v.result, f"touched down {err:.0f} m from its landing site"))
            if v.result == "touched down" and not snap.armed:
                v.result, v.disarmed_s, v.stop_error_m = "disarmed", round(now - self.t0, 2), err
                out.append((s, v.result, f"disarmed on the ground {err:.0f} m from its landing site"))
        return out

    def _error(self, v: _Landing, snap) -> float:
        xy = self.frame.latlon_to_xy(np.array([snap.lat, snap.lon]))
        return round(float(np.hypot(xy[0] - v.site_xy[0], xy[1] - v.site_xy[1])), 1)

    def finish(self, why: str = "timed out") -> None:
        """The wait is over: every vehicle not yet on the ground has ``why`` as its result
        (one on the ground but still armed stays ``touched down``)."""
        for s in self.pending():
            if self.vehicles[s].result == "landing":
                self.vehicles[s].result = why

    def summary(self) -> dict:
        """``metrics.json``'s ``landing``: per sysid its result, the site, the wall seconds from
        the landing's start to touchdown and disarm, and the distances from the site then (m)."""
        return {str(s): v.record() for s, v in sorted(self.vehicles.items())}


def _answer(future, timeout: float) -> str:
    """``"ok"``, or why not, of a transfer's or a command's future."""
    try:
        r = future.result(timeout=max(timeout, 0.0))
    except Exception as exc:   # noqa: BLE001 - a timeout or a closed link: reported, not raised
        return f"no answer ({type(exc).__name__})"
    return "ok" if r.ok else str(r.error or r.result)


def land_vehicles(hub, sysids, plans: dict, *, first_seq, verify: bool, clock) -> dict[int, str]:
    """Upload each vehicle's landing mission, then AUTO and mission start, each checked.

    Parameters
    ----------
    hub : gcs.mavlink.MavlinkHub
    sysids : iterable of int
        The vehicles to land (those in ``plans``; the others are not sent anything).
    plans : dict
        sysid -> tuple of MissionItem (:func:`gcs.missions.landing.build_landing_mission`).
    first_seq : callable(sysid) -> int
        The first item flown (1 after ArduPilot's home item, 0 on PX4).
    verify : bool
        Download each mission back and compare it (``--verify``).
    clock : callable
        Wall clock (s).

    Returns
    -------
    dict of int -> str
        Per vehicle ``"ok"`` or the first step that failed and why.
    """
    results: dict[int, str] = {}
    ups = {s: hub.upload_mission(s, plans[s], set_current=first_seq(s), verify=verify) for s in sysids if s in plans}
    end = clock() + STEP_S
    for s, f in ups.items():
        got = _answer(f, end - clock())
        results[s] = "ok" if got == "ok" else f"upload {got}"
    for name, call in (("mode AUTO", lambda s: hub.set_mode(s, "AUTO")), ("mission start", hub.mission_start)):
        futures = {s: call(s) for s, r in results.items() if r == "ok"}
        end = clock() + STEP_S
        for s, f in futures.items():
            got = _answer(f, end - clock())
            if got != "ok":
                results[s] = f"{name} {got}"
    return results


def landing_mission(frame, planner, grid, *, here_xy, site_xy, alt_m: float, heading_deg: float, bounds,
                    acceptance_m: float, home_item: bool):
    """One vehicle's landing: ``((items, approach), "")``, or ``(None, why)`` when it has no
    clear landing line or no path to it. ``here_xy`` is where it is, ``site_xy`` where it
    lands (ENU m); the other arguments are :func:`choose_approach`'s and
    :func:`gcs.missions.landing.build_landing_mission`'s."""
    approach = choose_approach(grid, site_xy, alt_m=alt_m, heading_deg=heading_deg, bounds=bounds)
    if approach is None:
        return None, "no approach (no clear landing line at the site)"
    route = landing_route(planner, here_xy, approach)
    if route is None:
        return None, "no approach (no path to the landing line)"
    items = build_landing_mission(frame, route, site_xy, alt_m=alt_m, acceptance_m=acceptance_m, home_item=home_item)
    return (items, approach), ""
