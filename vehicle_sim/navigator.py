"""Route following for N aircraft: the active point, switching, loiter at the end.

A route is a tuple of :class:`NavPoint` (the navigation items of a mission, in ENU, each
with the MAVLink ``seq`` it came from). Per aircraft the navigator is in one of three
states:

``ROUTE``
    Fly toward the active point; when it is *reached* (reported with its ``seq``) the
    next one becomes active. A ``loiter`` point (``NAV_LOITER_UNLIM``) is reached the
    same way and then circled forever.
``LOITER``
    Circle a centre (after the last point, in LOITER mode, at the end of RTL, or with no
    mission: the start point).
``HOLD``
    Keep the current heading (MANUAL mode).

How a point is flown and reached depends on the guidance
(:class:`vehicle_sim.scenario.SimConfig`):

``"pursuit"`` (the paper's)
    The heading command is the bearing to the point (:func:`waypoint_heading`); the
    point is reached inside its acceptance radius.
``"l1"`` (ArduPlane's)
    The aircraft follows the leg from the previous point (for the first leg of a route:
    where the aircraft was when the route was set) to the active one with the L1 law
    (:func:`l1_heading`), its turn rate capped by its bank limit. A waypoint is reached
    inside its acceptance radius, or inside ArduPlane's turn distance for the turn onto
    the next leg (:func:`turn_distance`: the aircraft's waypoint radius, ``WP_RADIUS``,
    at most the L1 distance, scaled by the turn angle over 90 degrees; 90 degrees after
    the last point), so the turn starts early, unless the mission item gives its own acceptance
    distance (``param2 > 0``), which then replaces the turn distance as in ArduPlane's
    ``verify_nav_wp``; or once the aircraft has passed it along the leg
    (:func:`passed_point`). A loiter point is reached inside its acceptance radius or
    when passed. As in ArduPlane's AUTO, a loiter point (and the route's last point, which
    is circled once reached) is flown as a leg only until the aircraft is within
    :data:`~vehicle_sim.guidance.LOITER_CAPTURE_RADII` radii of it, then with ArduPlane's
    loiter law (:func:`~vehicle_sim.guidance.l1_loiter_accel`), which flies every circle
    in this mode: it joins the circle from outside rather than flying over its centre.

Per-aircraft values (the autopilot's parameters, :mod:`vehicle_sim.params`): the waypoint
radius, the loiter radius and direction (``WP_LOITER_RAD``: every circle whose point gives
no radius of its own follows it, also while it is being flown), the forward speed the L1
distance is taken from, the bank limit, and the L1 period and damping. They start at
``config``'s values (the loiter radius at :data:`DEFAULT_LOITER_RADIUS_M`, clockwise) and
are changed with the ``set_*`` methods, which act at once: the active waypoint's turn
distance is recomputed.

The distance checks are one array operation for all aircraft; only the (rare) switches
run per aircraft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .guidance import (
    DEFAULT_LOITER_RADIUS_M,
    LOITER_CAPTURE_RADII,
    l1_distance,
    l1_heading,
    l1_loiter_heading,
    lateral_accel_limit,
    loiter_heading,
    passed_point,
    turn_distance,
    waypoint_heading,
)
from .scenario import SimConfig

__all__ = ["HOLD", "LOITER", "NavPoint", "Navigator", "ROUTE", "Reached"]

ROUTE, LOITER, HOLD = 0, 1, 2


@dataclass(frozen=True)
class NavPoint:
    """One navigation point.

    Parameters
    ----------
    x, y : float
        ENU position (m).
    seq : int
        Mission item sequence number it came from (``-1``: not a mission item, never
        reported as reached).
    acceptance_m : float
        Reached within this distance (m), > 0.
    acceptance_given : bool
        The mission item set ``acceptance_m`` (MAVLink ``param2 > 0``). With L1 guidance
        it then replaces the turn distance, as in ArduPlane's ``verify_nav_wp``; otherwise
        the turn distance applies (``acceptance_m`` is the default then).
    loiter : bool
        Circle here once reached (``NAV_LOITER_UNLIM``) instead of moving on.
    loiter_radius_m : float, optional
        Radius of that circle, and of the loiter after the last point (m), > 0; None (the
        default): the aircraft's loiter radius and direction (``WP_LOITER_RAD``), followed
        while it circles.
    direction : int
        ``+1`` clockwise, ``-1`` counter-clockwise; only with a ``loiter_radius_m``.
    alt_m : float, optional
        Altitude to fly toward this point and while circling it (m above the origin);
        None keeps the altitude commanded before.
    land : bool
        A ``NAV_LAND`` point: flown as the leg to it, never reached or circled here; the
        world lands the aircraft on it (:mod:`vehicle_sim.landing`) once it is active.
    """

    x: float
    y: float
    seq: int = -1
    acceptance_m: float = 50.0
    acceptance_given: bool = False
    loiter: bool = False
    loiter_radius_m: float | None = None
    direction: int = 1
    alt_m: float | None = None
    land: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x) and math.isfinite(self.y)):
            raise ValueError("NavPoint position must be finite")
        if self.alt_m is not None and not math.isfinite(self.alt_m):
            raise ValueError("alt_m must be finite")
        if not self.acceptance_m > 0:
            raise ValueError("acceptance_m must be > 0")
        if self.loiter_radius_m is not None and not self.loiter_radius_m > 0:
            raise ValueError("loiter_radius_m must be > 0")
        if self.direction not in (1, -1):
            raise ValueError("direction must be +1 or -1")
        if self.land and self.loiter:
            raise ValueError("a point is either a land point or a loiter point")


@dataclass(frozen=True)
class Reached:
    """Aircraft ``agent`` reached mission item ``seq`` at simulated time ``t`` (s).

    ``takeoff``: the item is a NAV_TAKEOFF flown from the ground (:mod:`vehicle_sim.ground`),
    reached at its altitude; the navigator's route has not moved on (the MAVLink layer
    sets the next item).
    """

    agent: int
    seq: int
    t: float
    takeoff: bool = False


class Navigator:
    """Guidance state of N aircraft.

    Parameters
    ----------
    start_xy : ndarray (N, 2)
        Launch points (ENU m); each aircraft starts circling its own.
    config : SimConfig, optional
        Waypoint guidance; default the paper's pure pursuit.
    speed : array_like (N,), optional
        Forward speeds (m/s), for the L1 distance of the turn distance; needed with L1
        guidance.
    bank_limit_deg : array_like (N,), optional
        Bank limits (deg): L1 guidance caps the lateral acceleration at ``g tan(bank)``
        (:attr:`accel_limit`); needed with L1 guidance (pure pursuit has no bank limit).
    rate_gain : float, optional
        The heading loop's steady heading rate per radian of held heading error (1/s,
        :func:`vehicle_sim.guidance.heading_rate_gain`); needed with L1 guidance.
    """

    def __init__(self, start_xy: np.ndarray, *, config: SimConfig | None = None, speed=None,
                 bank_limit_deg=None, rate_gain: float | None = None) -> None:
        start_xy = np.asarray(start_xy, dtype=float).reshape(-1, 2)
        n = start_xy.shape[0]
        self.config = SimConfig() if config is None else config
        self.mode = np.full(n, LOITER, dtype=np.int8)
        self.point = start_xy.copy()          # active point (ROUTE) or circle centre (LOITER)
        self.prev = start_xy.copy()           # start of the active leg (L1 guidance)
        self.accept = np.full(n, 50.0)        # distance within which the active point is reached
        self.loiter_param = np.full(n, DEFAULT_LOITER_RADIUS_M)  # WP_LOITER_RAD (m, < 0 counter-clockwise)
        self.radius = np.full(n, DEFAULT_LOITER_RADIUS_M)       # the circle flown (LOITER) or next (ROUTE)
        self.direction = np.ones(n)
        self._param_circle = np.ones(n, dtype=bool)             # that circle follows loiter_param
        self._circle_next = np.zeros(n, dtype=bool)             # ROUTE: the active point is circled once reached
        c = self.config
        self.wp_radius = np.full(n, float(c.wp_radius_m))      # WP_RADIUS (m)
        self.l1_period = np.full(n, float(c.l1_period_s))      # NAVL1_PERIOD (s)
        self.l1_damping = np.full(n, float(c.l1_damping))      # NAVL1_DAMPING
        self.hold_heading = np.zeros(n)
        self.routes: list[tuple[NavPoint, ...]] = [() for _ in range(n)]
        self.index = np.zeros(n, dtype=np.int64)  # active index into routes[i]
        self.alt_cmd = np.full(n, np.nan)         # commanded altitude; NaN: none yet
        self.complete = np.zeros(n, dtype=bool)   # the route's last point was reached
        self._last_xy = start_xy.copy()           # positions at the last update
        #: Aircraft whose active point became a land point, in order, for the world to land.
        self.land_pending: list[int] = []
        self.speed = None if speed is None else np.broadcast_to(np.asarray(speed, dtype=float), (n,)).copy()
        self.accel_limit = None if bank_limit_deg is None else lateral_accel_limit(
            np.broadcast_to(np.asarray(bank_limit_deg, dtype=float), (n,)))
        if self.config.l1:
            if speed is None or bank_limit_deg is None or rate_gain is None:
                raise ValueError("L1 guidance needs speed, bank_limit_deg and rate_gain")
            if not rate_gain > 0:
                raise ValueError("rate_gain must be > 0")
            self.rate_gain = float(rate_gain)

    @property
    def n(self) -> int:
        return self.point.shape[0]

    # -- commands ------------------------------------------------------------------------
    def set_route(self, i: int, route: tuple[NavPoint, ...], *, index: int = 0, from_xy=None) -> None:
        """Fly ``route`` from ``route[index]`` (the index is clamped into the route).

        An empty route loiters where the aircraft's current circle centre or point is.
        ``from_xy`` (ENU m) is where the aircraft is, the start of the first leg with L1
        guidance (default: its position at the last :meth:`update`).
        """
        route = tuple(route)
        self.routes[i] = route
        if not route:
            self.complete[i] = True
            keep = None if self._param_circle[i] else float(self.radius[i])
            self._loiter_at(i, self.point[i], keep, int(self.direction[i]))
            return
        index = min(max(int(index), 0), len(route) - 1)
        self.index[i] = index
        self.complete[i] = False
        here = self._last_xy[i] if from_xy is None else np.asarray(from_xy, dtype=float)
        self._last_xy[i] = here
        self._activate(i, prev=here)

    def loiter(self, i: int, centre, *, radius_m: float | None = None, direction: int = 1) -> None:
        """Circle ``centre`` (ENU m): ``radius_m`` (m) in ``direction`` (+1 clockwise), or by
        default the aircraft's loiter radius and direction (:meth:`set_loiter_radius`)."""
        self._loiter_at(i, centre, radius_m, direction)

    def hold(self, i: int, heading: float) -> None:
        """Keep flying ``heading`` (rad)."""
        self.mode[i] = HOLD
        self.hold_heading[i] = heading

    # -- per-aircraft values (the autopilot's parameters) ----------------------------------
    def set_loiter_radius(self, i: int, radius_m: float) -> None:
        """``WP_LOITER_RAD`` of aircraft ``i`` (m; negative: counter-clockwise): the circle it
        flies now follows at once if it has no radius of its own. A radius the airframe
        cannot hold is widened as every circle is (:func:`loiter_heading`)."""
        self.loiter_param[i] = float(radius_m)
        if self._param_circle[i]:
            self.radius[i], self.direction[i] = _signed_circle(radius_m)

    def set_wp_radius(self, i: int, radius_m: float) -> None:
        """``WP_RADIUS`` of aircraft ``i`` (m, >= 0): the turn distance of L1 guidance."""
        self.wp_radius[i] = float(radius_m)
        self._refresh_turn(i)

    def set_speed(self, i: int, speed: float) -> None:
        """The forward speed (m/s, > 0) the L1 distance of aircraft ``i`` is taken from."""
        if self.speed is not None:
            self.speed[i] = float(speed)
        self._refresh_turn(i)

    def set_bank_limit(self, i: int, bank_limit_deg: float) -> None:
        """``ROLL_LIMIT_DEG`` of aircraft ``i``: its L1 lateral acceleration cap ``g tan(bank)``."""
        if self.accel_limit is not None:
            self.accel_limit[i] = float(lateral_accel_limit(float(bank_limit_deg)))

    def set_l1(self, i: int, *, period_s: float | None = None, damping: float | None = None) -> None:
        """``NAVL1_PERIOD`` (s) and ``NAVL1_DAMPING`` of aircraft ``i`` (None: unchanged)."""
        if period_s is not None:
            self.l1_period[i] = float(period_s)
        if damping is not None:
            self.l1_damping[i] = float(damping)
        self._refresh_turn(i)

    def current_seq(self, i: int) -> int:
        """``seq`` of the active route point of aircraft ``i`` (-1 without a route)."""
        route = self.routes[i]
        if not route:
            return -1
        return route[int(self.index[i])].seq

    # -- stepping ------------------------------------------------------------------------
    def update(self, xy: np.ndarray, t: float, *, active: np.ndarray | None = None) -> list[Reached]:
        """Switch points for the aircraft that reached theirs.

        Parameters
        ----------
        xy : ndarray (N, 2)
            Current positions (ENU m).
        t : float
            Simulated time (s), stamped on the events.
        active : ndarray of bool (N,), optional
            Aircraft to consider (dead ones are skipped).

        Returns
        -------
        list of Reached
            In the order they happened (by aircraft index within one step).
        """
        self._last_xy[...] = xy
        d = xy - self.point
        route = self.mode == ROUTE
        inside = route & (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= self.accept * self.accept)
        if self.config.l1:
            inside |= route & passed_point(xy, self.prev, self.point)
        if active is not None:
            inside &= active
        if not inside.any():
            return []
        events = []
        for i in np.flatnonzero(inside):
            i = int(i)
            p = self.routes[i][int(self.index[i])]
            if p.seq >= 0:
                events.append(Reached(agent=i, seq=p.seq, t=t))
            if p.loiter:
                self.complete[i] = self.index[i] == len(self.routes[i]) - 1
                self._loiter_at(i, (p.x, p.y), p.loiter_radius_m, p.direction)
            elif self.index[i] + 1 < len(self.routes[i]):
                self.index[i] += 1
                self._activate(i, prev=(p.x, p.y))
            else:
                # A fixed-wing cannot stop: after the last point it circles it.
                self.complete[i] = True
                self._loiter_at(i, (p.x, p.y), p.loiter_radius_m, p.direction)
        return events

    def headings(self, xy: np.ndarray, speed: np.ndarray, current_heading: np.ndarray, *, lag_s: float,
                 velocity: np.ndarray | None = None) -> np.ndarray:
        """Heading commands (N,) (rad, cw from north) for the current modes.

        Parameters
        ----------
        xy : ndarray (N, 2)
            Positions (ENU m).
        speed : ndarray (N,)
            Forward speeds (m/s), for the loiter feed-forward.
        current_heading : ndarray (N,)
            Headings (rad, cw from north).
        lag_s : float
            Ramp lag of the heading loop (s), for the loiter feed-forward.
        velocity : ndarray (N, 2), optional
            Ground velocities (ENU m/s); needed with L1 guidance.
        """
        if self.config.l1:
            if velocity is None:
                raise ValueError("L1 guidance needs the ground velocities")
            out = l1_heading(xy, velocity, current_heading, self.prev, self.point, period_s=self.l1_period,
                             damping=self.l1_damping, accel_limit=self.accel_limit, rate_gain=self.rate_gain)
            # ArduPlane's loiter law: on the circle, and toward a loiter point once within a few radii.
            d = xy - self.point
            near = (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) <= (LOITER_CAPTURE_RADII * self.radius) ** 2
            circ = (self.mode == LOITER) | ((self.mode == ROUTE) & self._circle_next & near)
            if circ.any():
                out = np.where(circ, l1_loiter_heading(xy, velocity, current_heading, self.point, self.radius,
                                                       self.direction, period_s=self.l1_period,
                                                       damping=self.l1_damping, accel_limit=self.accel_limit,
                                                       rate_gain=self.rate_gain), out)
        else:
            out = waypoint_heading(xy, self.point)
        loit = (self.mode == LOITER) & (not self.config.l1)
        if loit.any():
            out = np.where(loit, loiter_heading(xy, self.point, self.radius, self.direction,
                                                speed=speed, lag_s=lag_s), out)
        hold = self.mode == HOLD
        if hold.any():
            out = np.where(hold, self.hold_heading, out)
        return out

    # -- internals -----------------------------------------------------------------------
    def _activate(self, i: int, *, prev) -> None:
        k = int(self.index[i])
        p = self.routes[i][k]
        if p.alt_m is not None:
            self.alt_cmd[i] = p.alt_m
        self.mode[i] = ROUTE
        self.point[i] = (p.x, p.y)
        self.prev[i] = prev
        self.accept[i] = p.acceptance_m
        self._set_circle(i, p.loiter_radius_m, p.direction)
        # A land point is flown as a leg to the end, never joined as a circle.
        self._circle_next[i] = (p.loiter or k == len(self.routes[i]) - 1) and not p.land
        if p.land:
            self.land_pending.append(i)
        if self.config.l1:
            self._start_leg(i, p, k)

    def _start_leg(self, i: int, p: NavPoint, k: int) -> None:
        """L1 guidance: the leg's start, and the point's acceptance distance."""
        here = self._last_xy[i:i + 1]
        # ArduPlane's set_next_WP: already past the new point's finish line seen from the
        # old one, the leg starts where the aircraft is (else it would count as passed now).
        if passed_point(here, self.prev[i:i + 1], self.point[i:i + 1])[0]:
            self.prev[i] = here[0]
        self._refresh_turn(i)

    def _refresh_turn(self, i: int) -> None:
        """L1 guidance: the active waypoint's acceptance distance, ArduPlane's turn distance
        from this aircraft's waypoint radius, speed and L1 values (its verify_nav_wp takes
        them afresh every loop), unless the item gives its own or it is a loiter point."""
        if not self.config.l1 or self.mode[i] != ROUTE:
            return
        k = int(self.index[i])
        route = self.routes[i]
        p = route[k]
        if p.loiter or p.acceptance_given:
            return
        nxt = route[k + 1] if k + 1 < len(route) else None
        l1 = l1_distance(self.speed[i], period_s=self.l1_period[i], damping=self.l1_damping[i])
        self.accept[i] = float(turn_distance(self.wp_radius[i], _turn_angle(self.prev[i], p, nxt), l1))

    def _set_circle(self, i: int, radius_m: float | None, direction: int) -> None:
        """The circle's radius and direction: given, or the aircraft's (followed)."""
        if radius_m is None:
            self._param_circle[i] = True
            self.radius[i], self.direction[i] = _signed_circle(self.loiter_param[i])
        else:
            self._param_circle[i] = False
            self.radius[i], self.direction[i] = float(radius_m), float(direction)

    def _loiter_at(self, i: int, centre, radius_m: float | None, direction: int) -> None:
        self.mode[i] = LOITER
        self.point[i] = np.asarray(centre, dtype=float)
        self._set_circle(i, radius_m, direction)


def _signed_circle(radius_m: float) -> tuple[float, float]:
    """``WP_LOITER_RAD``'s radius (m) and direction (+1 clockwise; negative is counter-clockwise)."""
    r = float(radius_m)
    return abs(r), (-1.0 if r < 0 else 1.0)


def _turn_angle(prev: np.ndarray, p: NavPoint, nxt: NavPoint | None) -> float:
    """Heading change (rad) from the leg ``prev -> p`` to ``p -> nxt``; 90 deg when either leg
    has no direction or there is no next point (ArduPlane's ``setup_turn_angle``)."""
    if nxt is None:
        return 0.5 * math.pi
    a = (p.x - float(prev[0]), p.y - float(prev[1]))
    b = (nxt.x - p.x, nxt.y - p.y)
    if math.hypot(*a) < 1.0 or math.hypot(*b) < 1.0:
        return 0.5 * math.pi
    d = math.atan2(b[0], b[1]) - math.atan2(a[0], a[1])
    return math.atan2(math.sin(d), math.cos(d))
