"""Simulator throughput: simulated seconds per wall second (``swarm-gcs bench`` table).

For 4, 50 and 200 agents, the world alone (lockstep, sensor on, no sockets) and the
networked simulator with full MAVLink telemetry (HEARTBEAT, GLOBAL_POSITION_INT and
ATTITUDE at 4 Hz, SYS_STATUS, MISSION_CURRENT) sent over loopback UDP to bound sink
sockets, run as fast as the CPU allows. Every agent flies a 4-waypoint mission. Target:
50 agents with telemetry at 20x real time or better.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time

import numpy as np

__all__ = ["main", "measure"]


def _scenario(n_agents: int):
    from planner.geodesy import LocalFrame
    from planner.mission import AgentSpec, Area, Mission, Obstacles, TargetSpec
    from vehicle_sim.scenario import SimScenario

    rng = np.random.default_rng(0)
    area = Area(origin=LocalFrame(33.214, -87.544, 0.0), bounds_m=(0.0, 0.0, 3000.0, 2000.0), cell_m=50.0)
    agents = tuple(AgentSpec(x=float(x), y=float(y), heading_deg=90.0, speed=25.0)
                   for x, y in zip(rng.uniform(50, 400, n_agents), rng.uniform(100, 1900, n_agents)))
    targets = tuple(TargetSpec(x=2800.0, y=float(y), vx=-3.0) for y in (300.0, 700.0, 1000.0, 1300.0, 1700.0))
    mission = Mission(area=area, obstacles=Obstacles(random_density=0.25, seed=7), agents=agents, targets=targets)
    return SimScenario(mission=mission)


def _free_base(n: int) -> tuple[int, list[socket.socket]]:
    """Bind sink sockets at base + 10 i (the GCS side); retried until a free range is found."""
    for _ in range(100):
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        base = probe.getsockname()[1]
        probe.close()
        if base + 10 * (n - 1) > 65535:
            continue
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + 10 * i))
            return base, socks
        except OSError:
            for s in socks:
                s.close()
    raise RuntimeError("no free port range")


def measure(n_agents: int, *, telemetry: bool, sim_seconds: float = 60.0) -> tuple[float, float]:
    """Simulated seconds per wall second and per CPU second (this process) for ``n_agents``.

    The CPU figure is what the machine would give with no other load; on a shared 2-core
    machine the wall figure moves with whatever else runs.
    """
    from vehicle_sim.runtime import RuntimeOptions, SimRuntime
    from vehicle_sim.world import World

    sc = _scenario(n_agents)
    world = World(sc)
    for i in range(n_agents):
        x0, y0 = world.start_xy[i]
        world.set_mission(i, [[x0 + 600, y0], [x0 + 900, 1000.0], [2000.0, 1000.0], [2700.0, y0]])
    if not telemetry:
        t0, c0 = time.perf_counter(), time.process_time()
        world.run_until(sim_seconds)
        world.drain_scans()
        return sim_seconds / (time.perf_counter() - t0), sim_seconds / (time.process_time() - c0)
    base, sinks = _free_base(n_agents)
    rt = SimRuntime(world, RuntimeOptions(speedup=float("inf"), port_base=base, telemetry=True))
    try:
        c0 = time.process_time()
        wall = rt.run(sim_seconds)
        cpu = time.process_time() - c0
    finally:
        rt.close()
        for s in sinks:
            s.close()
    return world.t / wall, world.t / cpu


def main(argv: list[str] | None = None) -> int:
    """Print the table; returns 0."""
    p = argparse.ArgumentParser(prog="swarm-gcs bench sim", description=__doc__.splitlines()[0])
    p.add_argument("--agents", type=int, nargs="+", default=[4, 50, 200])
    p.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per measurement")
    args = p.parse_args(argv)
    print("vehicle_sim throughput: simulated s per wall s (per CPU s of this process), 100 Hz dynamics, sensor 1 Hz")
    print(f"{'agents':>7} {'world only':>20} {'+ MAVLink telemetry':>22} {'MAVLink msgs/wall s':>20}")
    for n in args.agents:
        a, a_cpu = measure(n, telemetry=False, sim_seconds=args.seconds)
        b, b_cpu = measure(n, telemetry=True, sim_seconds=args.seconds)
        # 4 Hz x (GLOBAL_POSITION_INT + ATTITUDE) + 1 Hz x (HEARTBEAT, SYS_STATUS, MISSION_CURRENT)
        # + 0.1 Hz HOME_POSITION per agent
        msgs = n * 11.1 * b
        print(f"{n:>7} {a:>8.1f}x ({a_cpu:>6.1f}x) {b:>10.1f}x ({b_cpu:>6.1f}x) {msgs:>20.0f}")
    print("target: 50 agents with MAVLink >= 20x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
