"""Operator commands from the view in a live run (the simulator as a child process, the
ground station in this process, a websocket client as the page; all on loopback): a held
vehicle circles where it was, a resumed one goes on with its mission, one sent home flies
home, as the simulator's truth shows; the brain sends a held vehicle nothing; a no-fly box
drawn by the operator replans the one vehicle whose path crosses it, around it, and every
page gets the new obstacles; commands without the token are refused; the token is in no
file of the run folder."""

from __future__ import annotations

import asyncio
import io
import json
import threading
import time
from pathlib import Path

import aiohttp
import numpy as np
import pytest

from gcs.runfolder import read_jsonl
from lab.demo import run_demo


class _Said(io.StringIO):
    """The run's terminal, readable while it runs."""

    def __init__(self) -> None:
        super().__init__()
        self.lock = threading.Lock()

    def write(self, s):
        with self.lock:
            return super().write(s)

    def text(self) -> str:
        with self.lock:
            return self.getvalue()


async def _drive(said: _Said, plan: list[tuple[float, str, list[int]]], *, wall_s: float) -> dict:
    """Connect as the page once the URL is said, send each ``(feed t, action, sysids)`` when
    the frames' clock passes it, and keep every frame's vehicle states and every ack."""
    deadline = time.monotonic() + wall_s
    while "view: http" not in said.text():
        assert time.monotonic() < deadline, said.text()
        await asyncio.sleep(0.1)
    url = next(w for w in said.text().split() if w.startswith("http://"))
    base, token = url.split("/#token=")
    seen = {"acks": [], "states": [], "frames": 0, "refused": None, "statics": []}
    async with aiohttp.ClientSession() as sess:
        async with sess.ws_connect(base + "/ws") as ws:
            await ws.send_json({"type": "hello", "token": token})
            todo = list(plan)
            sent_bad = False
            while time.monotonic() < deadline:
                try:
                    msg = await ws.receive(timeout=2.0)
                except asyncio.TimeoutError:
                    continue
                if msg.type != aiohttp.WSMsgType.TEXT:
                    break                       # the run ended and closed the view
                d = json.loads(msg.data)
                if d["type"] == "ack":
                    if d["id"] == "bad":
                        seen["refused"] = d
                    else:
                        seen["acks"].append(d)
                    continue
                if d["type"] == "static":
                    seen["statics"].append(d)
                    continue
                if d["type"] != "frame" or d["t"] is None:
                    continue
                seen["frames"] += 1
                seen["states"].append((d["t"], {v["sysid"]: v["state"] for v in d["vehicles"]}))
                if not sent_bad:
                    await ws.send_json({"type": "command", "id": "bad", "action": "rtl", "sysids": "all",
                                        "token": token[:-1]})
                    sent_bad = True
                while todo and d["t"] >= todo[0][0]:
                    t, action, what = todo.pop(0)
                    extra = {"rect": what} if action == "obstacle" else {"sysids": what}
                    await ws.send_json({"type": "command", "id": f"{action}-{t:g}", "action": action,
                                        "token": token, **extra})
    seen["token"] = token
    return seen


def missions_of(events, sysid):
    return [e for e in events if e["kind"] == "mission" and e["sysid"] == sysid]


