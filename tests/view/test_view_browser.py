"""The operator view in a real browser: Debian's Chromium, headless, driven by Playwright.

With a demo flying (the simulator as a child process, the ground station in this process):
the page shows as many vehicles and tracks as the server's frames hold, its vehicles where
the tlogs put them at that frame's instant, no request leaves 127.0.0.1, it reconnects
after a reload and after its websocket is dropped, a command from the page (hold, resume,
a no-fly box drawn on the map) is answered, and one without the token and one from
another origin are refused. Over the demo's run
folder, the replay gives the same frames twice. Under the issue's load (50 vehicles, 100
tracks, 60 detections) the page keeps 20 frames per second.

Chromium comes from Debian (``.ci/run`` installs it); Playwright's own browser download
does not work on these machines. Outside CI, without chromium, the tests skip and say
why; in CI they fail instead.
"""

from __future__ import annotations

import io
import json
import os
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from lab.browser import chromium_path, launch_chromium

if chromium_path() is None and not os.environ.get("CI"):
    pytest.skip("no chromium on the PATH (apt-get install chromium); CI installs it and runs these tests",
                allow_module_level=True)

from playwright.sync_api import sync_playwright  # noqa: E402 - after the skip: needs the browser

ROOT = Path(__file__).parents[2]


class _Said(io.StringIO):
    def __init__(self) -> None:
        super().__init__()
        self.lock = threading.Lock()

    def write(self, s):
        with self.lock:
            return super().write(s)

    def text(self) -> str:
        with self.lock:
            return self.getvalue()


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = launch_chromium(p)
        yield b
        b.close()


def _wait(page, expr: str, timeout_s: float = 20.0):
    page.wait_for_function(expr, timeout=timeout_s * 1e3)


def _data(page) -> dict:
    return page.evaluate("Object.assign({}, document.body.dataset)")


def _last_frame(page) -> dict:
    return page.evaluate("window.swarmView.lastFrame")


