"""``swarm-gcs demo``: the simulator as a child process, the ground station against it.

Everything stays on loopback: free ports are picked for the vehicles and the feed, the
simulator (``swarm-sim``) is started with a speedup, ``swarm-gcs run`` flies the mission
against it with a live status line, and the child is always stopped at the end (SIGINT,
then SIGKILL after a grace period), whatever happened.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from gcs.brain import BrainConfig
from gcs.feeds import UdpFeed
from gcs.live import LiveOptions, run_live
from gcs.mavlink import MavlinkHub
from gcs.plan_preview import initial_plan
from gcs.scenario import load_scenario

from .ports import free_port_base, free_udp_port

__all__ = ["run_demo"]


def run_demo(scenario_path: Path, *, speedup: float = 5.0, out: Path, duration_s: float | None = None,
             verify: bool = False, out_stream=sys.stdout, signing=None, signing_key_path: Path | None = None,
             feed_key: bytes | None = None, feed_key_path: Path | None = None, keep_going: bool = False,
             feed_format: str | None = None, multicast_group: str | None = None,
             view: tuple[str, int] | None = None) -> int:
    """Run the demo; returns the exit code of ``swarm-gcs run``'s part (0 on success).

    ``feed_format`` is the simulator's feed (default: ``asterix`` for a scenario with a
    radar, ``json`` otherwise); with ``multicast_group`` the feed goes to that group on the
    loopback interface and the ground station joins it there.

    With ``signing`` (a ``gcs.mavlink.SigningConfig``) the hub signs, and the simulator
    child gets ``--signing-key signing_key_path`` (its state file beside the key). With
    ``feed_key`` the run refuses unauthenticated scans and the child gets
    ``--feed-key feed_key_path``. With ``view`` (``(host, port)``; port 0: a free one) the
    operator's web view is served there, the simulator's truth as one of its layers."""
    scenario_path = Path(scenario_path)
    scenario = load_scenario(scenario_path)
    n = len(scenario.mission.agents)
    duration = scenario.run.duration_s if duration_s is None else duration_s
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # Plan before launch, as an operator does: the grid kernels are loaded (or compiled, on
    # a cold cache) now, not while the simulated aircraft are already flying.
    t0 = time.perf_counter()
    preview = initial_plan(scenario)
    print(f"demo: planned {len(preview.plan.assignments)} of {n} vehicles before launch "
          f"({time.perf_counter() - t0:.1f} s)", file=out_stream, flush=True)
    base = free_port_base(n)
    fmt = feed_format or ("asterix" if scenario.radar is not None else "json")
    feed = UdpFeed("127.0.0.1", free_udp_port(), multicast_group=multicast_group)
    dest = multicast_group or "127.0.0.1"
    urls = [f"udpin:127.0.0.1:{base + 10 * i}" for i in range(n)]
    hub = MavlinkHub(urls, tlog_dir=out, signing=signing)
    cmd = [sys.executable, "-m", "vehicle_sim.cli", str(scenario_path), "--speedup", str(speedup),
           "--port-base", str(base), "--feed", f"{dest}:{feed.address[1]}", "--out", str(out / "sim"),
           "--duration", str(duration + 30.0), "--feed-format", fmt]
    if multicast_group:
        cmd += ["--feed-interface", "127.0.0.1"]
    if signing is not None:
        if signing_key_path is None:
            raise ValueError("signing needs signing_key_path for the simulator")
        cmd += ["--signing-key", str(signing_key_path)]
    if feed_key is not None:
        if feed_key_path is None:
            raise ValueError("feed_key needs feed_key_path for the simulator")
        cmd += ["--feed-key", str(feed_key_path)]
    print(f"demo: {scenario_path.name}, {n} vehicles on udp 127.0.0.1:{base}+10i, {fmt} feed on "
          f"{dest}:{feed.address[1]}, speedup {speedup:g}", file=out_stream, flush=True)
    sim_log = open(out / "sim.log", "w")
    child = None
    try:
        hub.start()
        child = subprocess.Popen(cmd, stdout=sim_log, stderr=subprocess.STDOUT, env=dict(os.environ, MAVLINK20="1"))
        opts = LiveOptions(connect=tuple(urls), out=out, duration_s=duration,
                           wall_timeout_s=duration / speedup + 60.0, discover_s=20.0, verify=verify,
                           brain=BrainConfig(), feed_key=feed_key, stop_on_complete=not keep_going,
                           feed_format=fmt, view=view, view_truth=out / "sim" / "truth.jsonl")
        run = run_live(scenario, scenario_path, feed, hub, opts, out_stream=out_stream)
        rc = 0 if run.completed else 1
        print(f"demo: {'mission complete' if run.completed else 'mission NOT complete'} "
              f"({run.ended_by}); report {out / 'report.md'}", file=out_stream, flush=True)
        if view is not None:
            print(f"demo: watch it again: swarm-gcs view {out}", file=out_stream, flush=True)
        return rc
    finally:
        hub.close()
        feed.close()
        if child is not None:
            _stop(child)
        sim_log.close()


def _stop(child: subprocess.Popen, *, grace_s: float = 5.0) -> None:
    if child.poll() is not None:
        return
    child.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    while child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    if child.poll() is None:
        child.kill()
        child.wait(timeout=5.0)
