"""Helpers of the MAVLink-layer tests: free loopback ports, scenarios, a simulator thread."""

from __future__ import annotations

import textwrap
import threading
import time
from pathlib import Path

import gcs.mavlink  # noqa: F401  (sets MAVLINK20 before anything imports mavutil)
from gcs.mavlink.wire import to_wire
from gcs.missions import build_mission
from lab.ports import free_port_base, udp_port_is_free  # noqa: F401 - re-exported to the tests
from vehicle_sim.runtime import RuntimeOptions, SimRuntime
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World

ORIGIN = {"lat": 33.2140, "lon": -87.5440}


port_is_free = udp_port_is_free


def scenario_file(tmp_path: Path, n_agents: int, *, extra: str = "", name: str = "s.toml") -> Path:
    """A scenario with ``n_agents`` agents flying east from x = 100, 300 m apart in y."""
    agents = "".join(f"""
        [[agents]]
        x = 100.0
        y = {200.0 + 300.0 * i}
        heading_deg = 90.0
        speed = 25.0
        alt = 120.0
        """ for i in range(n_agents))
    text = f"""
        [area]
        origin = {{ lat = {ORIGIN['lat']}, lon = {ORIGIN['lon']}, alt = 0.0 }}
        bounds_m = [0.0, 0.0, 6000.0, 6000.0]
        cell_m = 50.0

        [obstacles]
        random_density = 0.0
        {agents}
        [[targets]]
        x = 2800.0
        y = 500.0
        vx = 0.0
        vy = 0.0

        [sensor]
        clutter_rate = 0.0

        [run]
        duration_s = 100000.0
        seed = 3
        """
    p = tmp_path / name
    p.write_text(textwrap.dedent(text) + "\n" + textwrap.dedent(extra))
    return p


class SimThread:
    """A :class:`SimRuntime` in a thread; always end it with ``stop()`` (or ``with``)."""

    def __init__(self, scenario_path: Path, *, speedup: float = 1.0, wall_limit_s: float = 90.0, **opts) -> None:
        self.scenario = load_sim_scenario(scenario_path)
        self.world = World(self.scenario)
        self.rt = SimRuntime(self.world, RuntimeOptions(speedup=speedup, **opts))
        self.error: BaseException | None = None
        self._wall_limit = wall_limit_s
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def frame(self):
        return self.scenario.mission.area.origin

    def _run(self) -> None:
        try:
            self.rt.run(1e9, wall_limit_s=self._wall_limit)
        except BaseException as exc:  # surfaced by stop()
            self.error = exc

    def __enter__(self) -> "SimThread":
        self.thread.start()
        return self

    def stop(self) -> None:
        self.rt.stop()
        self.thread.join(timeout=10.0)
        self.rt.close()
        assert not self.thread.is_alive(), "simulator thread did not stop"
        if self.error is not None:
            raise self.error

    def __exit__(self, *exc) -> None:
        self.stop()


def mission(frame, start_xy, legs_xy, *, alt: float = 100.0, acceptance: float = 40.0):
    """``build_mission`` items: home at ``start_xy`` then the legs (last one loiters)."""
    return build_mission(frame, [list(start_xy)] + [list(p) for p in legs_xy], alt_m=alt,
                         acceptance_radius_m=acceptance)


def wire_keys(items) -> list[tuple]:
    """Items in wire units (what an upload then download must give back exactly)."""
    return [to_wire(i).key() for i in items]


def wait_until(cond, *, timeout_s: float, step_s: float = 0.02):
    """Poll ``cond()`` until it returns something truthy, at most ``timeout_s``; returns it."""
    deadline = time.monotonic() + timeout_s
    while True:
        v = cond()
        if v or time.monotonic() >= deadline:
            return v
        time.sleep(step_s)