def _tlog_positions(path: Path) -> list[tuple[float, float, float]]:
    """``(unix time, lat, lon)`` of every GLOBAL_POSITION_INT the vehicle sent."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while True:
        msg = m.recv_match(type="GLOBAL_POSITION_INT", blocking=False)
        if msg is None:
            break
        out.append((msg._timestamp, msg.lat / 1e7, msg.lon / 1e7))
    return out


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory, browser):
    """A demo flown with a page open on its view; yields what the checks need."""
    from lab.demo import run_demo

    tmp = tmp_path_factory.mktemp("view-demo")
    out, said = tmp / "run", _Said()
    result = {}
    th = threading.Thread(target=lambda: result.setdefault("rc", run_demo(
        ROOT / "scenarios" / "paper-horizontal.toml", speedup=8.0, out=out, duration_s=120.0, out_stream=said,
        view=("127.0.0.1", 0), keep_going=True)), daemon=True)
    th.start()
    deadline = time.monotonic() + 60.0
    while "view: http" not in said.text():
        assert time.monotonic() < deadline and th.is_alive(), said.text()
        time.sleep(0.1)
    url = next(w for w in said.text().split() if w.startswith("http://"))
    yield {"url": url, "out": out, "said": said, "thread": th, "tmp": tmp}
    th.join(90.0)
    assert not th.is_alive()


def test_live_page_shows_the_run_and_takes_commands(demo_run, browser):
    url = demo_run["url"]
    base = url.split("/#")[0]
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    page.on("websocket", lambda ws: requests.append(ws.url))
    page.goto(url)
    _wait(page, "document.body.dataset.connected === '1' && Number(document.body.dataset.t) > 12", 40)
    assert _data(page)["mode"] == "live" and _data(page)["commands"] == "1"

    # The counts shown are the frame's; the vehicles are where their tlogs put them then.
    both = page.evaluate("({f: window.swarmView.lastFrame, d: Object.assign({}, document.body.dataset)})")
    f, d = both["f"], both["d"]     # read together: a frame may arrive between two reads
    assert int(d["vehicles"]) == len([v for v in f["vehicles"] if v["x"] is not None]) == 4
    assert int(d["targets"]) == len(f["targets"]) >= 1
    assert int(d["agent-tracks"] if "agent-tracks" in d else d["agentTracks"]) == len(f["agent_tracks"])
    assert int(d["detections"]) == len(f["detections"])
    with urllib.request.urlopen(base + "/state.json", timeout=5) as r:
        state = json.loads(r.read())
    assert state["mode"] == "live" and state["last_frame"]["seq"] >= f["seq"]
    rows = page.eval_on_selector_all("#vehicles tr[data-sysid]", "rs => rs.map(r => r.dataset.sysid)")
    assert sorted(int(s) for s in rows) == [1, 2, 3, 4]
    demo_run["frame"] = f        # checked against the tlogs once the run has closed them
    # The table shows each vehicle's mode and state as the frame has them.
    for v in f["vehicles"]:
        text = page.inner_text(f"#vehicles tr[data-sysid='{v['sysid']}']")
        assert v["mode"] in text, (v, text)
    page.screenshot(path=str(demo_run["tmp"] / "view-live.png"))

    # A command from the page: hold vehicle 2, then resume it; each answered.
    page.click("#vehicles tr[data-sysid='2'] button.cmd[data-action='hold']")
    _wait(page, "(document.body.dataset.lastAck || '').includes('\"hold\"')", 20)
    ack = json.loads(_data(page)["lastAck"])
    assert ack["ok"] is True and ack["results"] == {"2": "ok"}, ack
    _wait(page, "window.swarmView.lastFrame.vehicles[1].state === 'held'", 10)
    page.click("#vehicles tr[data-sysid='2'] button.cmd[data-action='resume']")
    _wait(page, "(document.body.dataset.lastAck || '').includes('\"resume\"')", 20)
    assert json.loads(_data(page)["lastAck"])["ok"] is True
    _wait(page, "window.swarmView.lastFrame.vehicles[1].state === 'flying'", 20)

    # A no-fly box drawn on the map: sent, answered with the cells it blocked, and the
    # page's obstacles grow with the new static.
    # (the rectangles are merged anew, so their number may not grow: their area does)
    area_js = "window.swarmView.staticMsg.obstacles.reduce((a, r) => a + (r[2] - r[0]) * (r[3] - r[1]), 0)"
    area_before = page.evaluate(area_js)
    page.click("#nofly")
    box = page.locator("#map").bounding_box()
    cx, cy = box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5
    page.mouse.move(cx - 30, cy - 30)
    page.mouse.down()
    page.mouse.move(cx + 30, cy + 30, steps=5)
    page.mouse.up()
    page.click("#nofly-send")
    _wait(page, "(document.body.dataset.lastAck || '').includes('\"obstacle\"')", 20)
    ack = json.loads(_data(page)["lastAck"])
    assert ack["ok"] is True and ack["results"]["cells"] > 0, ack
    cell_m = page.evaluate("window.swarmView.staticMsg.cell_m")
    expect = area_before + ack["results"]["cells"] * cell_m * cell_m
    _wait(page, f"Math.abs({area_js} - {expect}) < 1", 10)

    # Reload: the page connects again and frames go on.
    seq = _last_frame(page)["seq"]
    page.reload()
    _wait(page, f"document.body.dataset.connected === '1' && Number(document.body.dataset.seq) > {seq}", 20)
    # A dropped websocket: the page reconnects by itself.
    frames = int(_data(page)["frames"])
    assert _drop_pages(demo_run) >= 1
    _wait(page, f"document.body.dataset.connected === '1' && Number(document.body.dataset.frames) > {frames + 3}",
          20)

    # Without the token: commands are off, and one forced through is refused.
    bare = browser.new_page()
    bare.goto(base + "/")
    _wait(bare, "document.body.dataset.connected === '1' && Number(document.body.dataset.frames) > 0")
    assert _data(bare)["commands"] != "1"
    assert bare.is_disabled("#all-rtl")
    bare.evaluate("window.swarmView.send({type: 'command', id: 'forced', action: 'rtl', sysids: 'all', token: ''})")
    _wait(bare, "(document.body.dataset.lastAck || '').includes('forced')")
    assert "token" in json.loads(_data(bare)["lastAck"])["error"]
    bare.close()

    # Nothing but the server was asked for anything.
    assert requests and all(u.startswith(("http://127.0.0.1:", "ws://127.0.0.1:", "data:", "blob:"))
                            for u in requests), requests
    page.close()


def _drop_pages(demo_run) -> int:
    """Close every page's websocket on the run's view server (found through the thread's
    station: the one ViewServer of this process that is running)."""
    import gc

    from gcs.view.server import ViewServer

    servers = [o for o in gc.get_objects() if isinstance(o, ViewServer) and o.running]
    assert len(servers) == 1, servers
    return servers[0].disconnect_all()


def test_another_origin_is_refused(demo_run, browser):
    """A page of another origin (another server on loopback) opening the view's websocket."""
    from aiohttp import web

    target = demo_run["url"].split("/#")[0].replace("http://", "ws://") + "/ws"
    html = f"""<html><body><script>
      const ws = new WebSocket({json.dumps(target)});
      ws.onopen = () => {{ ws.send(JSON.stringify({{type: 'command', id: 'x', action: 'rtl', sysids: 'all',
                                                   token: 'guess'}})); document.body.dataset.result = 'open'; }};
      ws.onerror = () => {{ document.body.dataset.result = 'refused'; }};
    </script></body></html>"""
    import asyncio

    started, box = threading.Event(), {}

    def serve():          # the other origin's server, on a loop of its own thread
        loop = asyncio.new_event_loop()
        runner = web.AppRunner(web.Application())
        async def page(request):
            return web.Response(text=html, content_type="text/html")

        runner.app.router.add_get("/", page)
        loop.run_until_complete(runner.setup())
        site = web.TCPSite(runner, "127.0.0.1", 0)
        loop.run_until_complete(site.start())
        box.update(loop=loop, port=site._server.sockets[0].getsockname()[1])
        started.set()
        loop.run_forever()
        loop.run_until_complete(runner.cleanup())
        loop.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    assert started.wait(10.0)
    port = box["port"]
    try:
        base = demo_run["url"].split("/#")[0]
        with urllib.request.urlopen(base + "/state.json", timeout=5) as r:
            before = json.loads(r.read())["refused_origin"]
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{port}/")
        _wait(page, "document.body.dataset.result !== undefined", 10)
        assert _data(page)["result"] == "refused"
        with urllib.request.urlopen(base + "/state.json", timeout=5) as r:
            assert json.loads(r.read())["refused_origin"] == before + 1
        page.close()
    finally:
        box["loop"].call_soon_threadsafe(box["loop"].stop)
        th.join(5.0)


