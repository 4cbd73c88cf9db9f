"""The simulated world in lockstep: aircraft, targets, sensor, faults, safety truth.

No sockets, no clocks: a caller advances simulated time with :meth:`World.step` or
:meth:`World.run_until`, sets missions directly, and reads state arrays. The networked
simulator (:mod:`vehicle_sim.runtime`) and the GCS's offline runner both drive this one
class, so both fly the same dynamics. For a given scenario and seed every run is
identical. The waypoint guidance (pure pursuit or L1) is the scenario's ``[sim]``
(:class:`vehicle_sim.scenario.SimConfig`); each aircraft is launched at the altitude of
its altitude layer (:func:`planner.mission.agent_altitudes`), or, with ``[[sim.agents]]
on_ground = true``, parked on the ground at its launch point until it is armed
(:meth:`World.arm`) and takes off (:meth:`World.takeoff`; :mod:`vehicle_sim.ground`).

Each aircraft has its autopilot's parameters (:class:`vehicle_sim.params.ParameterStore`,
ArduPlane's names; defaults from the scenario, then its ``[[sim.vehicle_params]]``
overrides): :meth:`World.set_parameter` stores one and applies it to that aircraft at once
(:data:`APPLIED`), :meth:`World.parameters` reads them all. With no overrides the defaults
are the scenario's own values, so the aircraft fly as the scenario says.

What the autopilots decide by themselves (:class:`vehicle_sim.autopilot.AutopilotMonitor`:
fence breaches, battery failsafes, the pilot's mode switch of a ``mode_change`` fault) is
decided here at the step it happens and handed to the aircraft's MAVLink vehicle when one is
attached (:meth:`World.attach_autopilot`), which reports it and switches its mode;
otherwise the world flies the mode itself (:meth:`World.fly_mode`). Each decision is in the
safety record. With no fence enabled, no failsafe threshold and no such fault, nothing of
it touches the flight.

Pop-up obstacles (``[faults]`` events of kind ``obstacle``) replace :attr:`World.grid` at
their time with a grid that has their cells blocked too (a new object: a grid handed out
before is never changed), from when the safety record counts them; the sensor reports each
as an ``obstacle`` feed message in the sequence of its scans (:meth:`World.drain_feed`,
:meth:`World.drain_obstacles`).

Random streams are spawned from ``numpy.random.SeedSequence(seed)`` in a fixed order:
``[targets, sensor, links]``, so e.g. adding packet loss does not change the sensor's
noise.
"""

from __future__ import annotations

import math

import numpy as np

from planner.grid import OccupancyGrid, build_occupancy, rect_cells
from planner.mission import agent_altitudes
from planner.radar import RadarGeometry

from .aircraft import Fleet
from .autopilot import AUTOPILOT_PARAMS, AutopilotEvent, AutopilotMonitor
from .fence import FenceZones
from .ground import CLIMB, ROLL, GroundState, TakeoffDone
from .guidance import heading_rate_gain
from .landing import APPROACH, FLARE, LandingEvent, LandingState
from .lqr import HeadingLoop
from .navigator import HOLD, LOITER, ROUTE, Navigator, NavPoint, Reached
from .params import ParameterStore, SetResult, effective_airspeed
from .safety import SafetyMonitor
from .scenario import SimScenario
from .sensor import ObstacleMessage, Scan, radar_scan, scan
from .targets import TargetSet