@pytest.mark.slow
def test_hold_resume_and_rtl_from_the_view_are_flown(write_scenario, tmp_path):
    # The simulator also reports a pop-up obstacle on its feed at 30 s, off every path.
    faults = '[faults]\nevents = [ { t = 30.0, kind = "obstacle", rect = [600.0, 1050.0, 700.0, 1150.0] } ]\n\n'
    path = write_scenario(agents=((100.0, 300.0), (100.0, 600.0), (100.0, 900.0)),
                          targets=((1900.0, 300.0, 0.0, 0.0), (1900.0, 600.0, 0.0, 0.0), (1900.0, 900.0, 0.0, 0.0)),
                          density=0.0, duration=80.0, faults=faults)
    out, said = tmp_path / "run", _Said()
    result = {}
    demo = threading.Thread(target=lambda: result.setdefault("rc", run_demo(
        path, speedup=8.0, out=out, duration_s=80.0, out_stream=said, view=("127.0.0.1", 0))), daemon=True)
    demo.start()
    # A no-fly box across vehicle 3's line (y = 900) well ahead of it, at 25 s.
    box = [1300.0, 800.0, 1450.0, 1000.0]
    plan = [(15.0, "hold", [1]), (20.0, "rtl", [2]), (25.0, "obstacle", box), (40.0, "resume", [1])]
    seen = asyncio.run(_drive(said, plan, wall_s=90.0))
    demo.join(60.0)
    assert not demo.is_alive(), said.text()[-2000:]
    text = said.text()

    # Every command accepted by its vehicle; the one without the token refused.
    acks = {a["action"]: a for a in seen["acks"]}
    assert set(acks) == {"hold", "rtl", "resume", "obstacle"}, (seen["acks"], text[-2000:])
    assert all(a["ok"] and a["results"] == {str(a["sysids"][0]): "ok"} for k, a in acks.items() if k != "obstacle"), \
        acks
    # The obstacle: 3 x 4 cells of 50 m blocked, vehicle 3 replanned, every page told.
    ob = acks["obstacle"]
    assert ob["ok"] and ob["results"]["cells"] == 12 and ob["results"]["touched"] == [3], ob
    assert len(seen["statics"]) >= 2
    def area(static):
        return sum((r[2] - r[0]) * (r[3] - r[1]) for r in static["obstacles"])

    assert any(abs(area(st) - area(seen["statics"][0]) - 12 * 50.0 * 50.0) < 1.0 for st in seen["statics"][1:])
    assert seen["refused"] is not None and seen["refused"]["ok"] is False and "token" in seen["refused"]["error"]

    # The page saw the states: held, then flying again after the resume; returning.
    states = seen["states"]
    assert any(s[1] == "held" for t, s in states if 16 < t < 40), states[:5]
    assert any(s[2] == "returning" for t, s in states if t > 22)
    assert any(s[1] == "flying" for t, s in states if t > 45)

    events = read_jsonl(out / "events.jsonl")
    ops = [e for e in events if e["kind"] == "operator"]
    assert [(e["action"], e["sysids"]) for e in ops] == [("hold", [1]), ("rtl", [2]), ("obstacle", [3]),
                                                        ("resume", [1])]
    assert [e["results"] for e in ops if e["action"] != "obstacle"] == [{"1": "ok"}, {"2": "ok"}, {"1": "ok"}]
    obst = [e for e in events if e["kind"] == "obstacle"]
    assert [e["source"] for e in obst] == ["operator", "feed"], obst
    assert obst[0]["touched"] == [3]
    # The simulator's: through its feed to the brain, 2 x 2 cells, nobody's path.
    assert obst[1]["cells"] == 4 and obst[1]["touched"] == [] and abs(obst[1]["feed_t"] - 30.0) < 0.2
    t_box = obst[0]["feed_t"]
    after = [e for e in missions_of(events, 3) if e["t"] >= t_box]
    assert after and after[0]["t"] <= t_box + 5.0 + 1.0, "vehicle 3 not replanned within one replan period"
    from planner.grid import OccupancyGrid
    from planner.waypoints import segment_clear

    blocked = np.zeros((24, 40), bool)
    blocked[16:20, 26:29] = True
    only = OccupancyGrid.from_array(blocked, cell_m=50.0)
    wps = np.array(after[0]["waypoints"])
    assert all(segment_clear(only, wps[k], wps[k + 1]) for k in range(len(wps) - 1)), wps
    control = [e for e in events if e["kind"] == "control"]
    t_hold = next(e["feed_t"] for e in control if e["sysid"] == 1 and not e["commandable"])
    t_back = next(e["feed_t"] for e in control if e["sysid"] == 1 and e["commandable"])
    assert 14.0 <= t_hold < t_back and 39.0 <= t_back < 50.0, control
    # Nothing sent to vehicle 1 while it was held, nor to vehicle 2 once sent home.
    missions = [e for e in events if e["kind"] == "mission"]
    assert not [e for e in missions if e["sysid"] == 1 and t_hold <= e["t"] < t_back]
    t_rtl = next(e["feed_t"] for e in control if e["sysid"] == 2 and not e["commandable"])
    assert not [e for e in missions if e["sysid"] == 2 and e["t"] >= t_rtl]

    # What the aircraft flew (the simulator's truth).
    truth = read_jsonl(out / "sim" / "truth.jsonl")
    t = np.array([line["t"] for line in truth])
    xy = np.array([[[a["x"], a["y"]] for a in line["agents"]] for line in truth])     # (K, 3, 2)

    def at(time_s):
        return int(np.searchsorted(t, time_s))

    # Held: circles where it was (within a loiter's reach of the point it was held at).
    k0, k1 = at(t_hold + 2.0), at(t_back - 1.0)
    held = xy[k0:k1, 0]
    assert len(held) > 10
    assert np.max(np.linalg.norm(held - xy[at(t_hold), 0], axis=1)) < 250.0
    # Resumed: on towards its target (1900, 300), well past where it circled.
    assert xy[-1, 0, 0] > xy[at(t_back), 0, 0] + 400.0
    # Sent home: back towards its launch point (100, 600).
    home = np.array([100.0, 600.0])
    d_then = np.linalg.norm(xy[at(t_rtl), 1] - home)
    d_end = np.linalg.norm(xy[-1, 1] - home)
    # (it circles home at its RTL radius, 80 m; how far out it was depends on the load:
    # the simulator and the ground station share two cores)
    # It ends circling home at its RTL radius (80 m). Under load the ground station may
    # have started the aircraft late, so at the command it may still have been near home.
    assert d_end < 150.0 and (d_then < 150.0 or d_end < 0.5 * d_then), (d_then, d_end)

    # The token never reached a file.
    for f in out.rglob("*"):
        if f.is_file():
            assert seen["token"].encode() not in f.read_bytes(), f
    assert Path(out / "report.md").exists()