def test_the_page_shows_the_vehicles_where_their_tlogs_put_them(demo_run):
    from gcs.scenario import load_scenario

    demo_run["thread"].join(90.0)        # the hub flushes its tlogs now and then, and at the end
    assert not demo_run["thread"].is_alive()
    f = demo_run["frame"]
    origin = load_scenario(ROOT / "scenarios" / "paper-horizontal.toml").mission.area.origin
    for v in f["vehicles"]:
        # The position shown is one the vehicle sent within a second of the frame (the
        # hub's snapshot when the frame was built), to the decimetre the frame rounds to.
        pts = [p for p in _tlog_positions(demo_run["out"] / f"vehicle_{v['sysid']:03d}.tlog")
               if abs(p[0] - f["wall"]) < 1.0]
        assert pts, v["sysid"]
        xy = origin.latlon_to_xy(np.array([p[1:] for p in pts]))
        gap = np.min(np.hypot(xy[:, 0] - v["x"], xy[:, 1] - v["y"]))
        assert gap < 0.2, (v, gap)


def test_replay_of_the_demo_gives_the_same_frames_twice(demo_run, browser):
    from gcs.view.replay import RunReplay
    from gcs.view.server import ViewServer

    demo_run["thread"].join(90.0)
    assert not demo_run["thread"].is_alive()
    replay = RunReplay.open(demo_run["out"])
    server = ViewServer(replay).start()
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(server.url)
        _wait(page, "document.body.dataset.connected === '1' && document.body.dataset.mode === 'replay'")
        t0, t1 = replay.span
        assert t1 - t0 > 40.0

        def frame_at(t: float) -> dict:
            page.evaluate("window.swarmView.send({type: 'replay', op: 'pause'})")
            page.evaluate(f"window.swarmView.send({{type: 'replay', op: 'seek', t: {t}}})")
            _wait(page, f"Math.abs(Number(document.body.dataset.t) - {t}) < 0.01")
            time.sleep(0.5)      # a few frames at that instant
            f = _last_frame(page)
            return {k: v for k, v in f.items() if k not in ("seq", "replay")}

        a = frame_at(t0 + 30.0)
        b = frame_at(t0 + 10.0)
        c = frame_at(t0 + 30.0)
        assert a == c and a != b
        assert a["counts"]["vehicles"] == 4 and a["truth"] is not None
        page.evaluate("window.swarmView.send({type: 'replay', op: 'speed', speed: 8})")
        page.evaluate("window.swarmView.send({type: 'replay', op: 'play'})")
        _wait(page, f"Number(document.body.dataset.t) > {t0 + 35.0}", 10)
        page.screenshot(path=str(demo_run["tmp"] / "view-replay.png"))
        page.close()
    finally:
        server.close()


def test_the_page_keeps_twenty_frames_per_second_under_the_issue_load(tmp_path, browser):
    from lab.bench.view import HeavyRun, measure_page

    run = HeavyRun(np.random.default_rng(7))
    r = measure_page(run, seconds=5.0, screenshot=tmp_path / "view-heavy.png", browser=browser)
    assert r["counts"] == {"v": "50", "t": "100", "d": "60"}, r
    assert r["fps"] >= 20.0, r
    assert r["frames_per_s"] >= 4.0, r
