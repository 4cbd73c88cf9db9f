"""The live run's side of the operator view: frames from what the ground station holds
now, and the operator's commands handed from the server's thread to the run's loop.

:class:`LiveView` is the frame source a :class:`gcs.view.server.ViewServer` serves in a
live run. The run's loop calls :meth:`LiveView.frame` (on its own thread: the brain and the
hub's snapshots are read there, never from the server's thread) and publishes the result;
the server calls :meth:`LiveView.submit_command` from its thread, and the loop takes the
commands with :meth:`LiveView.take_commands` (a thread-safe queue between the two).
"""

from __future__ import annotations

import json
import math
import queue
from collections import deque
from pathlib import Path

import numpy as np

from .protocol import link_health
from .scene import agent_track_rows, heading_or_none, mission_current, static_message, target_track_rows, truth_rows

__all__ = ["LiveView", "TruthTail"]

#: Seconds of trail kept per vehicle, and the spacing of its points (feed s).
TRAIL_S = 60.0
TRAIL_STEP_S = 1.0
#: Replans and commands a frame carries (newest last).
RECENT = 10


class TruthTail:
    """The last complete line of a growing ``truth.jsonl`` (a demo's simulator writes it
    while the run goes on): read incrementally, a partial last line left for later."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._pos = 0
        self._rest = b""
        self.last: dict | None = None

    def poll(self) -> dict | None:
        """The newest truth line (None before the file has one)."""
        try:
            with open(self.path, "rb") as f:
                f.seek(self._pos)
                data = f.read()
        except OSError:
            return self.last
        self._pos += len(data)
        lines = (self._rest + data).split(b"\n")
        self._rest = lines.pop()          # empty, or a line still being written
        for raw in reversed(lines):
            if raw.strip():
                try:
                    self.last = json.loads(raw)
                    break
                except ValueError:
                    continue
        return self.last


class LiveView:
    """Frames of a live run, and the operator's commands on their way to it.

    Parameters
    ----------
    scenario : gcs.scenario.Scenario
    grid : planner.grid.OccupancyGrid
        The grid the brain plans on.
    name : str
        What the page's title says.
    truth_path : Path, optional
        The simulator's ``truth.jsonl`` (a demo): frames carry its last line as ``truth``.
    """

    mode = "live"

    def __init__(self, scenario, grid, *, name: str = "", truth_path: Path | None = None) -> None:
        self.n = len(scenario.mission.agents)
        self._static = static_message(scenario, grid, mode="live", name=name)
        self._inbox: queue.Queue = queue.Queue()
        self._trails: dict[int, deque] = {}
        self._trail_t: dict[int, float] = {}
        self._wps: dict[int, tuple] = {}              # sysid -> (order, its waypoints as rows)
        self.commands: deque = deque(maxlen=RECENT)   # the protocol's command records
        self.truth = TruthTail(truth_path) if truth_path is not None else None
        self.seq = 0

    def set_grid(self, scenario, grid, *, name: str = "") -> None:
        """The brain's grid changed (an obstacle appeared): the ``static`` message anew."""
        self._static = static_message(scenario, grid, mode="live", name=name)

    # -- the server's thread -------------------------------------------------------------
    def static(self, *, commands: bool) -> dict:
        return dict(self._static, commands=bool(commands))

    def submit_command(self, command: dict, reply) -> None:
        """Queue a checked command for the run's loop; ``reply(ack)`` answers the page.

        Raises
        ------
        ValueError
            A vehicle this run does not have.
        """
        sysids = command["sysids"]
        if sysids != "all":
            bad = [s for s in sysids if not 1 <= s <= self.n]
            if bad:
                raise ValueError(f"no vehicle {', '.join(map(str, bad))} in this mission (1-{self.n})")
        self._inbox.put((command, reply))

    # -- the run's thread ----------------------------------------------------------------
    def take_commands(self) -> list[tuple[dict, object]]:
        """Commands waiting, oldest first, each with its ``reply``."""
        out = []
        while True:
            try:
                out.append(self._inbox.get_nowait())
            except queue.Empty:
                return out

    def _trail(self, sysid: int, t: float | None, x: float, y: float) -> list:
        trail = self._trails.setdefault(sysid, deque())
        t = 0.0 if t is None else t
        if not trail or t - self._trail_t.get(sysid, -math.inf) >= TRAIL_STEP_S:
            trail.append((t, [int(round(x)), int(round(y))]))    # whole metres: integers serialise fast
            self._trail_t[sysid] = t
        while trail and t - trail[0][0] > TRAIL_S:
            trail.popleft()
        return [p for _, p in trail]

    def frame(self, *, t: float | None, rate: float | None, wall: float, now: float, vehicles: dict, to_xy=None,
              missions: dict, states: dict, brain, detections, scan_t: float | None) -> dict:
        """The protocol's ``frame`` now.

        Parameters
        ----------
        t : float or None
            Feed time (the mission clock).
        rate : float or None
            Feed seconds per wall second.
        wall, now : float
            Unix time, and the hub's clock (``time.monotonic``) its snapshots are stamped in.
        vehicles : dict of int to gcs.mavlink.VehicleSnapshot
            The hub's vehicles.
        to_xy : callable, optional
            ``to_xy(ndarray of shape (K, 2) lat, lon deg) -> (K, 2)`` ENU m (the mission's
            frame); without it, the snapshots' own ``x_m``/``y_m`` (a hub given the origin).
        missions : dict of int to (MissionOrder, int)
            Per sysid: the order its vehicle holds and the number of items uploaded.
        states : dict of int to (str, str)
            Per sysid: its state (:data:`gcs.view.protocol.VEHICLE_STATES`) and why.
        brain : gcs.brain.Brain
        detections : ndarray of shape (K, 2)
            The last scan's detections (ENU m).
        scan_t : float or None
        """
        self.seq += 1
        xy = {}
        have = [s for s, v in vehicles.items() if v.lat is not None and 1 <= s <= self.n]
        if have and to_xy is not None:
            pts = to_xy(np.array([[vehicles[s].lat, vehicles[s].lon] for s in have], dtype=float))
            xy = {s: (float(p[0]), float(p[1])) for s, p in zip(have, np.asarray(pts).reshape(-1, 2))}
        elif have:
            xy = {s: (float(vehicles[s].x_m), float(vehicles[s].y_m)) for s in have if vehicles[s].x_m is not None}
        rows = []
        for sysid in range(1, self.n + 1):
            v = vehicles.get(sysid)
            rows.append(self._vehicle_row(sysid, v, xy.get(sysid), t, now, missions.get(sysid), states.get(sysid),
                                          brain))
        targets = target_track_rows(brain.target_estimates, brain.target_ids_by_label())
        agent_tracks = agent_track_rows(brain.agent_estimates)
        dets = np.round(np.asarray(detections, dtype=float).reshape(-1, 2), 1).tolist()
        replans = [{"t": round(r.t, 2), "plan": r.plan_index, "reasons": list(r.reasons),
                    "compute_ms": round(r.compute_s * 1e3, 1), "assignments": [[a, tid] for a, tid in r.assignments]}
                   for r in brain.replans[-RECENT:]]
        truth = truth_rows(self.truth.poll()) if self.truth is not None else None
        return {"type": "frame", "seq": self.seq, "t": None if t is None else round(t, 2),
                "wall": round(wall, 3), "rate": None if rate is None else round(rate, 2),
                "vehicles": rows, "targets": targets, "agent_tracks": agent_tracks,
                "detections": dets, "scan_t": scan_t, "replans": replans, "commands": list(self.commands),
                "truth": truth,
                "counts": {"vehicles": sum(1 for r in rows if r["x"] is not None), "targets": len(targets),
                           "agent_tracks": len(agent_tracks), "detections": len(dets)},
                "replay": None}

    def _vehicle_row(self, sysid: int, v, xy, t, now: float, mission, state, brain) -> dict:
        agent = sysid - 1
        st, why = state or ("waiting", "not heard yet")
        row = {"sysid": sysid, "x": None, "y": None, "alt": None, "heading_deg": None, "mode": None, "armed": None,
               "speed": None, "battery": None, "voltage": None, "link": "lost", "age_s": None, "gps_fix": None,
               "text": "", "state": st, "why": why, "target": brain.assignment.get(agent), "trail": [],
               "mission": None}
        if v is not None:
            age = max(0.0, now - v.last_heartbeat) if v.last_heartbeat else None
            row.update(mode=v.mode or None, armed=bool(v.armed), alt=_r(v.alt_rel_m), heading_deg=heading_or_none(
                v.heading_deg), speed=_r(v.groundspeed_mps), battery=v.battery_remaining, voltage=_r(v.voltage_v, 2),
                link=link_health(age, v.link_ok), age_s=_r(age, 2), gps_fix=v.gps_fix, text=v.last_text or "")
            if xy is not None:
                row["x"], row["y"] = round(xy[0], 1), round(xy[1], 1)
                row["trail"] = self._trail(sysid, t, xy[0], xy[1])
        if mission is not None:
            order, items = mission
            wps = self._waypoints(sysid, order)
            row["mission"] = {"waypoints": wps, "current": mission_current(getattr(v, "mission_seq", None), items,
                                                                           len(wps)),
                              "loiter_radius_m": _r(order.loiter_radius_m), "plan": order.plan_index,
                              "target": order.target_id}
        return row

    def _waypoints(self, sysid: int, order) -> list:
        """The order's waypoints in whole metres, made once per order (not per frame)."""
        cached = self._wps.get(sysid)
        if cached is None or cached[0] is not order:
            cached = (order, np.rint(np.asarray(order.waypoints, dtype=float)).astype(int).tolist())
            self._wps[sysid] = cached
        return cached[1]

    def record_command(self, record: dict) -> None:
        """A command's record (the protocol's ``commands`` rows), updated in place as it ends."""
        for i, c in enumerate(self.commands):
            if c["id"] == record["id"] and c["wall"] == record["wall"]:
                self.commands[i] = record
                return
        self.commands.append(record)


def _r(v, nd: int = 1):
    return None if v is None else round(float(v), nd)