__all__ = ["APPLIED", "AT_RTL", "BASE_DT", "World", "cells_to_rects"]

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
    ground : vehicle_sim.ground.GroundState
        Ground starts: each aircraft's phase (parked, roll, climb, airborne), GPS fix,
        arming and takeoff times; idle when every aircraft starts in the air.
    safety : SafetyMonitor
    grid : planner.grid.OccupancyGrid
        The blocked cells now: replaced (not changed) when a pop-up obstacle appears.
    popups : list of dict
        The pop-up obstacles that have appeared: ``id, t, cells`` (cells blocked by it),
        ``new_cells`` (of those, the ones that were free), ``messages`` (the feed
        messages' ids).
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
        # Launched in its altitude layer, so no two agents share an altitude while climbing;
        # an agent that starts on the ground is at 0 above home (flat ground at the origin).
        on_ground = np.array([scenario.sim.agent(i).on_ground for i in range(len(agents))], dtype=bool)
        start_alt = np.where(on_ground, 0.0, agent_altitudes(m, scenario.planner)) if on_ground.any() \
            else agent_altitudes(m, scenario.planner)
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
        # Ground starts: parked, speed 0 (the navigator keeps the cruise speed its L1
        # distances are taken from); every other aircraft is airborne and the state idle.
        self.ground = GroundState(on_ground, [scenario.sim.agent(i).fix_at_s for i in range(len(agents))],
                                  self.fleet.speed.copy())
        self.fleet.parked[:] = on_ground
        self.fleet.speed[on_ground] = 0.0
        # Landings on NAV_LAND items (vehicle_sim.landing): idle until a land point is flown.
        self.landing = LandingState(len(agents))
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
        self._feed_seq = 0          # the sensor's seq: scans and obstacle reports share it
        self._scans: list[Scan] = []
        self._obstacle_msgs: list[ObstacleMessage] = []
        # Pop-up obstacles, in time order (the file's order at one instant).
        self._popups = sorted(scenario.faults.obstacles, key=lambda o: o.t)
        self.popups: list[dict] = []
        self._truths: list[dict] = []
        self._reached: list[Reached] = []
        self._kills = sorted(scenario.faults.kills, key=lambda k: k.t)
        self.killed_at: dict[int, float] = {}
        # Autopilot reboots: (time, agent, "off" | "on"), in time order.
        self._reboots = sorted([(r.t, r.agent, "off") for r in scenario.faults.reboots]
                               + [(r.t + r.down_s, r.agent, "on") for r in scenario.faults.reboots])
        self._booted: list[int] = []
        # What the autopilots decide by themselves (fence, battery, the pilot's mode switch),
        # handed to the MAVLink vehicle attached for an aircraft, else flown here.
        sim = scenario.sim
        self.autopilot = AutopilotMonitor(self.params, home_xy=self.start_xy, dt=BASE_DT,
                                          used_mah=[sim.agent(i).battery_used_mah for i in range(len(agents))],
                                          current_a=sim.battery_current_a, mode_changes=scenario.faults.mode_changes)
        #: FENCE items each aircraft's autopilot can store.
        self.fence_capacity = [sim.fence_capacity_of(i) for i in range(len(agents))]
        self._autopilots: list = [None] * len(agents)
        self._ap_off = np.zeros(len(agents), dtype=bool)     # autopilot rebooting
        self._fences: dict[tuple, FenceZones] = {}           # interned zones: one object per fence
        # The last route given from outside (a mission), resumed by AUTO when no vehicle
        # is attached; and the index it was left at.
        self._auto_route: list[tuple[NavPoint, ...]] = [()] * len(agents)
        self._auto_index = [0] * len(agents)
        self._lag = self.fleet.loop.ramp_lag_s
        self._apply_kills()
        self._apply_popups()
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
            g = self.ground
            if g.moving:   # a takeoff holds its heading and flies its own speed and climb
                g.before_step(f, psi_des, BASE_DT)
            land = self.landing
            if land.active:   # a landing flies its glide slope, flare and roll-out
                land.before_step(f, psi_des, BASE_DT)
            f.step(psi_des)
            # The step just flown drew its current: alive and not parked (idle draw neglected).
            self.autopilot.tick(f.alive if g.all_airborne else f.alive & ~f.parked)
            self.n_steps += 1
            t = self.t
            # The navigator never reaches a land point: the landing flies it to the ground.
            flying = f.alive if not land.active else f.alive & ~land.landing
            if g.all_airborne:
                events.extend(nav.update(f.xy, t, active=flying))
                self.safety.update(t, f.xy, f.alive, self.targets.xy, self.targets.alive(t), agent_alt=f.alt)
            else:
                # Guidance reaches nothing before the takeoff is over; separation is kept in the air.
                events.extend(nav.update(f.xy, t, active=flying & g.airborne))
                self.safety.update(t, f.xy, f.alive, self.targets.xy, self.targets.alive(t), agent_alt=f.alt,
                                   flying=g.phase >= CLIMB)
                if g.moving:
                    events.extend(self._takeoffs_done(g.after_step(f, t)))
            if nav.land_pending:
                self._start_landings()
            if land.active:
                for ev in land.after_step(f, t):
                    events.extend(self._landing_event(ev))
            if self._kills:
                self._apply_kills()
            if self._reboots:
                self._apply_reboots()
            if self.autopilot.due(self.n_steps, self.t):
                self._autopilot_step()
            if self._popups:
                self._apply_popups()   # before the scan of the same instant, in the feed too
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
                self._ap_off[i] = True
            else:
                self._ap_off[i] = False
                # No breach, no failsafe level yet; its storage was reset with the mission.
                self.autopilot.restart(i)
                self.set_fence(i, None)
                self.loiter(i)
                self.ground.on_reboot(i)   # parked: it boots disarmed
                self._booted.append(i)

    def _apply_popups(self) -> None:
        while self._popups and self._popups[0].t <= self.t + 1e-9:
            self._pop_up(self._popups.pop(0))

    def _pop_up(self, ev) -> None:
        """Obstacle event ``ev`` (:class:`vehicle_sim.scenario.ObstacleEvent`) appears now."""
        geom = self.grid.geometry
        region = np.zeros(geom.shape, dtype=bool)
        if ev.rect is not None:
            rows, cols = rect_cells(geom, ev.rect)
            region[rows, cols] = True
            rects = [tuple(float(v) for v in ev.rect)]
        else:
            rc = np.array(ev.cells, dtype=np.int64).reshape(-1, 2)
            region[rc[:, 0], rc[:, 1]] = True
            rects = cells_to_rects(geom, ev.cells)
        new = region & ~self.grid.blocked
        self.grid = OccupancyGrid(geom, self.grid.blocked | region)
        self.safety.pop_up(self.t, self.grid, ev.id, self.fleet.xy, self.fleet.alive)
        names = [ev.id] if len(rects) == 1 else [f"{ev.id}.{k + 1}" for k in range(len(rects))]
        self.popups.append({"id": ev.id, "t": round(self.t, 6), "cells": int(region.sum()),
                            "new_cells": int(new.sum()), "messages": names if self.sensor_on else []})
        if self.sensor_on:
            for name, r in zip(names, rects):
                self._obstacle_msgs.append(ObstacleMessage(seq=self._feed_seq, t=self.t, rect=r, id=name,
                                                           event=ev.id))
                self._feed_seq += 1

    def drain_booted(self) -> list[int]:
        """Agents whose autopilot came back from a reboot since the last call, in order."""
        out, self._booted = self._booted, []
        return out

    def _maybe_scan(self) -> None:
        if not self.sensor_on:
            return
        while self.n_steps >= self._next_scan * self._scan_period_steps - 1e-6:
            self._next_scan += 1
            k = self._feed_seq        # the scan count, unless obstacle reports took numbers
            self._feed_seq += 1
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
        guidance the first leg starts where the aircraft is now. It is also the route AUTO
        resumes when no MAVLink vehicle is attached (:meth:`attach_autopilot`)."""
        route = tuple(route)
        self._auto_route[i] = route
        self.navigator.set_route(i, route, index=index, from_xy=self.fleet.xy[i])
        self._guidance_changed(i)

    def set_mission(self, i: int, waypoints, *, acceptance_m: float | None = None,
                    loiter_radius_m: float | None = None, alt_m: float | None = None,
                    loiter_direction: int = 1) -> None:
        """Fly through ``waypoints`` (K, 2) (ENU m), then circle the last one (at
        ``loiter_radius_m``, default the aircraft's ``WP_LOITER_RAD``; ``loiter_direction``
        +1 clockwise, -1 counter-clockwise, with a radius of its own), at ``alt_m`` (m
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
                               direction=int(loiter_direction), alt_m=None if alt_m is None else float(alt_m))
                      for k, (x, y) in enumerate(wps))
        self.set_route(i, route)

    def loiter(self, i: int, centre=None, *, radius_m: float | None = None) -> None:
        """Circle ``centre`` (ENU m; default: where the aircraft is), at ``radius_m``
        (clockwise) or by default the aircraft's ``WP_LOITER_RAD`` (followed when it changes)."""
        self.navigator.loiter(i, self.fleet.xy[i].copy() if centre is None else centre, radius_m=radius_m)
        self._guidance_changed(i)

    def return_to_launch(self, i: int, *, home=None) -> None:
        """Fly to ``home`` (default the launch point) and circle it (:meth:`rtl_point`)."""
        home = self.start_xy[i] if home is None else home
        # Not set_route: RTL is not a mission for AUTO to resume.
        self.navigator.set_route(i, (self.rtl_point(i, home),), from_xy=self.fleet.xy[i])
        self._guidance_changed(i)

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
        if got.accepted and name in AUTOPILOT_PARAMS:
            self.autopilot.refresh(i)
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
            self.ground.set_cruise(i, u)   # what a ground roll accelerates to
            if self.ground.flying(i):      # on the ground the speed is the roll's (or 0)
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
        self._guidance_changed(i)

    # -- what the autopilots decide by themselves (vehicle_sim.autopilot) ------------------
    def attach_autopilot(self, i: int, autopilot) -> None:
        """Hand aircraft ``i``'s own decisions (fence breach, battery failsafe, pilot mode
        switch) to ``autopilot``, its MAVLink vehicle: an object with ``armed`` (bool) and
        ``on_autopilot_event(event)``, called at the step the decision is made, which reports
        it and switches its mode. None detaches: the world flies the mode itself
        (:meth:`fly_mode`)."""
        self._autopilots[i] = autopilot

    def set_fence(self, i: int, zones: FenceZones | None) -> None:
        """Aircraft ``i``'s fence zones (ENU; None: none). Equal fences share one object, so
        one array computation checks every aircraft that has it."""
        if zones is not None and not zones.empty:
            zones = self._fences.setdefault(zones.key, zones)
        self.autopilot.set_zones(i, zones)

    def fly_mode(self, i: int, mode: str) -> None:
        """Fly aircraft ``i`` in ``mode`` (a :data:`vehicle_sim.modes.MODES` name) without a
        MAVLink vehicle: ``LOITER``/``CIRCLE`` circle where it is, ``RTL`` flies home,
        ``MANUAL``/``FBWA`` keep the heading, ``AUTO`` resumes the last route given
        (:meth:`set_route`, :meth:`set_mission`) from the point it was flying to when it left
        it (no route: circle the launch point)."""
        nav = self.navigator
        route = self._auto_route[i]
        if mode != "AUTO" and route and nav.mode[i] == ROUTE and nav.routes[i] is route:
            self._auto_index[i] = int(nav.index[i])
        if mode == "AUTO":
            if route:
                nav.set_route(i, route, index=self._auto_index[i], from_xy=self.fleet.xy[i])
            else:
                self.loiter(i, self.start_xy[i])
        elif mode in ("LOITER", "CIRCLE"):
            self.loiter(i)
        elif mode == "RTL":
            self.return_to_launch(i)
        else:
            self.hold_heading(i)

    def _autopilot_step(self) -> None:
        f = self.fleet
        running = f.alive & ~self._ap_off
        armed = self.ground.armed.copy()
        for i, ap in enumerate(self._autopilots):
            if ap is not None:
                armed[i] = bool(ap.armed)
        for i in self._booted:
            # Back from a reboot, its MAVLink layer not yet (drain_booted): it decides from then on.
            if self._autopilots[i] is not None:
                running[i] = False
        for ev in self.autopilot.step(self.n_steps, self.t, xy=f.xy, alt=f.alt, running=running, armed=armed):
            self._autopilot_event(ev)

    def _autopilot_event(self, ev: AutopilotEvent) -> None:
        self.safety.autopilot_event(ev.record(), breaches=bin(ev.fence_types).count("1"))
        ap = self._autopilots[ev.agent]
        if ap is not None:
            ap.on_autopilot_event(ev)
        elif ev.mode is not None:
            self.fly_mode(ev.agent, ev.mode)

    # -- ground start and takeoff (vehicle_sim.ground) -----------------------------------
    def arm(self, i: int) -> str | None:
        """Arm aircraft ``i``: None if armed (always, for one that is flying), else the
        prearm failure (ArduPilot's text less ``"PreArm: "``, e.g. ``"GPS 1: Bad fix"``)."""
        if self.ground.flying(i):
            return None
        return self.ground.arm(i, self.t)

    def disarm(self, i: int) -> bool:
        """Disarm aircraft ``i`` on the ground (a ground roll stops at once); False once it has
        left the ground (in flight ArduPlane disarms only when forced)."""
        return self.ground.disarm(i, self.fleet)

    def takeoff(self, i: int, *, alt_m: float, pitch_deg: float, seq: int = -1) -> bool:
        """Start the takeoff of parked, armed aircraft ``i``: ground roll along its heading to
        its cruise speed, then a straight climb at ``pitch_deg`` (deg) to ``alt_m`` (m above
        home), when :class:`Reached` ``(i, seq, takeoff=True)`` is reported (``seq`` >= 0)
        and the aircraft holds its heading until it is given a route. False (nothing done)
        if it is not parked and armed."""
        started = self.ground.start_takeoff(i, self.fleet, self.t, alt_m=alt_m, pitch_deg=pitch_deg, seq=seq)
        if started:
            self.landing.finish(i)   # landed and still armed: this takeoff ends that landing
        return started

    def _takeoffs_done(self, done: list[TakeoffDone]) -> list[Reached]:
        out = []
        for d in done:
            # Straight on at the takeoff altitude until the autopilot gives a route; a route
            # set while on the ground no longer commands its altitude.
            self.navigator.hold(d.agent, float(self.ground.heading[d.agent]))
            self.navigator.alt_cmd[d.agent] = self.ground.target_alt[d.agent]
            if d.seq >= 0:
                out.append(Reached(agent=d.agent, seq=d.seq, t=d.t, takeoff=True))
        return out

    # -- landing on NAV_LAND items (vehicle_sim.landing) ---------------------------------
    def _flying_land_point(self, i: int) -> bool:
        nav = self.navigator
        return bool(nav.mode[i] == ROUTE and nav.routes[i] and nav.routes[i][int(nav.index[i])].land)

    def _guidance_changed(self, i: int) -> None:
        """Aircraft ``i`` has a new route or mode: a land point made active starts its landing;
        an approach left for anything else ends (a flare or roll-out goes on: committed)."""
        if self.navigator.land_pending:
            self._start_landings()
        if self.landing.phase[i] == APPROACH and not self._flying_land_point(i):
            self.landing.cancel(i, self.fleet)

    def _start_landings(self) -> None:
        """Start the landing of each aircraft whose active point became a land point: on the
        leg from the navigator's leg start, from the altitude commanded there (the previous
        item's), with its ``LAND_*`` parameters read now."""
        nav, f, land = self.navigator, self.fleet, self.landing
        pending, nav.land_pending = nav.land_pending, []
        for i in pending:
            # Moved on already, on the ground, or committed to a landing under way.
            if not self._flying_land_point(i) or not self.ground.flying(i) or land.phase[i] >= FLARE:
                continue
            p = nav.routes[i][int(nav.index[i])]
            h0 = float(nav.alt_cmd[i]) if np.isfinite(nav.alt_cmd[i]) else float(f.alt[i])
            par = self.params[i]
            land.start(i, from_xy=nav.prev[i].copy(), land_xy=(p.x, p.y), h0_m=h0, speed_mps=float(f.speed[i]),
                       heading=float(f.heading[i]), seq=p.seq, flare_alt_m=par.get("LAND_FLARE_ALT"),
                       flare_s=par.get("LAND_FLARE_SEC"), disarm_delay_s=par.get("LAND_DISARMDELAY"))

    def _landing_event(self, ev: LandingEvent) -> list[Reached]:
        """A landing's phase change: the ground state, the safety record, the aircraft's MAVLink
        vehicle (which reports it); the NAV_LAND item is reached at touchdown."""
        i, f = ev.agent, self.fleet
        out: list[Reached] = []
        if ev.kind == "touchdown":
            self.ground.touch_down(i)
            self.safety.touchdown(ev.agent, ev.t, (ev.x, ev.y), self.landing.land_xy[i], seq=ev.seq)
            nav = self.navigator
            if self._flying_land_point(i) and int(nav.index[i]) == len(nav.routes[i]) - 1:
                nav.complete[i] = True
            if ev.seq >= 0:
                out.append(Reached(agent=i, seq=ev.seq, t=ev.t))
        elif ev.kind == "stopped":
            f.parked[i] = True
            f.speed[i] = 0.0
            f.lat[i, :4] = 0.0   # stopped, wings level: no sideslip, rates or bank left
            f.alt_cmd[i] = f.alt[i]
            self.safety.landing_stopped(i, ev.t, (ev.x, ev.y))
        elif ev.kind == "disarm":
            self.ground.disarm(i, f)
            self.landing.finish(i)
            self.safety.landing_disarmed(i, ev.t)
        ap = self._autopilots[i]
        if ap is not None and hasattr(ap, "on_landing_event"):
            ap.on_landing_event(ev)
        return out

    def landed_state(self, i: int) -> str:
        """Aircraft ``i`` as ``EXTENDED_SYS_STATE`` says it: ``"on_ground"`` (parked, or rolling
        out after a landing), ``"takeoff"`` (its ground roll and climb), ``"landing"`` (approach
        and flare) or ``"in_air"``."""
        lp = int(self.landing.phase[i])
        if lp in (APPROACH, FLARE):
            return "landing"
        if self.ground.parked(i):
            return "on_ground"
        return "takeoff" if self.ground.phase[i] in (ROLL, CLIMB) else "in_air"

    def kill(self, i: int) -> None:
        """Agent ``i`` dies: frozen, no longer seen by the sensor or checked for safety."""
        if self.fleet.alive[i]:
            self.fleet.alive[i] = False
            self.killed_at[i] = self.t

    # -- outputs -------------------------------------------------------------------------
    def drain_scans(self) -> list[Scan]:
        """Scans produced since the last call, oldest first (obstacle reports are left to
        :meth:`drain_obstacles`)."""
        out, self._scans = self._scans, []
        return out

    def drain_obstacles(self) -> list[ObstacleMessage]:
        """Obstacle reports (pop-up obstacles, :class:`vehicle_sim.sensor.ObstacleMessage`)
        the sensor made since the last call, oldest first; scans are left to
        :meth:`drain_scans`. A report comes before the scan of the same instant."""
        out, self._obstacle_msgs = self._obstacle_msgs, []
        return out

    def drain_feed(self) -> list[Scan | ObstacleMessage]:
        """Scans and obstacle reports since the last call, in the order of their ``seq``
        (the order the feed sends them in): :meth:`drain_scans` and
        :meth:`drain_obstacles` at once."""
        scans, obstacles = self.drain_scans(), self.drain_obstacles()
        if not obstacles:
            return scans
        return sorted(scans + obstacles, key=lambda m: m.seq)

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
        # Per agent: when it was ready, armed, started and finished its takeoff (ground starts).
        out["ground"] = self.ground.summary(self.t)
        # Pop-up obstacles that have appeared (the aircraft inside one then: popup_inside).
        out["popup_obstacles"] = [dict(p) for p in self.popups]
        if self.safety.landings:   # only after a landing: the record is otherwise as it was
            out["landings"] = [dict(r) for r in self.safety.landings]
        return out


