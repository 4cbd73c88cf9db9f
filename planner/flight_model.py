"""How ArduPlane's L1 controller flies a waypoint mission, and waypoints fitted to it.

:func:`fly_l1` predicts the track: a point-mass aircraft at constant speed whose turn rate
follows the L1 law's lateral acceleration demand (ArduPlane's ``AP_L1_Control``:
``a = 4 zeta^2 V^2 / L1 sin(eta)``, ``L1 = zeta T V / pi``), capped at ``g tan(bank)`` and
reached through a first-order roll-in lag. Waypoints switch as ArduPlane's
``verify_nav_wp`` switches them: inside the item's acceptance distance (MAVLink
``param2``) when it has one, else inside the turn distance (``WP_RADIUS``, at most
``L1``, scaled by the turn angle over 90 degrees), or once past the line through the
waypoint square to its leg. This is the same law the simulator flies with
``[sim] guidance = "l1"`` (``vehicle_sim/guidance.py``); there the heading loop is the
paper's LQR, here a lag, and ``tests/planner/test_flight_model.py`` measures the
difference.

:func:`fit_waypoints` chooses, from the grid path's chain of cell centres, the waypoints
and per-waypoint acceptance distances whose predicted track keeps out of blocked cells:
it starts from the line-of-sight waypoints and, while the track enters a cell, tries the
local repairs (a chain point inserted on the leg where the track enters, near the entry
or the leg's middle; the turn before it started earlier or later) and keeps the one that
moves the first entry furthest along, until the track is clear or nothing helps; asked to,
it then polishes a clear fit (fewer samples near the blocked cells, still clear).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _flight_kernel as k
from . import _track_check as checks
from .grid import OccupancyGrid
from .mission import G0

__all__ = ["FittedPath", "FlownTrack", "FIT_MARGIN_M", "L1Model", "LOITER_CAPTURE_RADII", "closest_approach", "entries",
           "fit_waypoints",
           "FlightPrefix", "fly_l1", "fly_prefix", "resample", "sight_keep"]

#: ArduPlane flies to a loiter point as to a waypoint until within this many radii of it.
LOITER_CAPTURE_RADII = k.LOITER_CAPTURE_RADII

#: Acceptance distances are whole metres in ArduPlane (one byte of its command): 1-255.
MAX_ACCEPTANCE_M = 255.0

#: The fitted track keeps this far from blocked cells (m), more than the prediction's error
#: against the simulated aircraft (paper airframe, LQR heading loop), measured over 117
#: missions fitted on random maps of the paper's density: median 3.0 m, 99th percentile
#: 5.6 m, largest 9.1 m (docs/planner.md); a track on a cell's edge would enter it.
FIT_MARGIN_M = 10.0


@dataclass(frozen=True)
class L1Model:
    """ArduPlane's navigation settings the prediction needs (its defaults).

    Parameters
    ----------
    period_s : float
        ``NAVL1_PERIOD`` (s), > 0.
    damping : float
        ``NAVL1_DAMPING``, in (0, 1.5].
    wp_radius_m : float
        ``WP_RADIUS`` (m), > 0: the turn distance of a 90-degree turn, at most ``L1``.
    roll_lag_s : float
        Time constant (s) of the turn rate's response to the demand, >= 0.
    dt_s : float
        Integration step (s), > 0.
    """

    period_s: float = 17.0
    damping: float = 0.75
    wp_radius_m: float = 90.0
    roll_lag_s: float = 1.0
    dt_s: float = 0.25

    def __post_init__(self) -> None:
        if not (self.period_s > 0 and 0 < self.damping <= 1.5 and self.wp_radius_m > 0 and self.dt_s > 0):
            raise ValueError("L1Model needs period_s > 0, 0 < damping <= 1.5, wp_radius_m > 0, dt_s > 0")
        if not self.roll_lag_s >= 0:
            raise ValueError("roll_lag_s must be >= 0")

    def l1_distance_m(self, speed: float) -> float:
        """``L1 = damping * period * V / pi`` (m)."""
        return self.damping * self.period_s * float(speed) / math.pi


@dataclass(frozen=True, eq=False)
class FlownTrack:
    """A predicted track.

    Parameters
    ----------
    xy : ndarray of shape (K, 2)
        Positions (ENU m), one per ``dt_s``, from the start.
    active : ndarray of int, shape (K,)
        Index of the waypoint flown toward at each sample (1 .. W-1).
    dt_s : float
    """

    xy: np.ndarray
    active: np.ndarray
    dt_s: float


def fly_l1(waypoints, *, speed: float, bank_limit_deg: float, start_heading: float, acceptance_m=None,
           model: L1Model | None = None, goal_radius_m: float = 50.0, max_time_s: float | None = None,
           start_turn_rate: float = 0.0, loiter_radius_m: float | None = None, loiter_direction: int = 1,
           loiter_time_s: float = 0.0, prefix: "FlightPrefix | None" = None) -> FlownTrack:
    """Predict how ArduPlane's L1 flies ``waypoints[1:]`` from ``waypoints[0]``.

    Parameters
    ----------
    waypoints : array_like of shape (W, 2)
        ENU m, W >= 2; the first is where the aircraft is.
    speed : float, keyword-only
        Ground speed (m/s), > 0.
    bank_limit_deg : float, keyword-only
        Bank limit (deg), in (0, 90).
    start_heading : float, keyword-only
        Heading at the start (rad, clockwise from north).
    acceptance_m : array_like of shape (W,), optional
        Each waypoint's acceptance distance (m); 0 (the default for all) leaves
        ArduPlane's turn distance. Entry 0 is unused.
    model : L1Model, optional
    goal_radius_m : float
        The flight ends once the last waypoint is this close (or passed).
    max_time_s : float, optional
        Longest flight (s); default three times the path's length at ``speed``, plus a minute.
    start_turn_rate : float
        Turn rate at the start (rad/s, positive clockwise): an aircraft circling when the
        mission arrives rolls out of its turn first.
    loiter_radius_m : float, optional
        The last waypoint is a loiter (``NAV_LOITER_UNLIM``) of this radius (m, > 0; widened
        to the bank limit's radius as ArduPlane widens it): flown as a leg until the
        aircraft is within :data:`LOITER_CAPTURE_RADII` radii of it, then with ArduPlane's
        loiter law for ``loiter_time_s``, which ends the flight (``goal_radius_m`` is then
        not used). Samples on the loiter law have ``active == W``.
    loiter_direction : int
        +1 clockwise, -1 counter-clockwise.
    loiter_time_s : float
        How long the loiter is flown (s), > 0 with a loiter.
    prefix : FlightPrefix, optional
        The flight of this mission's first legs (:func:`fly_prefix`, with the same speed,
        bank limit, start heading, start turn rate and model): the flight goes on from
        its end, and is the one flown from the start (the waypoints and acceptance
        distances it was flown on must be this mission's). A prefix that never reached
        its waypoint is not used.

    Returns
    -------
    FlownTrack
    """
    model = _DEFAULT_MODEL if model is None else model
    wps, acc = _mission_arrays(waypoints, acceptance_m, speed, bank_limit_deg)
    loiter_steps = 0
    if loiter_radius_m is not None:
        if not (loiter_radius_m > 0 and loiter_time_s > 0 and loiter_direction in (1, -1)):
            raise ValueError("a loiter needs loiter_radius_m > 0, loiter_time_s > 0 and loiter_direction +1 or -1")
        loiter_steps = int(math.ceil(loiter_time_s / model.dt_s))
    if max_time_s is None:
        max_time_s = 3.0 * _length_m(wps) / speed + 60.0 + loiter_time_s
    steps = int(math.ceil(max_time_s / model.dt_s))
    out_xy, out_active = k.empty_outputs(steps)
    if prefix is not None and prefix.reached:
        prefix.check(wps, acc, speed=speed, bank_limit_deg=bank_limit_deg, start_heading=start_heading,
                     start_turn_rate=start_turn_rate, model=model)
        n0 = len(prefix.xy)
        if n0 - 1 >= steps:                      # this flight's budget ends inside the prefix
            return FlownTrack(prefix.xy[:steps + 1].copy(), prefix.active[:steps + 1].copy(), model.dt_s)
        out_xy[:n0], out_active[:n0] = prefix.xy, prefix.active
        x, y, psi, rate, px, py, k0 = prefix.state
    else:
        x, y, psi, rate = float(wps[0, 0]), float(wps[0, 1]), float(start_heading), float(start_turn_rate)
        px, py, k0, n0 = x, y, 1, 1
        out_xy[0], out_active[0] = wps[0], 1
    n = k.fly_from(wps, acc, x, y, psi, rate, px, py, k0, n0, float(speed),
                   G0 * math.tan(math.radians(bank_limit_deg)), model.l1_distance_m(speed), model.damping,
                   model.wp_radius_m, model.roll_lag_s, model.dt_s, steps, float(goal_radius_m), out_xy, out_active,
                   float(loiter_radius_m or 0.0), float(loiter_direction), loiter_steps, model.period_s, -1)[0]
    return FlownTrack(out_xy[:n].copy(), out_active[:n].copy(), model.dt_s)


@dataclass(frozen=True, eq=False)
class FlightPrefix:
    """The predicted flight of a mission's first legs, to go on from (:func:`fly_prefix`).

    A flight reads a waypoint's successor and its acceptance distance only when it flies
    toward it, so the flight up to the moment waypoint ``upto`` becomes the active one is
    the same for every mission that shares ``waypoints[:upto + 1]`` and
    ``acceptance_m[:upto]``: the repairs of a fit and the loiters tried at a mission's end
    differ only after it.

    Parameters
    ----------
    waypoints : ndarray of shape (upto + 1, 2)
        The waypoints (ENU m) the prefix was flown on, the start first.
    acceptance_m : ndarray of shape (upto,)
    xy : ndarray of shape (K, 2)
        Its samples (ENU m), the last one that of the step which switched to waypoint
        ``upto`` (its ``active`` still names the waypoint before).
    active : ndarray of int, shape (K,)
    state : tuple of float
        ``(x, y, heading, turn_rate, leg_x, leg_y, active)`` after the last sample.
    reached : bool
        Whether waypoint ``upto`` became active at all within the flight's time.
    conditions : tuple
        ``(speed, bank_limit_deg, start_heading, start_turn_rate, model)`` it was flown with.
    """

    waypoints: np.ndarray
    acceptance_m: np.ndarray
    xy: np.ndarray
    active: np.ndarray
    state: tuple
    reached: bool
    conditions: tuple

    def check(self, wps: np.ndarray, acc: np.ndarray, **conditions) -> None:
        """Raise ValueError unless a mission ``wps`` (W, 2) with acceptance ``acc`` (W,),
        flown under ``conditions``, goes on from this prefix."""
        same = k.starts_with(wps, acc, self.waypoints, self.acceptance_m)
        if not same or _conditions(**conditions) != self.conditions:
            raise ValueError("the flight prefix was flown on other waypoints, acceptance distances or conditions")


def fly_prefix(waypoints, *, upto: int, speed: float, bank_limit_deg: float, start_heading: float,
               acceptance_m=None, model: L1Model | None = None, start_turn_rate: float = 0.0,
               max_time_s: float | None = None) -> FlightPrefix:
    """Predict a flight until waypoint ``upto`` of ``waypoints`` becomes the active one.

    Parameters
    ----------
    waypoints : array_like of shape (W, 2)
        ENU m; only ``waypoints[:upto + 1]`` is read.
    upto : int
        In ``2 .. W - 1``.
    speed, bank_limit_deg, start_heading, acceptance_m, model, start_turn_rate
        As for :func:`fly_l1` (``acceptance_m[:upto]`` is read).
    max_time_s : float, optional
        Longest flight (s); default three times the first legs' length at ``speed``, plus
        a minute.

    Returns
    -------
    FlightPrefix
    """
    model = _DEFAULT_MODEL if model is None else model
    wps, acc = _mission_arrays(waypoints, acceptance_m, speed, bank_limit_deg)
    if not 2 <= upto < len(wps):
        raise ValueError(f"upto must be in 2 .. {len(wps) - 1}, got {upto}")
    wps, acc = wps[:upto + 1], acc[:upto + 1].copy()
    acc[upto] = 0.0                             # never read: the prefix ends when it is flown toward
    if max_time_s is None:
        max_time_s = 3.0 * _length_m(wps) / speed + 60.0
    steps = int(math.ceil(max_time_s / model.dt_s))
    out_xy, out_active = k.empty_outputs(steps)
    x, y = float(wps[0, 0]), float(wps[0, 1])
    out_xy[0], out_active[0] = wps[0], 1
    n, *state = k.fly_from(wps, acc, x, y, float(start_heading), float(start_turn_rate), x, y, 1, 1, float(speed),
                           G0 * math.tan(math.radians(bank_limit_deg)), model.l1_distance_m(speed), model.damping,
                           model.wp_radius_m, model.roll_lag_s, model.dt_s, steps, 0.0, out_xy, out_active,
                           0.0, 1.0, 0, model.period_s, upto)
    cond = _conditions(speed=speed, bank_limit_deg=bank_limit_deg, start_heading=start_heading,
                       start_turn_rate=start_turn_rate, model=model)
    return FlightPrefix(wps.copy(), acc[:upto].copy(), out_xy[:n].copy(), out_active[:n].copy(), tuple(state),
                        int(state[-1]) == upto, cond)


_DEFAULT_MODEL = L1Model()


def _conditions(*, speed, bank_limit_deg, start_heading, start_turn_rate, model) -> tuple:
    return (float(speed), float(bank_limit_deg), float(start_heading), float(start_turn_rate), model)


def _mission_arrays(waypoints, acceptance_m, speed, bank_limit_deg):
    """``(wps (W, 2), acc (W,))`` as contiguous floats, validated."""
    wps = np.ascontiguousarray(np.asarray(waypoints, dtype=float).reshape(-1, 2))
    if len(wps) < 2:
        raise ValueError("a flight needs at least two waypoints")
    if not (speed > 0 and 0 < bank_limit_deg < 90):
        raise ValueError("speed must be > 0 and bank_limit_deg in (0, 90)")
    acc = (np.zeros(len(wps)) if acceptance_m is None
           else np.ascontiguousarray(np.asarray(acceptance_m, dtype=float).reshape(len(wps))))
    return wps, acc


def _length_m(wps: np.ndarray) -> float:
    """Length (m) of the polyline ``wps`` (W, 2)."""
    return float(k.polyline_length(wps))


def entries(grid: OccupancyGrid, track: FlownTrack, *, goal_xy, goal_free_m: float,
            margin_m: float = 0.0) -> np.ndarray:
    """Which samples are inside a blocked cell, closer than ``margin_m`` to one, or outside
    the grid, in transit; (K,) bool.

    Exempt: samples within ``goal_free_m`` of ``goal_xy`` (the aircraft circles its
    target there) and the start's own cell (an aircraft that overshot into an obstacle
    flies out of it). The margin applies from twice its length away from the start: an
    aircraft that starts beside an obstacle is not yet inside the margin it must keep.
    """
    geom = grid.geometry
    xy = track.xy
    # The start's cell as geom.world_to_cell finds it (clipped into the grid), without its array work.
    ok_r = int(min(max(math.floor((float(xy[0, 1]) - geom.ymin) / geom.cell_m), 0), geom.n_rows - 1))
    ok_c = int(min(max(math.floor((float(xy[0, 0]) - geom.xmin) / geom.cell_m), 0), geom.n_cols - 1))
    gx, gy = (float(v) for v in np.asarray(goal_xy, dtype=float).reshape(2))
    return checks.transit_hits(grid.cells_u8, np.ascontiguousarray(xy, dtype=float), float(geom.xmin),
                               float(geom.ymin), float(geom.cell_m), float(max(margin_m, 0.0)), ok_r, ok_c, gx, gy,
                               float(goal_free_m))


def closest_approach(grid: OccupancyGrid, track: FlownTrack, *, goal_xy, goal_free_m: float,
                     margin_m: float) -> tuple[float, tuple[int, int], int] | None:
    """The transit sample of ``track`` that comes nearest a blocked cell, among those
    closer than ``margin_m`` to one (the samples :func:`entries` flags with that margin,
    outside the grid left out).

    Returns
    -------
    (distance_m, cell, sample) or None
        The distance (m; 0 inside the cell), the cell as (row, col) and the sample's index;
        None when no sample in the grid comes within ``margin_m``.
    """
    near = np.flatnonzero(entries(grid, track, goal_xy=goal_xy, goal_free_m=goal_free_m, margin_m=margin_m))
    if not near.size:
        return None
    geom = grid.geometry
    cell = float(geom.cell_m)
    reach = max(1, math.ceil(margin_m / cell))
    xy = track.xy
    own = (math.floor((float(xy[0, 1]) - geom.ymin) / cell), math.floor((float(xy[0, 0]) - geom.xmin) / cell))
    best: tuple[float, tuple[int, int], int] | None = None
    for i in near:
        x, y = float(xy[i, 0]), float(xy[i, 1])
        r0, c0 = math.floor((y - geom.ymin) / cell), math.floor((x - geom.xmin) / cell)
        if not (0 <= r0 < geom.n_rows and 0 <= c0 < geom.n_cols):
            continue
        for r in range(max(r0 - reach, 0), min(r0 + reach, geom.n_rows - 1) + 1):
            for c in range(max(c0 - reach, 0), min(c0 + reach, geom.n_cols - 1) + 1):
                if not grid.blocked[r, c] or (r, c) == own:
                    continue
                x0, y0 = geom.xmin + c * cell, geom.ymin + r * cell
                d = math.hypot(max(x0 - x, 0.0, x - x0 - cell), max(y0 - y, 0.0, y - y0 - cell))
                if best is None or d < best[0]:
                    best = (d, (r, c), int(i))
    return best


@dataclass(frozen=True, eq=False)
class FittedPath:
    """Result of :func:`fit_waypoints`.

    Parameters
    ----------
    waypoints : ndarray of shape (W, 2)
        ENU m, from the start to the goal.
    acceptance_m : ndarray of shape (W,)
        Per-waypoint acceptance distance (m, whole metres in 1-255), 0 where ArduPlane's
        own turn distance is kept (and for the start).
    track : FlownTrack
        The predicted flight of the result.
    clear : bool
        The predicted track enters no blocked cell in transit.
    entry_leg : int
        Leg (``j``: waypoint ``j`` to ``j + 1``) of the first blocked cell entered (else of
        the first sample too close, or of the miss), -1 when clear.
    entry_cell : (int, int) or None
        The first blocked cell entered, if any (outside the area: None).
    rounds : int
        Repairs kept (the polish's included).
    first_entry_s : float
        Predicted flight time (s) to the first entry; ``inf`` when clear.
    missed_by_m : float or None
        When the fit fails because the track passes its goal farther than ``arrive_m``:
        by how much (m); then ``entry_cell`` is None.
    margin_m : float
        The clearance the fit asked for. A fit that is not clear, enters no cell and
        misses nothing came closer than this to a blocked cell (``entry_cell`` None).
    """

    waypoints: np.ndarray
    acceptance_m: np.ndarray
    track: FlownTrack
    clear: bool
    entry_leg: int
    entry_cell: tuple[int, int] | None
    rounds: int
    first_entry_s: float = math.inf
    missed_by_m: float | None = None
    margin_m: float = 0.0

    def better_than(self, other: "FittedPath") -> bool:
        """Clear beats not clear; between two that are not, the later first entry wins."""
        return (self.clear, self.first_entry_s) > (other.clear, other.first_entry_s)


def fit_waypoints(grid: OccupancyGrid, chain, keep, *, speed: float, bank_limit_deg: float, start_heading: float,
                  goal_free_m: float, model: L1Model | None = None, max_rounds: int = 40, origin=None,
                  start_turn_rate: float = 0.0, margin_m: float = FIT_MARGIN_M,
                  arrive_m: float | None = None, polish_margin_m: float = 0.0) -> FittedPath:
    """Waypoints from ``chain`` whose predicted L1 track keeps out of blocked cells.

    Parameters
    ----------
    grid : OccupancyGrid
    chain : array_like of shape (K, 2)
        The obstacle-free reference (ENU m): the grid path's cell centres with its exact
        ends, K >= 2.
    keep : array_like of int
        Indices into ``chain`` of the starting waypoints (the line-of-sight ones),
        increasing, from 0 to K - 1.
    speed, bank_limit_deg, start_heading : float, keyword-only
        As in :func:`fly_l1`.
    goal_free_m : float, keyword-only
        Entries this close to the goal are on station, not counted.
    model : L1Model, optional
    max_rounds : int
        Most repairs tried in turn.
    origin : array_like of shape (2,), optional
        Where the aircraft is when the mission starts, if not at ``chain[0]`` (which is
        then a lead point ahead of it, flown to first); ``start_heading`` and
        ``start_turn_rate`` are its state there.
    start_turn_rate : float
        As in :func:`fly_l1`.
    margin_m : float
        Distance (m) the track keeps from blocked cells (:data:`FIT_MARGIN_M`).
    arrive_m : float, optional
        The track must pass within this distance (m) of the goal, or the fit counts it as
        not clear there (the aircraft would miss its target and turn back); None: no
        requirement (the flight ends ``min(goal_free_m, 50)`` from the goal).
    polish_margin_m : float
        When > 0 and the fit is clear: go on repairing it while a repair keeps it clear and
        brings fewer of its samples within this distance (m) of a blocked cell
        (:func:`_polish`; the planner's fall-back without the margin, which would
        otherwise fly along the first cell edge it may). 0: no polish.

    Returns
    -------
    FittedPath
        The best found; ``clear`` False when no repair clears the track.
    """
    chain = np.asarray(chain, dtype=float).reshape(-1, 2)
    idx = [int(i) for i in keep]
    if len(chain) < 2 or idx[0] != 0 or idx[-1] != len(chain) - 1 or any(b <= a for a, b in zip(idx, idx[1:])):
        raise ValueError("keep must increase from 0 to len(chain) - 1")
    goal = chain[-1]
    acc: dict[int, float] = {}
    stop_m = min(goal_free_m, 50.0) if arrive_m is None else float(arrive_m)
    fly = dict(speed=speed, bank_limit_deg=bank_limit_deg, start_heading=start_heading, model=model,
               goal_radius_m=stop_m, start_turn_rate=start_turn_rate)
    # Flown from the origin when there is one: the active waypoint indices are then one more.
    pre = np.empty((0, 2)) if origin is None else np.asarray(origin, dtype=float).reshape(1, 2)
    shift = len(pre)

    def mission(ix, ac):
        return np.vstack([pre, chain[ix]]), np.array([0.0] * shift + [ac.get(i, 0.0) for i in ix])

    def score(ix, ac, prefix=None):
        wps, acceptance = mission(ix, ac)
        track = fly_l1(wps, acceptance_m=acceptance, prefix=prefix, **fly)
        if shift:
            track = FlownTrack(track.xy, track.active - shift, track.dt_s)
        hit = entries(grid, track, goal_xy=goal, goal_free_m=goal_free_m, margin_m=margin_m)
        if arrive_m is not None:
            # A track that passes the goal farther than arrive_m misses it: counted as an
            # entry at its closest approach, so the last legs are repaired like any other.
            d = np.hypot(*(track.xy - goal).T)
            closest = int(np.argmin(d))
            if d[closest] > arrive_m and not hit[: closest + 1].any():
                hit = hit.copy()
                hit[closest] = True
        first = int(np.argmax(hit)) if hit.any() else -1
        # Better: clear, then a later first entry, then fewer samples inside.
        return (first < 0, first if first >= 0 else len(hit), -int(hit.sum())), track, first

    best, track, first = score(idx, acc)
    rounds = 0
    while first >= 0 and rounds < max_rounds:
        w = int(track.active[first])            # waypoint flown toward at the entry
        if w < 1:
            break                                # on the way to the lead point: nothing to fit
        candidates = _repairs(chain, idx, acc, w, track.xy[first], speed, model or L1Model())
        # A repair changes the mission from one of the entry leg's waypoints on: the flight
        # up to the first waypoint any of them changes is predicted once for all.
        prefix = _shared_prefix(mission(idx, acc), idx, acc, candidates, shift, fly)
        trials = [(score(ix, ac, prefix), ix, ac) for ix, ac in candidates]
        if not trials:
            break
        (s, t, f), ix, ac = max(trials, key=lambda r: r[0][0])
        if s <= best:
            break
        best, track, first, idx, acc = s, t, f, ix, ac
        rounds += 1
    if first < 0 and polish_margin_m > 0:
        track, idx, acc, polished = _polish(grid, chain, idx, acc, track, score, mission, shift, fly, goal,
                                            goal_free_m, polish_margin_m, speed, model or L1Model(), max_rounds)
        rounds += polished
    acceptance = np.array([acc.get(i, 0.0) for i in idx])
    acceptance[0] = 0.0
    cell, leg, missed = None, -1, None
    if first >= 0:
        leg = max(int(track.active[first]) - 1, 0)
        inside = entries(grid, track, goal_xy=goal, goal_free_m=goal_free_m)
        near = entries(grid, track, goal_xy=goal, goal_free_m=goal_free_m, margin_m=margin_m)
        if inside.any():                       # the first blocked cell actually entered
            i = int(np.argmax(inside))
            leg = max(int(track.active[i]) - 1, 0)
            if grid.geometry.contains(track.xy[i][None, :])[0]:
                cell = tuple(int(v) for v in grid.geometry.world_to_cell(track.xy[i]))
        elif not near[first]:                  # no entry, no margin: it misses its goal
            missed = float(np.hypot(*(track.xy[first] - goal)))
    return FittedPath(chain[idx], acceptance, track, first < 0, leg, cell, rounds,
                      math.inf if first < 0 else first * track.dt_s, missed, float(margin_m))


#: The clearances (fractions of the polish margin) at which :func:`_polish` counts a track's
#: near samples: a sample closer than all four counts four times (a rough integral of how
#: deep into the margin it is).
POLISH_LEVELS = (0.25, 0.5, 0.75, 1.0)


def _polish(grid, chain, idx, acc, track, score, mission, shift: int, fly: dict, goal, goal_free_m: float,
            margin_m: float, speed: float, model: L1Model, max_rounds: int):
    """Repairs of a clear fit (chain indices ``idx``, acceptance ``acc``, its ``track``) that
    keep it clear and bring fewer of its samples within ``margin_m`` of a blocked cell
    (counted at each of :data:`POLISH_LEVELS` of it). At the first sample of each run of
    near samples in turn, the fit's own repairs (:func:`_repairs`) and two chain points
    inserted on the leg (an S-bend that no one point makes clear): the first site where
    one has fewer keeps the one with the fewest; until none has fewer, or ``max_rounds``.
    ``score`` and ``mission`` are :func:`fit_waypoints`' own. Returns
    ``(track, idx, acc, rounds)``."""
    def near(t):
        hit = np.zeros(len(t.xy), dtype=np.int64)
        for f in POLISH_LEVELS:
            hit += entries(grid, t, goal_xy=goal, goal_free_m=goal_free_m, margin_m=f * margin_m)
        return hit

    cur = near(track)
    n_cur, rounds = int(cur.sum()), 0
    while n_cur > 0 and rounds < max_rounds:
        on = cur > 0
        better = None
        for site in np.flatnonzero(on & ~np.concatenate([[False], on[:-1]])):
            w = int(track.active[site])
            if w < 1:
                continue                          # on the way to the lead point
            candidates = _repairs(chain, idx, acc, w, track.xy[site], speed, model)
            inner = np.arange(idx[w - 1] + 1, idx[w])
            if len(inner) >= 2:
                pick = set(inner[np.unique(np.linspace(0, len(inner) - 1, min(6, len(inner))).round()
                                           .astype(int))].tolist())
                pick.add(int(inner[np.argmin(np.hypot(*(chain[inner] - track.xy[site]).T))]))
                pick = sorted(pick)
                candidates += [(sorted(idx + [a, b]), acc) for n, a in enumerate(pick) for b in pick[n + 1:]]
            prefix = _shared_prefix(mission(idx, acc), idx, acc, candidates, shift, fly)
            for ix, ac in candidates:
                _, t, f = score(ix, ac, prefix)
                if f >= 0:
                    continue                      # no longer clear
                h = near(t)
                n = int(h.sum())
                if n < n_cur and (better is None or n < better[0]):
                    better = (n, h, t, ix, ac)
            if better is not None:
                break
        if better is None:
            break
        n_cur, cur, track, idx, acc = better
        rounds += 1
    return track, idx, acc, rounds


def _shared_prefix(current, idx, acc, candidates, shift: int, fly: dict) -> FlightPrefix | None:
    """The flight of the mission ``current`` (waypoints, acceptance; chain indices ``idx``
    and acceptance distances ``acc`` by chain index, after ``shift`` leading waypoints) up
    to the last waypoint from which every candidate ``(indices, acceptance)`` flies as it
    does (:class:`FlightPrefix`: the waypoints up to it and the acceptance distances before
    it are the same), or None when that is the first leg."""
    upto = len(idx) - 1
    for ix, ac in candidates:
        n = min(len(idx), len(ix))
        q_wp = next((q for q in range(n) if ix[q] != idx[q]), n)
        q_acc = next((q for q in range(n) if ac.get(ix[q], 0.0) != acc.get(idx[q], 0.0)), n)
        upto = min(upto, q_wp - 1, q_acc)
        if upto + shift < 2:
            return None
    wps, acceptance = current
    kw = {k_: v for k_, v in fly.items() if k_ != "goal_radius_m"}
    return fly_prefix(wps, upto=upto + shift, acceptance_m=acceptance, **kw)


def sight_keep(grid: OccupancyGrid, chain) -> list[int]:
    """Line-of-sight waypoints of ``chain`` (indices): from each kept point, the farthest
    next point up to which every chord from it is clear (:func:`planner.waypoints.segment_clear`)."""
    from .waypoints import segment_clear

    chain = np.asarray(chain, dtype=float).reshape(-1, 2)
    geom = grid.geometry
    ends = [tuple(int(v) for v in geom.world_to_cell(chain[0])), tuple(int(v) for v in geom.world_to_cell(chain[-1]))]
    keep, i = [0], 0
    while i < len(chain) - 1:
        j = i + 1
        while j + 1 < len(chain) and segment_clear(grid, chain[i], chain[j + 1], allow_cells=ends):
            j += 1
        keep.append(j)
        i = j
    return keep


def resample(track, spacing_m: float) -> np.ndarray:
    """Points of a polyline (K, 2) about ``spacing_m`` apart, its ends kept."""
    track = np.asarray(track, dtype=float).reshape(-1, 2)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(track, axis=0).T))])
    if s[-1] <= spacing_m:
        return track[[0, -1]] if len(track) > 1 else track
    n = int(math.ceil(s[-1] / spacing_m))
    at = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(at, s, track[:, 0]), np.interp(at, s, track[:, 1])])


def _repairs(chain, idx, acc, w, entry_xy, speed, model):
    """Candidate (indices, acceptance) pairs for an entry on the leg toward ``idx[w]``.

    Chain points inserted on that leg (the one nearest the entry, and a few spread along
    it) or on the leg before (the aircraft lines up earlier); the corners at either end of
    the leg moved one or two chain points along, or dropped; their turns started later or
    earlier (acceptance distances scaled)."""
    out = []

    def inserts(lo, hi, most):
        if hi - lo < 2:
            return
        inner = np.arange(lo + 1, hi)
        pick = set(inner[np.unique(np.linspace(0, len(inner) - 1, min(most, len(inner))).round().astype(int))].tolist())
        pick.add(int(inner[np.argmin(np.hypot(*(chain[inner] - entry_xy).T))]))
        for j in sorted(pick):
            out.append((sorted(idx + [int(j)]), acc))

    inserts(idx[w - 1], idx[w], 6)
    if w >= 2:
        inserts(idx[w - 2], idx[w - 1], 3)
    reach = min(model.wp_radius_m, model.l1_distance_m(speed))
    for corner in (w - 1, w):
        if not 1 <= corner < len(idx) - 1:
            continue
        i, lo, hi = idx[corner], idx[corner - 1], idx[corner + 1]
        rest = idx[:corner] + idx[corner + 1:]
        out.append((rest, acc))                                   # dropped
        for step in (-2, -1, 1, 2):                                # moved along the chain
            j = i + step
            if lo < j < hi:
                out.append((sorted(rest + [j]), {**{k: v for k, v in acc.items() if k != i}}))
        now = acc.get(i, 0.0) or reach
        for f in (0.25, 0.5, 1.5, 2.5):                            # its turn started later or earlier
            a = float(min(max(round(now * f), 1.0), MAX_ACCEPTANCE_M))
            if a != acc.get(i, 0.0):
                out.append((idx, {**acc, i: a}))
    return out
