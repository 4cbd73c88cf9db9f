"""The simulated world in lockstep: aircraft, targets, sensor, faults, safety truth.

No sockets, no clocks: a caller advances simulated time with :meth:`World.step` or
:meth:`World.run_until`, sets missions directly, and reads state arrays. The networked
simulator (:mod:`vehicle_sim.runtime`) and the GCS's offline runner both drive this one
class, so both fly the same dynamics. For a given scenario and seed every run is
identical. The waypoint guidance (pure pursuit or L1) is the scenario's ``[sim]``
(:class:`vehicle_sim.scenario.SimConfig`); each aircraft is launched at the altitude of
its altitude layer (:func:`planner.mission.agent_altitudes`).

Each aircraft has its autopilot's parameters (:class:`vehicle_sim.params.ParameterStore`,
ArduPlane's names; defaults from the scenario, then its ``[[sim.vehicle_params]]``
overrides): :meth:`World.set_parameter` stores one and applies it to that aircraft at once
(:data:`APPLIED`), :meth:`World.parameters` reads them all. With no overrides the defaults
are the scenario's own values, so the aircraft fly as the scenario says.

Random streams are spawned from ``numpy.random.SeedSequence(seed)`` in a fixed order:
``[targets, sensor, links]``, so e.g. adding packet loss does not change the sensor's
noise.
"""

from __future__ import annotations

import math

import numpy as np

from planner.grid import build_occupancy
from planner.mission import agent_altitudes
from planner.radar import RadarGeometry

from .aircraft import Fleet
from .guidance import heading_rate_gain
from .lqr import HeadingLoop
from .navigator import HOLD, LOITER, ROUTE, Navigator, NavPoint, Reached
from .params import ParameterStore, SetResult, effective_airspeed
from .safety import SafetyMonitor
from .scenario import SimScenario
from .sensor import Scan, radar_scan, scan
from .targets import TargetSet

__all__ = ["APPLIED", "AT_RTL", "BASE_DT", "World"]

#: The simulation step (s): the paper's 100 Hz.
BASE_DT = 0.01

#: Parameters a change of which acts on the aircraft at once.
APPLIED = frozenset({"AIRSPEED_CRUISE", "AIRSPEED_MAX", "AIRSPEED_MIN", "NAVL1_DAMPING", "NAVL1_PERIOD",
                     "ROLL_LIMIT_DEG", "WP_LOITER_RAD", "WP_RADIUS"})
#: Parameters read when RTL starts (the mode or a mission's NAV_RETURN_TO_LAUNCH); every
#: other parameter is stored and reported only.
AT_RTL = frozenset({"RTL_ALTITUDE", "RTL_RADIUS"})


