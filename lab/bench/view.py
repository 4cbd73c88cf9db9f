"""Operator view: the server's cost per frame and the page's frame rate, at the issue's load.

A synthetic live run at the issue's load (50 vehicles, each with a 60 s trail and a
20-waypoint mission, 100 target tracks, 50 agent tracks, 60 detections per scan, on the
scale-50x50 map) is framed by the real :class:`gcs.view.live.LiveView` and published by
the real :class:`gcs.view.server.ViewServer`:

- build: :meth:`LiveView.frame` (on the run's thread);
- server: serialising the frame and waking every page (on the server's thread), with 1
  and with 5 pages connected (websocket clients reading every frame);
- page: Debian's Chromium (headless, Playwright) showing the frames at 5 Hz:
  ``requestAnimationFrame`` callbacks per second, frames shown per second, and the
  time from navigation to the first frame drawn.

Targets (issue 15): at most 5 ms of server time per frame, at least 20 frames per second
in the page, a page load under 1 s on loopback.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

__all__ = ["HeavyRun", "main", "measure_page"]

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "scale-50x50.toml"


class HeavyRun:
    """A synthetic live run at a given load, framed by the real :class:`LiveView`.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_vehicles, n_tracks, n_detections, n_waypoints : int
    """

    def __init__(self, rng: np.random.Generator, *, n_vehicles: int = 50, n_tracks: int = 100,
                 n_detections: int = 60, n_waypoints: int = 20) -> None:
        from gcs.brain import MissionOrder
        from gcs.scenario import load_scenario
        from gcs.view.live import LiveView
        from planner.grid import build_occupancy
        from tracker import TrackEstimate

        sc = load_scenario(SCENARIO)
        self.scenario, self.rng = sc, rng
        self.grid = build_occupancy(sc.mission)
        self.view = LiveView(sc, self.grid, name="synthetic 50 x 100")
        xmin, ymin, xmax, ymax = sc.mission.area.bounds_m
        self.n = min(n_vehicles, len(sc.mission.agents))
        self.centre = rng.uniform([xmin + 1000, ymin + 1000], [xmax - 1000, ymax - 1000], size=(self.n, 2))
        self.phase = rng.uniform(0, 2 * np.pi, self.n)
        self.origin = sc.mission.area.origin
        self.missions = {}
        for i in range(self.n):
            wps = self.centre[i] + np.cumsum(rng.normal(0, 150, size=(n_waypoints, 2)), axis=0)
            self.missions[i + 1] = (MissionOrder(agent=i, t=0.0, waypoints=wps, target_id=i % 50, reason="bench",
                                                 plan_index=1, loiter_radius_m=80.0), n_waypoints)
        cov = np.diag([400.0, 4.0, 300.0, 4.0])
        self.targets = [TrackEstimate((k, 0), np.array([*rng.uniform(xmin, xmax, 1), 1.0, *rng.uniform(ymin, ymax, 1),
                                                        0.5]), cov, 0.95) for k in range(n_tracks)]
        self.agents = [TrackEstimate((k, 1), np.array([self.centre[k % self.n, 0], 25.0, self.centre[k % self.n, 1],
                                                       0.0]), cov / 4, 0.99) for k in range(self.n)]
        self.n_detections = n_detections
        self.bounds = (xmin, ymin, xmax, ymax)

    def frame(self, k: int) -> dict:
        """Frame ``k`` (0.2 s of mission time apart): vehicles on circles of 300 m."""
        t = 0.2 * k
        ang = self.phase + t * 25.0 / 300.0
        xy = self.centre + 300.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        latlon = self.origin.xy_to_latlon(xy)
        now = time.monotonic()
        vehicles = {i + 1: SimpleNamespace(lat=float(latlon[i, 0]), lon=float(latlon[i, 1]), x_m=None, y_m=None,
                                           alt_rel_m=120.0, heading_deg=float(np.degrees(-ang[i]) % 360.0),
                                           mode="AUTO", armed=True, mission_seq=5, last_heartbeat=now,
                                           link_ok=True, groundspeed_mps=25.0, battery_remaining=77, voltage_v=12.0,
                                           gps_fix=3, last_text="")
                    for i in range(self.n)}
        xmin, ymin, xmax, ymax = self.bounds
        dets = self.rng.uniform([xmin, ymin], [xmax, ymax], size=(self.n_detections, 2))
        brain = SimpleNamespace(target_estimates=self.targets, agent_estimates=self.agents,
                                assignment={i: i % 50 for i in range(self.n)}, replans=[],
                                target_ids_by_label=lambda: {})
        return self.view.frame(t=t, rate=1.0, wall=time.time(), now=now, vehicles=vehicles,
                               to_xy=self.origin.latlon_to_xy, missions=self.missions,
                               states={s: ("flying", "") for s in vehicles}, brain=brain, detections=dets, scan_t=t)


#: Pages that read every frame, in a process of their own (as browsers are): ``PORT N S``.
READERS = """
import asyncio, sys, aiohttp
port, n, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
async def one(sess):
    async with sess.ws_connect(f"http://127.0.0.1:{port}/ws") as ws:
        await ws.send_json({"type": "hello", "token": ""})
        end = asyncio.get_running_loop().time() + seconds
        while asyncio.get_running_loop().time() < end:
            try:
                await ws.receive(timeout=0.5)
            except asyncio.TimeoutError:
                pass