def cells_to_rects(geom, cells) -> list[tuple[float, float, float, float]]:
    """Disjoint rectangles (ENU m) that cover exactly the grid ``cells`` ``[(row, col), ...]``.

    Runs of cells along each row, a run merged with the same run of the rows above it;
    ordered by (first row, first column). Each rectangle lies 1 mm (a thousandth of a cell
    at most) inside its cells' outer edges, so the cells it overlaps with positive area
    (:func:`planner.grid.rect_cells`, what a receiver blocks) are exactly its cells,
    whatever the rounding of the edges.

    Parameters
    ----------
    geom : planner.frames.GridGeometry
    cells : iterable of (row, col)
    """
    by_row: dict[int, list[int]] = {}
    for r, c in sorted({(int(r), int(c)) for r, c in cells}):
        by_row.setdefault(r, []).append(c)
    done: list[tuple[int, int, int, int]] = []       # (r0, c0, r1, c1), inclusive
    open_: dict[tuple[int, int], int] = {}           # run (c0, c1) -> its first row
    prev = None
    for r in sorted(by_row):
        cols = by_row[r]
        runs, start = [], cols[0]
        for a, b in zip(cols, cols[1:] + [None]):
            if b != a + 1:
                runs.append((start, a))
                start = b
        if prev is not None and r != prev + 1:    # a gap of rows: nothing continues
            done.extend((r0, c0, prev, c1) for (c0, c1), r0 in open_.items())
            open_ = {}
        nxt = {run: open_.pop(run, r) for run in runs}
        done.extend((r0, c0, prev, c1) for (c0, c1), r0 in open_.items())
        open_, prev = nxt, r
    done.extend((r0, c0, prev, c1) for (c0, c1), r0 in open_.items())
    inset = min(1e-3, geom.cell_m * 1e-3)
    out = []
    for r0, c0, r1, c1 in sorted(done):
        out.append((geom.xmin + c0 * geom.cell_m + inset, geom.ymin + r0 * geom.cell_m + inset,
                    geom.xmin + (c1 + 1) * geom.cell_m - inset, geom.ymin + (r1 + 1) * geom.cell_m - inset))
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