class World:
    """Lockstep world.

    Parameters
    ----------
    scenario : SimScenario
    seed : int, optional
        Overrides ``scenario.run.seed``.
    design : {"paper", "dlqr"}
        Heading-loop discretisation (:class:`vehicle_sim.lqr.HeadingLoop`).
    sensor : bool
        Produce scans (off for benchmarks of the dynamics alone).

    Attributes
    ----------
    fleet : Fleet
    targets : TargetSet
    navigator : Navigator
        Flies ``scenario.sim``'s guidance, each agent at its ``ROLL_LIMIT_DEG``.
    params : list of ParameterStore
        Each aircraft's autopilot parameters (change them with :meth:`set_parameter`).
    l1 : bool
        Whether that guidance is L1 (it needs the ground velocities each step).
    safety : SafetyMonitor
    grid : planner.grid.OccupancyGrid
    rng_links : numpy.random.Generator
        The packet-loss stream, for the MAVLink layer.
    """

    def __init__(self, scenario: SimScenario, *, seed: int | None = None, design: str = "paper",
                 sensor: bool = True) -> None:
        self.scenario = scenario
        self.seed = scenario.run.seed if seed is None else int(seed)
        ss = np.random.SeedSequence(self.seed)
        rng_targets, rng_sensor, rng_links = (np.random.default_rng(s) for s in ss.spawn(3))
        self.rng_sensor = rng_sensor
        self.rng_links = rng_links
        m = scenario.mission
        self.bounds = m.area.bounds_m
        agents = m.agents
        self.start_xy = np.array([[a.x, a.y] for a in agents], dtype=float)
        # The autopilots' storage: without overrides the speed and bank limit are the agents'.
        self.params = [ParameterStore.for_agent(scenario, i) for i in range(len(agents))]
        # Launched in its altitude layer, so no two agents share an altitude while climbing.
        start_alt = agent_altitudes(m, scenario.planner)
        self.fleet = Fleet(self.start_xy, [a.heading_rad for a in agents],
                           [effective_airspeed(p.values()) for p in self.params], start_alt,
                           loop=HeadingLoop(BASE_DT, design))
        self.targets = TargetSet(m.targets, self.bounds, rng=rng_targets)
        self.l1 = scenario.sim.l1
        self.navigator = Navigator(self.start_xy, config=scenario.sim, speed=self.fleet.speed,
                                   bank_limit_deg=[p.get("ROLL_LIMIT_DEG") for p in self.params],
                                   rate_gain=heading_rate_gain(self.fleet.loop))
        for i, p in enumerate(self.params):
            self.navigator.set_wp_radius(i, p.get("WP_RADIUS"))
            self.navigator.set_l1(i, period_s=p.get("NAVL1_PERIOD"), damping=p.get("NAVL1_DAMPING"))
            self.navigator.set_loiter_radius(i, p.get("WP_LOITER_RAD"))
        self.grid = build_occupancy(m)
        self.acceptance_m = scenario.planner.acceptance_radius_m
        self.safety = SafetyMonitor(self.grid, len(agents), len(m.targets),
                                    arrival_radius_m=self.acceptance_m, start_xy=self.start_xy,
                                    agent_alt=start_alt.copy(),
                                    min_separation_m=scenario.planner.min_separation_m)
        self.n_steps = 0
        self.sensor_on = sensor
        self._scan_period_steps = 1.0 / (scenario.sensor.rate_hz * BASE_DT)
        self.radar = (RadarGeometry(scenario.sensor.radar, m.area.origin) if scenario.sensor.kind == "radar"
                      else None)
        self._next_scan = 0
        self._scans: list[Scan] = []
        self._truths: list[dict] = []
        self._reached: list[Reached] = []
        self._kills = sorted(scenario.faults.kills, key=lambda k: k.t)
        self.killed_at: dict[int, float] = {}
        # Autopilot reboots: (time, agent, "off" | "on"), in time order.
        self._reboots = sorted([(r.t, r.agent, "off") for r in scenario.faults.reboots]
                               + [(r.t + r.down_s, r.agent, "on") for r in scenario.faults.reboots])
        self._booted: list[int] = []
        self._lag = self.fleet.loop.ramp_lag_s
        self._apply_kills()
        self._maybe_scan()

    # -- time ----------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time (s), an exact multiple of :data:`BASE_DT`."""
        return self.n_steps * BASE_DT

    @property
    def n_agents(self) -> int:
        return self.fleet.n

    @property
    def n_targets(self) -> int:
        return self.targets.m

    def step(self, dt: float = BASE_DT) -> list[Reached]:
        """Advance by ``dt`` (s), rounded to whole 100 Hz steps (at least one).

        Returns
        -------
        list of Reached
            Mission points reached during this call, in order.
        """
        n = max(1, int(round(dt / BASE_DT)))
        return self._advance(n)

    def run_until(self, t: float) -> list[Reached]:
        """Advance until simulated time ``t`` (s) (no-op if already there)."""
        n = int(math.floor(t / BASE_DT + 1e-9)) - self.n_steps
        return self._advance(n) if n > 0 else []

    def _advance(self, n: int) -> list[Reached]:
        events: list[Reached] = []
        f, nav = self.fleet, self.navigator
        for _ in range(n):
            t0 = self.t
            self.targets.step(t0, BASE_DT)
            psi_des = nav.headings(f.xy, f.speed, f.heading, lag_s=self._lag,
                                   velocity=f.ground_velocity() if self.l1 else None)
            f.alt_cmd = np.where(np.isnan(nav.alt_cmd), f.alt_cmd, nav.alt_cmd)
            f.step(psi_des)
            self.n_steps += 1
            t = self.t
            events.extend(nav.update(f.xy, t, active=f.alive))
            self.safety.update(t, f.xy, f.alive, self.targets.xy, self.targets.alive(t), agent_alt=f.alt)
            if self._kills:
                self._apply_kills()
            if self._reboots:
                self._apply_reboots()
            self._maybe_scan()
        self._reached.extend(events)
        return events

    def _apply_kills(self) -> None:
        while self._kills and self._kills[0].t <= self.t + 1e-9:
            self.kill(self._kills.pop(0).agent)

    def _apply_reboots(self) -> None:
        # Off: no guidance, the aircraft keeps its heading and speed. On: the fresh
        # autopilot circles where it is (LOITER); the MAVLink layer drains drain_booted().
        while self._reboots and self._reboots[0][0] <= self.t + 1e-9:
            _, i, what = self._reboots.pop(0)
            if not self.fleet.alive[i]:
                continue
            if what == "off":
                self.hold_heading(i)
            else:
                self.loiter(i)
                self._booted.append(i)

    def drain_booted(self) -> list[int]:
        """Agents whose autopilot came back from a reboot since the last call, in order."""
        out, self._booted = self._booted, []
        return out

    def _maybe_scan(self) -> None:
        if not self.sensor_on:
            return
        while self.n_steps >= self._next_scan * self._scan_period_steps - 1e-6:
            k = self._next_scan
            self._next_scan += 1
            t = self.t
            alive_t = self.targets.alive(t)
            objs = np.concatenate([self.fleet.xy[self.fleet.alive], self.targets.xy[alive_t]])
            if self.radar is None:
                self._scans.append(scan(objs, self.scenario.sensor, self.bounds, rng=self.rng_sensor, seq=k, t=t))
            else:
                # Targets move on the mission plane; agents fly at their altitude.
                z = np.concatenate([self.fleet.alt[self.fleet.alive], np.zeros(int(np.sum(alive_t)))])
                self._scans.append(radar_scan(np.column_stack([objs, z]), self.scenario.sensor, self.bounds,
                                              self.radar, rng=self.rng_sensor, seq=k, t=t))
            # The truth at the instant of the scan, for evaluation beside the feed.
            self._truths.append(self._snapshot())

    # -- missions and modes (what the MAVLink layer or the offline runner calls) ---------
    def set_route(self, i: int, route: tuple[NavPoint, ...], *, index: int = 0) -> None:
        """Fly ``route`` (a tuple of :class:`NavPoint`) from ``route[index]``; with L1
        guidance the first leg starts where the aircraft is now."""
        self.navigator.set_route(i, route, index=index, from_xy=self.fleet.xy[i])

    def set_mission(self, i: int, waypoints, *, acceptance_m: float | None = None,
                    loiter_radius_m: float | None = None, alt_m: float | None = None) -> None:
        """Fly through ``waypoints`` (K, 2) (ENU m), then circle the last one (at
        ``loiter_radius_m``, default the aircraft's ``WP_LOITER_RAD``), at ``alt_m`` (m
        above the origin; default: the altitude commanded before).

        Waypoint ``k`` is reported as reached with ``seq = k + 1`` (item 0 is home, as in
        a MAVLink mission).
        """
        wps = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        # As a mission item's param2: > 0 is the waypoint's acceptance distance (with L1
        # guidance it replaces the turn distance, as in ArduPlane); 0 or None leaves the default.
        given = np.zeros(len(wps)) if acceptance_m is None else np.broadcast_to(
            np.asarray(acceptance_m, dtype=float), (len(wps),))
        route = tuple(NavPoint(float(x), float(y), seq=k + 1,
                               acceptance_m=float(given[k]) if given[k] > 0 else self.acceptance_m,
                               acceptance_given=bool(given[k] > 0), loiter_radius_m=loiter_radius_m,
                               alt_m=None if alt_m is None else float(alt_m))
                      for k, (x, y) in enumerate(wps))
        self.set_route(i, route)

    def loiter(self, i: int, centre=None, *, radius_m: float | None = None) -> None:
        """Circle ``centre`` (ENU m; default: where the aircraft is), at ``radius_m``
        (clockwise) or by default the aircraft's ``WP_LOITER_RAD`` (followed when it changes)."""
        self.navigator.loiter(i, self.fleet.xy[i].copy() if centre is None else centre, radius_m=radius_m)

    def return_to_launch(self, i: int, *, home=None) -> None:
        """Fly to ``home`` (default the launch point) and circle it (:meth:`rtl_point`)."""
        home = self.start_xy[i] if home is None else home
        self.set_route(i, (self.rtl_point(i, home),))

    def rtl_point(self, i: int, home, *, seq: int = -1) -> NavPoint:
        """Where RTL takes aircraft ``i``: circling ``home`` (ENU m) at ``RTL_RADIUS`` (0: at
        ``WP_LOITER_RAD``), at ``RTL_ALTITUDE`` above home (<= 0: the altitude it has),
        both read now (ArduPlane reads RTL_ALTITUDE when RTL starts). ``seq`` is the
        mission item's (-1: the RTL mode)."""
        p = self.params[i]
        r, alt = p.get("RTL_RADIUS"), p.get("RTL_ALTITUDE")
        return NavPoint(float(home[0]), float(home[1]), seq=seq, acceptance_m=self.acceptance_m, loiter=True,
                        loiter_radius_m=abs(r) if r else None, direction=-1 if r < 0 else 1,
                        alt_m=alt if alt > 0 else None)

    # -- parameters ----------------------------------------------------------------------
    def set_parameter(self, i: int, name: str, value) -> SetResult:
        """Store parameter ``name`` of aircraft ``i`` and, if accepted, apply it at once.

        Returns
        -------
        SetResult
            ``(accepted, stored_value, reason)`` (:meth:`ParameterStore.set`).

        Raises
        ------
        KeyError
            ``name`` is not a parameter.
        """
        got = self.params[i].set(name, value)
        if got.accepted and name in APPLIED:
            self._apply_parameter(i, name)
        return got

    def parameters(self) -> list[dict[str, float]]:
        """Per aircraft, name -> value as the MAVLink server reports it (``PARAM_VALUE``'s
        single-precision value; an integer parameter's is the integer)."""
        return [p.wire_values() for p in self.params]

    def _apply_parameter(self, i: int, name: str) -> None:
        p, nav = self.params[i], self.navigator
        if name == "WP_RADIUS":
            nav.set_wp_radius(i, p.get(name))
        elif name == "WP_LOITER_RAD":
            nav.set_loiter_radius(i, p.get(name))
        elif name.startswith("AIRSPEED_"):
            # No longitudinal dynamics: the forward speed steps to the new demand.
            u = effective_airspeed({k: p.get(k) for k in ("AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX")})
            self.fleet.speed[i] = u
            nav.set_speed(i, u)
        elif name == "ROLL_LIMIT_DEG":
            nav.set_bank_limit(i, p.get(name))
        elif name == "NAVL1_PERIOD":
            nav.set_l1(i, period_s=p.get(name))
        elif name == "NAVL1_DAMPING":
            nav.set_l1(i, damping=p.get(name))

    def hold_heading(self, i: int) -> None:
        """Keep the current heading (MANUAL)."""
        self.navigator.hold(i, float(self.fleet.heading[i]))

    def kill(self, i: int) -> None:
        """Agent ``i`` dies: frozen, no longer seen by the sensor or checked for safety."""
        if self.fleet.alive[i]:
            self.fleet.alive[i] = False
            self.killed_at[i] = self.t

    # -- outputs -------------------------------------------------------------------------
    def drain_scans(self) -> list[Scan]:
        """Scans produced since the last call, oldest first."""
        out, self._scans = self._scans, []
        return out

    def drain_truth(self) -> list[dict]:
        """:meth:`truth_record` taken at each scan since the last call (one per scan)."""
        out, self._truths = self._truths, []
        return [_truth_dict(snap) for snap in out]

    def drain_reached(self) -> list[Reached]:
        """Reached events since the last call (the same ones ``step`` returned)."""
        out, self._reached = self._reached, []
        return out

    @property
    def agent_xy(self) -> np.ndarray:
        """Agent positions (N, 2) (ENU m); a view, do not modify."""
        return self.fleet.xy

    @property
    def agent_heading(self) -> np.ndarray:
        """Agent headings (N,) (rad, cw from north, in (-pi, pi])."""
        return self.fleet.heading

    @property
    def agent_velocity(self) -> np.ndarray:
        """Agent ground velocities (N, 2) (m/s)."""
        v = self.fleet.ground_velocity()
        v[~self.fleet.alive] = 0.0
        return v

    @property
    def agent_alive(self) -> np.ndarray:
        return self.fleet.alive

    @property
    def target_xy(self) -> np.ndarray:
        """Target positions (M, 2) (ENU m)."""
        return self.targets.xy

    @property
    def target_velocity(self) -> np.ndarray:
        """Target velocities (M, 2) (m/s)."""
        return self.targets.vel

    @property
    def target_alive(self) -> np.ndarray:
        """Targets alive now (M,)."""
        return self.targets.alive(self.t)

    def truth_record(self) -> dict:
        """The true state now, as one ``truth.jsonl`` line (JSON-ready).

        ``{"t": s, "agents": [{"id": i, "sysid": i+1, "x", "y", "alt", "heading_deg",
        "vx", "vy", "bank_deg", "alive", "mode", "wp_seq"}], "targets": [{"id": j, "x", "y",
        "vx", "vy", "alive"}]}`` in ENU metres and m/s.
        """
        return _truth_dict(self._snapshot())

    def _snapshot(self) -> tuple:
        """Compact copy of the true state (arrays), turned into a dict only when drained:
        a long run that never drains its truth keeps kilobytes per scan, not dicts."""
        f, nav = self.fleet, self.navigator
        seqs = np.array([nav.current_seq(i) for i in range(f.n)], dtype=np.int64)
        return (self.t, f.xy.copy(), f.alt.copy(), f.heading.copy(), self.agent_velocity, f.lat[:, 3].copy(),
                f.alive.copy(), nav.mode.copy(), seqs, self.targets.xy.copy(), self.targets.vel.copy(),
                self.target_alive.copy())

    def safety_summary(self) -> dict:
        """Safety truth (JSON-ready): the :class:`SafetyMonitor` matrices plus, per agent,
        the target nearest the last point of its route (its assignment) with the minimum
        distance to it and the arrival time."""
        out = self.safety.summary()
        assigned = []
        for i in range(self.n_agents):
            route = self.navigator.routes[i]
            if not route or self.n_targets == 0:
                assigned.append(None)
                continue
            end = np.array([route[-1].x, route[-1].y])
            j = int(np.argmin(np.hypot(*(self.targets.xy - end).T)))
            md = self.safety.min_dist[i, j]
            ta = self.safety.t_arrival[i, j]
            assigned.append({"agent": i, "target": j,
                             "min_dist_m": round(float(md), 3) if np.isfinite(md) else None,
                             "t_arrival_s": round(float(ta), 3) if np.isfinite(ta) else None})
        out["assigned"] = assigned
        out["killed_at_s"] = {str(k): v for k, v in self.killed_at.items()}
        return out


_MODE_NAMES = {ROUTE: "route", LOITER: "loiter", HOLD: "hold"}


def _truth_dict(snap: tuple) -> dict:
    t, xy, alt, heading, vel, bank, alive, mode, seqs, txy, tvel, talive = snap
    agents = [{
        "id": i, "sysid": i + 1,
        "x": round(float(xy[i, 0]), 3), "y": round(float(xy[i, 1]), 3), "alt": float(alt[i]),
        "heading_deg": round(math.degrees(float(heading[i])) % 360.0, 3),
        "vx": round(float(vel[i, 0]), 3), "vy": round(float(vel[i, 1]), 3),
        "bank_deg": round(math.degrees(float(bank[i])), 3),
        "alive": bool(alive[i]), "mode": _MODE_NAMES[int(mode[i])], "wp_seq": int(seqs[i]),
    } for i in range(xy.shape[0])]
    targets = [{
        "id": j, "x": round(float(txy[j, 0]), 3), "y": round(float(txy[j, 1]), 3),
        "vx": round(float(tvel[j, 0]), 3), "vy": round(float(tvel[j, 1]), 3), "alive": bool(talive[j]),
    } for j in range(txy.shape[0])]
    return {"t": round(t, 6), "agents": agents, "targets": targets}
