"""The live run's operator view: frames published from the run's loop, and the page's
commands carried out (:mod:`gcs.view` serves the page; :mod:`.operator` sends the commands).

Frames are built on the run's own thread, where the brain and the hub's snapshots are
consistent, at :data:`gcs.view.protocol.FRAME_HZ`; publishing one only schedules it on the
server's thread, so a slow or stuck browser never slows the loop.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..brain import ObstacleReport
from ..view.live import LiveView
from ..view.protocol import FRAME_HZ
from ..view.server import ViewServer
from .operator import RELEASING, OperatorDesk

__all__ = ["StationView"]


class StationView:
    """The view of one live run (``_Station`` in :mod:`.run` owns one when ``--view``).

    Parameters
    ----------
    station : gcs.live.run._Station
        The run: its brain, hub, recorder, journal, uploads, control watch and releases
        are read, and the operator's releases written through it.
    address : (str, int)
        Where to serve (port 0: a free one).
    name : str
        The page's title.
    truth_path : Path, optional
        The simulator's ``truth.jsonl`` (a demo).
    """

    def __init__(self, station, address: tuple[str, int], *, name: str = "", truth_path: Path | None = None) -> None:
        self.st = station
        self.name = name
        self.view = LiveView(station.scenario, station.brain.grid, name=name, truth_path=truth_path)
        self.server = ViewServer(self.view, host=address[0], port=address[1]).start()
        self.desk = OperatorDesk(station.hub)
        self.orders: dict[int, tuple] = {}          # sysid -> (order it holds, items uploaded)
        self.by_operator: dict[int, str] = {}       # sysid -> action that released it (hold, rtl)
        self.detections = np.zeros((0, 2))
        self.scan_t: float | None = None
        self._next = 0.0

    @property
    def url(self) -> str:
        return self.server.url

    # -- what the run tells it -----------------------------------------------------------
    def on_scan(self, scan) -> None:
        self.detections = np.asarray(scan.detections, dtype=float).reshape(-1, 2)
        self.scan_t = float(scan.t)

    def on_uploaded(self, sysid: int, order, n_items: int) -> None:
        self.orders[sysid] = (order, int(n_items))

    # -- the loop ------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Carry out the page's commands; publish a frame when one is due."""
        self.commands()
        if now >= self._next:
            # On a fixed beat, not "period after the last": a late frame does not delay the rest.
            self._next = max(self._next + 1.0 / FRAME_HZ, now)
            self.publish()

    def publish(self) -> None:
        st = self.st
        vehicles = st.hub.vehicles()
        t = st.fclock.now(st.clock()) if st.brain.t is not None else None
        frame = self.view.frame(t=t, rate=st.fclock.rate if st.brain.t is not None else None, wall=time.time(),
                                now=time.monotonic(), vehicles=vehicles, to_xy=st.frame.latlon_to_xy, missions=self.orders,
                                states=self.states(vehicles), brain=st.brain, detections=self.detections,
                                scan_t=self.scan_t)
        self.server.publish(frame)

    def states(self, vehicles: dict) -> dict:
        """Per sysid: ``(state, why)`` as the page shows it."""
        st, out = self.st, {}
        for sysid in range(1, st.n + 1):
            v = vehicles.get(sysid)
            if sysid not in st.released:
                self.by_operator.pop(sysid, None)      # back on its mission
            if v is None:
                out[sysid] = ("waiting", "not heard yet")
            elif not v.link_ok or sysid - 1 in st.brain.offline:
                out[sysid] = ("offline", "no HEARTBEAT: link lost")
            elif sysid in st.released:
                out[sysid] = (RELEASING.get(self.by_operator.get(sysid), "released"), st.released[sysid])
            elif st.ground.on_ground(sysid):
                out[sysid] = ("on-ground", st.ground.status(sysid) or "")
            elif sysid not in st.started:
                out[sysid] = ("waiting", "not started yet")
            else:
                out[sysid] = ("flying", "")
        return out

    # -- operator commands ---------------------------------------------------------------
    def obstacles_changed(self) -> None:
        """The brain's grid changed: every page gets the new obstacles."""
        self.view.set_grid(self.st.scenario, self.st.brain.grid, name=self.name)
        self.server.update_static()

    def obstacle(self, command: dict, reply) -> None:
        """The operator's no-fly rectangle: given to the brain at once, answered with what
        it blocked and whom it replans."""
        st = self.st
        report = ObstacleReport(st.brain.t if st.brain.t is not None else 0.0, command["rect"], source="operator",
                                name=command["id"])
        out = st.on_obstacle(report)
        results = {"cells": out["cells"], "touched": out["touched"], "inside": out["inside"]}
        record = {"id": command["id"], "action": "obstacle", "sysids": out["touched"], "state": "done",
                  "results": results, "rect": list(command["rect"]), "wall": round(time.time(), 3)}
        st.rec.event("operator", **record)
        self.view.record_command(record)
        reply({"type": "ack", "id": command["id"], "action": "obstacle", "sysids": out["touched"],
               "ok": out["cells"] > 0, "results": results,
               "error": "" if out["cells"] > 0 else "no free cell of the grid is in that rectangle"})

    def commands(self) -> None:
        st = self.st
        for command, reply in self.view.take_commands():
            if command["action"] == "obstacle":
                self.obstacle(command, reply)
                continue
            heard = sorted(s for s, v in st.hub.vehicles().items() if 1 <= s <= st.n and v.link_ok)
            cmd = self.desk.send(command, reply, heard=heard, wall=time.time())
            if cmd.action in RELEASING:
                for sysid in cmd.sysids:
                    self.release(sysid, cmd.action)
            self.view.record_command(cmd.record("pending"))
            st.say(f"operator: {cmd.action} {', '.join(f'v{s}' for s in cmd.sysids) or '(no vehicle heard)'}")
        for cmd in self.desk.done():
            if cmd.action in RELEASING:
                for sysid in cmd.sysids:
                    st.control.operator_answered(sysid, time.monotonic())
            record = cmd.record("done")
            st.rec.event("operator", **record)
            self.view.record_command(record)
            ok = bool(cmd.sysids) and all(r == "ok" for r in cmd.results.values())
            cmd.reply({"type": "ack", "id": cmd.id, "action": cmd.action, "sysids": list(cmd.sysids), "ok": ok,
                       "results": record["results"],
                       "error": "" if ok else ("no vehicle heard" if not cmd.sysids else "not every vehicle accepted")})
            st.say(f"operator: {cmd.action}: " + ", ".join(f"v{s} {r}" for s, r in sorted(cmd.results.items())))

    def release(self, sysid: int, action: str) -> None:
        """Take ``sysid`` out of the plan for the operator's ``action`` (module docstring
        of :mod:`.operator`)."""
        st = self.st
        why = f"operator: {action}"
        agent = sysid - 1
        self.by_operator[sysid] = action
        if sysid in st.released and st.released[sysid] == why:
            return
        st.control.operator_release(sysid)
        st.brain.on_control(agent, commandable=False, why=why)
        if st.journal_started:
            st.journal.control(agent, commandable=False, t=st.brain.t, why=why)
        st.released[sysid] = why
        if st.uploads.drop_pending(sysid):
            st.rec.event("order-dropped", sysid=sysid, why=why)
        st.rec.event("control", sysid=sysid, commandable=False, mode="", armed=None, why=why, feed_t=st.brain.t)

    def close(self) -> None:
        self.server.close()