async def main():
    async with aiohttp.ClientSession() as sess:
        await asyncio.gather(*(one(sess) for _ in range(n)))
asyncio.run(main())
"""


def measure_server(run: HeavyRun, *, frames: int = 150, pages: int = 1, hz: float = 5.0) -> dict:
    """Per frame: the build (run's thread) and the server thread's CPU time (serialising
    and sending to every page), with ``pages`` pages reading in another process."""
    import json
    import subprocess

    from gcs.view.server import ViewServer

    server = ViewServer(run.view).start()
    readers = subprocess.Popen([sys.executable, "-c", READERS, str(server.port), str(pages),
                                str(frames / hz + 10.0)])
    try:
        deadline = time.monotonic() + 15.0
        while server.counters["connections"] < pages and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        build = []
        cpu0 = server.cpu_s()
        for k in range(frames):
            t0 = time.perf_counter()
            f = run.frame(k)
            build.append((time.perf_counter() - t0) * 1e3)
            server.publish(f)
            time.sleep(max(0.0, 1.0 / hz - (time.perf_counter() - t0)))
        time.sleep(0.5)
        cpu_ms = (server.cpu_s() - cpu0) * 1e3 / frames
        size = len(json.dumps(f, separators=(",", ":")))
        return {"pages": pages, "build_ms": statistics.median(build), "build_p95": _p95(build),
                "server_ms": cpu_ms, "serialise_ms": statistics.median(server.frame_ms), "bytes": size,
                "sent": server.counters["frames_sent"], "published": server.counters["frames_published"],
                "dropped": server.counters["dropped_clients"]}
    finally:
        readers.kill()
        readers.wait(5.0)
        server.close()


def measure_page(run: HeavyRun, *, seconds: float = 8.0, hz: float = 5.0, screenshot: Path | None = None,
                 browser=None) -> dict:
    """The page in headless Chromium under frames at ``hz``: rAF callbacks and frames shown
    per second (median of the last seconds), and milliseconds from navigation to the first
    frame drawn. ``browser``: a Playwright browser already launched (else one is)."""
    if browser is None:
        from playwright.sync_api import sync_playwright

        from ..browser import launch_chromium

        with sync_playwright() as p:
            b = launch_chromium(p)
            try:
                return measure_page(run, seconds=seconds, hz=hz, screenshot=screenshot, browser=b)
            finally:
                b.close()
    from gcs.view.server import ViewServer

    server = ViewServer(run.view).start()
    stop = threading.Event()
    k = [0]

    def publish():
        while not stop.is_set():
            server.publish(run.frame(k[0]))
            k[0] += 1
            time.sleep(1.0 / hz)

    pub = threading.Thread(target=publish, daemon=True)
    pub.start()
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        t0 = time.perf_counter()
        page.goto(server.url)
        page.wait_for_function("Number(document.body.dataset.frames || 0) >= 1", timeout=15000)
        load_ms = (time.perf_counter() - t0) * 1e3
        fps, shown = [], []
        f_last = int(page.evaluate("document.body.dataset.frames"))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(1.0)
            fps.append(float(page.evaluate("document.body.dataset.fps || 0")))
            f_now = int(page.evaluate("document.body.dataset.frames"))
            shown.append(f_now - f_last)
            f_last = f_now
        counts = page.evaluate("({v: document.body.dataset.vehicles, t: document.body.dataset.targets,"
                               " d: document.body.dataset.detections})")
        if screenshot is not None:
            page.screenshot(path=str(screenshot))
        page.close()
    finally:
        stop.set()
        pub.join(5.0)
        server.close()
    return {"load_ms": load_ms, "fps": statistics.median(fps[1:] or fps), "fps_min": min(fps[1:] or fps),
            "frames_per_s": statistics.median(shown[1:] or shown), "counts": counts}


def _p95(xs) -> float:
    return float(np.percentile(xs, 95)) if xs else float("nan")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm-gcs bench view", description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--no-browser", action="store_true", help="the server's figures only")
    p.add_argument("--screenshot", type=Path, help="write the page under load here (PNG)")
    args = p.parse_args(argv)
    run = HeavyRun(np.random.default_rng(args.seed))
    print(f"view: {run.n} vehicles (60 s trails, 20-waypoint missions), {len(run.targets)} target tracks, "
          f"{len(run.agents)} agent tracks, {run.n_detections} detections, {len(run.view.static(commands=False)['obstacles'])}"
          " obstacle rectangles")
    print("| pages | build ms, median (p95) | server CPU ms per frame (serialising, median) | frame bytes "
          "| frames sent / published | dropped |")
    print("|---|---|---|---|---|---|")
    for pages in (1, 5):
        r = measure_server(run, pages=pages)
        print(f"| {pages} | {r['build_ms']:.2f} ({r['build_p95']:.2f}) | {r['server_ms']:.2f} ({r['serialise_ms']:.2f}) | "
              f"{r['bytes']:,} | {r['sent']} / {r['published']} | {r['dropped']} |")
    if not args.no_browser:
        r = measure_page(run, screenshot=args.screenshot)
        print()
        print("| page | rAF per s (lowest) | frames shown per s | load to first frame ms |")
        print("|---|---|---|---|")
        print(f"| headless Chromium 1280 x 800 | {r['fps']:.0f} ({r['fps_min']:.0f}) | {r['frames_per_s']:.1f} | "
              f"{r['load_ms']:.0f} |")
        print(f"(page counts: {r['counts']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
