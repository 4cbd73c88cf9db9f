"""The replay of a run folder: the view protocol's ``static`` and ``frame`` messages
(:mod:`.protocol`) at any feed time of a finished or killed run.

:meth:`RunReplay.open` reads the whole folder once and indexes it on sorted keys;
:meth:`RunReplay.frame_at` then only bisects and copies, about a millisecond for 50
vehicles (a few more when Python's garbage collector runs over a large heap: a server can
``gc.freeze()`` after opening), so the page's play, pause, speed and time slider are
cheap. A frame depends on its arguments alone (the same arguments give an equal dict, a
new one each time: the caller may keep or change it).

Where each part of a frame comes from
-------------------------------------
``vehicles``
    A live folder (it has ``vehicle_NNN.tlog``): each vehicle's tlog, folded message by
    message exactly as the hub folds them (:class:`gcs.mavlink.vehicles.VehicleRecord`:
    only messages from the vehicle's autopilot, ``srcSystem`` its sysid and the component
    of its first autopilot HEARTBEAT; the GCS's own packets in the tlog are skipped). The
    state shown is the last one at or before ``wall(t)``. ``speed`` is ``VFR_HUD``'s
    groundspeed (``GLOBAL_POSITION_INT``'s velocity before the first one); ``link`` and
    ``age_s`` come from the wall seconds since the last autopilot HEARTBEAT
    (:func:`.protocol.link_health`), lost too while the hub's ``LinkLost`` stands.
    An offline folder (no tlogs): the simulator's truth line at or before ``t`` (``mode``
    as the truth says it, ``armed`` true, ``link`` ``"ok"``, battery, voltage, GPS and
    text unknown), and ``current`` is the truth's ``wp_seq``.
``vehicles[].trail``
    Positions whose feed time is in ``[t - 60, t]``, the first of each whole feed second
    (so the points stay put while the replay plays), oldest first, ending at the
    vehicle's position.
``vehicles[].mission``
    The vehicle's mission on board: the last ``mission`` event for its sysid whose upload
    succeeded by ``t`` (an ``upload`` event carries no plan index, so each upload is
    taken for the last ``mission`` event of that sysid written before it). A folder with
    no ``upload`` event for the sysid (offline runs) shows the last ``mission`` with feed
    ``t`` <= ``t``. ``current`` is ``MISSION_CURRENT.seq - (items - len(waypoints))``
    (the items around the plan's waypoints: home, a takeoff; :func:`gcs.missions.
    build_mission`), null when unknown. ``target`` of the vehicle is its mission's.
``vehicles[].state``
    From the events in feed-time order: a ``ground`` event other than ``airborne`` or
    ``given-up`` is ``on-ground``; an operator ``hold`` or ``rtl`` that the vehicle
    answered ``ok`` is ``held`` or ``returning`` until a ``resume`` or a ``control``
    event that takes it back; a ``control`` event with ``commandable`` false is
    ``released`` (its ``why``), in that order of precedence. Over all of them: a lost
    link is ``offline``; a vehicle not heard yet, or without a mission on board yet, is
    ``waiting``; a truth agent not alive is ``offline``.
``targets``, ``agent_tracks``
    The last track line with ``t`` <= ``t``: ``tracks.jsonl``, or the ``estimates``
    events of an offline folder's ``events.jsonl``; ``id`` and ``cov`` when the line
    has them, else null.
``detections``, ``scan_t``
    The last scan of ``feed.jsonl`` (:func:`gcs.runfolder.read_history`: JSON and radar
    polar lines alike) with ``t`` <= ``t``.
``replans``
    The last 10 ``replan`` events with ``t`` <= ``t``, newest last.
``commands``
    Operator commands (``operator`` events, one or more per command id): each id's latest
    event at or before ``t``, ordered by their first event, the last 10.
``truth``
    The last line of ``truth.jsonl`` (offline) or ``sim/truth.jsonl`` (demo) with ``t`` <=
    ``t``; an agent's ``sysid`` is ``id + 1`` when the line has none.
``rate``
    The rate of the last ``clock`` event at or before ``t`` (the first one before it);
    null in a folder without ``clock`` events.

Wall and feed time
------------------
Piecewise linear through ``(wall, feed t)`` pairs: those of the ``clock`` events when the
folder has any, else those of the ``mission`` and ``replan`` events (the earliest wall of
each feed time: the decision that followed the scan). The pairs are sorted on feed time
and kept only while the wall grows, so the map is invertible. Outside the pairs the map
goes on with the slope of the end segment; with one pair, with the clock's rate (feed s
per wall s), or 1.0. Events with only a ``wall`` (``control``, ``ground``, ``upload``,
``operator``, hub ``vehicle`` events) and the tlogs are placed on feed time through it; a
folder without any pair (an offline run writes no wall) has ``wall`` null in its frames and
no wall-only data (a ``control`` event then goes by its ``feed_t``). The hub ``vehicle`` events' own ``t`` is a monotonic clock and never
used.

``span`` is the feed time from the first to the last scan, track line, ``mission``,
``replan`` or ``clock`` event (the truth's lines only in a folder with none of them: a
demo's simulator runs on after the ground station); :meth:`RunReplay.frame_at` clamps
``t`` into it.
"""

from __future__ import annotations

import bisect
import copy
import math
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from planner.grid import build_occupancy

from ..mavlink._pymavlink import mavlink, new_parser
from ..mavlink.vehicles import STATE_MESSAGES, VehicleRecord, is_autopilot_heartbeat
from ..runfolder.history import read_history
from ..runfolder.jsonl import read_jsonl
from ..runfolder.truth import find_truth
from ..scenario import load_scenario
from .protocol import link_health
from .scene import static_message, truth_rows

__all__ = ["TRAIL_S", "RunReplay", "TimeMap", "read_tlog"]

#: Feed seconds of trail behind each vehicle.
TRAIL_S = 60.0
#: Replans and commands a frame carries.
_LAST_N = 10

_STAMP = struct.Struct(">Q")
_WANTED_IDS = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in STATE_MESSAGES)
_HEARTBEAT_ID, _ATTITUDE_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_ATTITUDE


# -- small helpers ------------------------------------------------------------------------


class _Steps:
    """Values that hold from their key on: sorted keys, the value of the last key <= x."""

    __slots__ = ("keys", "values")

    def __init__(self, pairs) -> None:
        pairs = sorted(pairs, key=lambda p: p[0])          # stable: file order among equal keys
        self.keys = [float(k) for k, _ in pairs]
        self.values = [v for _, v in pairs]

    def index(self, x: float) -> int:
        return bisect.bisect_right(self.keys, x) - 1

    def at(self, x: float, default=None):
        i = self.index(x)
        return self.values[i] if i >= 0 else default

    def last(self, x: float, n: int) -> list:
        i = self.index(x) + 1
        return self.values[max(0, i - n):i]

    def __len__(self) -> int:
        return len(self.keys)


def _num(v) -> float | None:
    """A finite float, or None (JSON has no NaN)."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _cov(v) -> list | None:
    if isinstance(v, list | tuple) and len(v) == 3:
        c = [_num(x) for x in v]
        return None if None in c else c
    return None


def _list(v) -> list:
    return v if isinstance(v, list) else []


def _int(v) -> int | None:
    return int(v) if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) else None


class TimeMap:
    """Wall time (Unix s) <-> feed time (s), piecewise linear through ``(wall, feed)`` pairs.

    Parameters
    ----------
    pairs : iterable of (wall, feed)
    rate : float, optional
        Feed seconds per wall second, for the slope when there is one pair (default 1.0).
    """

    def __init__(self, pairs, *, rate: float | None = None) -> None:
        best: dict[float, float] = {}
        for w, t in pairs:
            w, t = _num(w), _num(t)
            if w is not None and t is not None:
                best[t] = min(w, best.get(t, w))
        walls, feeds = [], []
        for t in sorted(best):
            if not walls or best[t] > walls[-1]:
                walls.append(best[t])
                feeds.append(t)
        self.walls = np.array(walls, dtype=float)
        self.feeds = np.array(feeds, dtype=float)
        self.rate = float(rate) if rate is not None and _num(rate) and rate > 0 else 1.0

    def __bool__(self) -> bool:
        return len(self.walls) > 0

    @staticmethod
    def _map(x, xs, ys, slope1: float):
        x = np.asarray(x, dtype=float)
        if len(xs) == 1:
            return ys[0] + (x - xs[0]) * slope1
        y = np.interp(x, xs, ys)
        lo_slope = (ys[1] - ys[0]) / (xs[1] - xs[0])
        hi_slope = (ys[-1] - ys[-2]) / (xs[-1] - xs[-2])
        y = np.where(x < xs[0], ys[0] + (x - xs[0]) * lo_slope, y)
        return np.where(x > xs[-1], ys[-1] + (x - xs[-1]) * hi_slope, y)

    def wall(self, t):
        """Wall time of feed time ``t`` (scalar or array); None without pairs."""
        if not self:
            return None
        out = self._map(t, self.feeds, self.walls, 1.0 / self.rate)
        return float(out) if out.ndim == 0 else out

    def feed(self, w):
        """Feed time of wall time ``w`` (scalar or array); None without pairs."""
        if not self:
            return None
        out = self._map(w, self.walls, self.feeds, self.rate)
        return float(out) if out.ndim == 0 else out


# -- tlogs --------------------------------------------------------------------------------


def _tlog_records(data: bytes) -> Iterator[tuple[float, int, int, int, bytes]]:
    """``(wall s, srcSystem, srcComponent, msgid, packet)`` of each tlog record, in file order.

    A record is an 8-byte big-endian microsecond stamp and one MAVLink 1 or 2 packet
    (:mod:`gcs.mavlink.tlog`). A byte that starts no packet is skipped (resync); a partial
    last record (a killed run) ends the file.
    """
    pos, n = 0, len(data)
    while pos + 8 + 8 <= n:
        magic = data[pos + 8]
        if magic == 0xFD:
            if pos + 18 > n:
                return
            plen, incompat = data[pos + 9], data[pos + 10]
            size = 12 + plen + (13 if incompat & 0x01 else 0)
            src, comp = data[pos + 13], data[pos + 14]
            msgid = data[pos + 15] | (data[pos + 16] << 8) | (data[pos + 17] << 16)
        elif magic == 0xFE:
            plen = data[pos + 9]
            size = 8 + plen
            src, comp, msgid = data[pos + 11], data[pos + 12], data[pos + 13]
        else:
            pos += 1
            continue
        end = pos + 8 + size
        if end > n:
            return
        yield _STAMP.unpack_from(data, pos)[0] / 1e6, src, comp, msgid, data[pos + 8:end]
        pos = end


def _vehicle_packets(path: Path, sysid: int) -> list[tuple[float, int, int, bytes]]:
    """``(wall, srcComponent, msgid, packet)`` of the packets from ``sysid`` in a tlog whose
    message the hub folds into its state (``STATE_MESSAGES``), sorted on wall time (stable)."""
    out = [(wall, comp, msgid, packet) for wall, src, comp, msgid, packet in _tlog_records(Path(path).read_bytes())
           if src == sysid and msgid in _WANTED_IDS]
    if any(out[k][0] > out[k + 1][0] for k in range(len(out) - 1)):
        out.sort(key=lambda p: p[0])
    return out


def _decode(parser, packet: bytes):
    try:
        return parser.decode(bytearray(packet))
    except Exception:  # noqa: BLE001 - a torn or corrupt packet: skipped, as the hub does
        return None


def read_tlog(path: Path, sysid: int) -> list[tuple[float, object]]:
    """The messages of vehicle ``sysid`` in its tlog that the hub folds into its state
    (``STATE_MESSAGES`` from ``srcSystem == sysid``), decoded, with their wall time,
    sorted on it (stable). Packets the decoder refuses (bad CRC) are left out."""
    parser = new_parser()
    decoded = ((wall, _decode(parser, packet)) for wall, _, _, packet in _vehicle_packets(path, sysid))
    return [(wall, msg) for wall, msg in decoded if msg is not None]


class _TlogVehicle:
    """One vehicle's tlog, folded as the hub folds it, on sorted wall-time keys."""

    def __init__(self, sysid: int, path: Path, frame) -> None:
        rec = None
        hb, pos, speed, status = [], [], [], []
        last_status = None
        parser = new_parser()
        for wall, comp, msgid, packet in _vehicle_packets(path, sysid):
            # Decoded only when the hub would fold it: from the autopilot's component, after
            # its first HEARTBEAT; ATTITUDE only until a position gave the heading.
            if msgid != _HEARTBEAT_ID and (rec is None or comp != rec.compid or (
                    msgid == _ATTITUDE_ID and rec.heading_deg is not None)):
                continue
            msg = _decode(parser, packet)
            if msg is None:
                continue
            name = msg.get_type()
            if name == "HEARTBEAT":
                if not is_autopilot_heartbeat(msg):
                    continue
                if rec is None:
                    rec = VehicleRecord(sysid=sysid, compid=comp, link=None, peer=None, first_heard=wall,
                                        last_heard=wall, last_heartbeat=wall)
                elif comp != rec.compid:
                    continue
                hb.append(wall)
            rec.update(msg)
            if name == "GLOBAL_POSITION_INT" and rec.lat is not None:
                pos.append((wall, rec.lat, rec.lon, rec.alt_rel_m, rec.heading_deg,
                            round(math.hypot(msg.vx, msg.vy) * 0.01, 3)))
            elif name == "VFR_HUD":
                gs = _num(rec.groundspeed_mps)
                speed.append((wall, None if gs is None else round(gs, 3)))
            volts = _num(rec.voltage_v)
            st = (rec.mode or None, bool(rec.armed), rec.battery_remaining, None if volts is None else round(volts, 3),
                  rec.gps_fix,
                  rec.last_text or None, rec.mission_seq)
            if st != last_status:
                status.append((wall, st))
                last_status = st
        self.sysid = sysid
        self.hb = hb
        self.status = _Steps(status)
        self.speed = _Steps(speed)
        self.pos_wall = [p[0] for p in pos]
        if pos:
            xy = frame.latlon_to_xy(np.array([[p[1], p[2]] for p in pos], dtype=float)).reshape(-1, 2)
        else:
            xy = np.zeros((0, 2))
        self.x = xy[:, 0].tolist()
        self.y = xy[:, 1].tolist()
        self.alt = [_num(p[3]) for p in pos]
        self.hdg = [_num(p[4]) for p in pos]
        self.gpi_speed = [p[5] for p in pos]
        self.trail_wall: list[float] = []
        self.trail_ft: list[float] = []
        self.trail_idx: list[int] = []
        self.trail_xy = np.zeros((0, 2))

    def place(self, tmap: TimeMap) -> None:
        """Feed times of the positions, and the trail's points: the first of each feed second."""
        if not self.pos_wall or not tmap:
            return
        ft = np.asarray(tmap.feed(np.array(self.pos_wall)), dtype=float).reshape(-1)
        _, first = np.unique(np.floor(ft), return_index=True)
        self.trail_idx = sorted(int(i) for i in first)
        self.trail_wall = [self.pos_wall[i] for i in self.trail_idx]
        self.trail_ft = [float(ft[i]) for i in self.trail_idx]
        self.trail_xy = np.round(np.column_stack([self.x, self.y])[self.trail_idx], 2).reshape(-1, 2)


# -- the replay ---------------------------------------------------------------------------


class RunReplay:
    """A run folder indexed for replay. Build with :meth:`open`.

    Attributes
    ----------
    span : tuple of float
        Feed time (s) ``(t0, t1)`` the folder covers.
    mode : str
        ``"replay"`` (what :class:`gcs.view.server.ViewServer` asks a source).
    """

    mode = "replay"
    span: tuple[float, float]

    @classmethod
    def open(cls, run_dir: Path) -> RunReplay:
        """Read and index run folder ``run_dir``.

        Raises
        ------
        ValueError
            ``run_dir`` is no run folder: no folder, no ``scenario.toml`` or ``events.jsonl``,
            or a scenario that does not load (the message names the file).
        """
        run_dir = Path(run_dir)
        if not run_dir.is_dir():
            raise ValueError(f"{run_dir}: not a run folder (no such directory)")
        for name in ("scenario.toml", "events.jsonl"):
            if not (run_dir / name).is_file():
                raise ValueError(f"{run_dir / name}: missing, so {run_dir} is not a run folder")
        try:
            scenario = load_scenario(run_dir / "scenario.toml")
        except (ValueError, OSError) as e:
            raise ValueError(f"{run_dir / 'scenario.toml'}: not a scenario this ground station loads: {e}") from e
        self = cls.__new__(cls)
        self._build(run_dir, scenario)
        return self

    # -- indexing -----------------------------------------------------------------------

    def _build(self, run_dir: Path, scenario) -> None:
        self.dir = run_dir
        self.scenario = scenario
        mission = scenario.mission
        frame = mission.area.origin
        events = read_jsonl(run_dir / "events.jsonl")
        by_kind: dict[str, list[dict]] = {}
        for e in events:
            by_kind.setdefault(str(e.get("kind")), []).append(e)
        clocks = [e for e in by_kind.get("clock", [])
                  if _num(e.get("wall")) is not None and _num(e.get("t")) is not None]
        if clocks:
            first_rate = next((_num(e.get("rate")) for e in clocks if _num(e.get("rate"))), None)
            self.tmap = TimeMap(((e["wall"], e["t"]) for e in clocks), rate=first_rate)
        else:
            self.tmap = TimeMap((e.get("wall"), e.get("t")) for k in ("mission", "replan") for e in by_kind.get(k, []))
        tmap = self.tmap
        self.clock_rates = _Steps((e["t"], _num(e.get("rate"))) for e in clocks)

        def mapped(e: dict, fallback: str | None = None) -> float | None:
            w = _num(e.get("wall"))
            if w is not None and tmap:
                return tmap.feed(w)
            return _num(e.get(fallback)) if fallback else None

        # The vehicles: the scenario's agents (sysid = index + 1) and any other tlog.
        tlogs = {}
        for p in sorted(run_dir.glob("vehicle_*.tlog")):
            try:
                tlogs[int(p.stem.split("_")[1])] = p
            except (IndexError, ValueError):
                continue
        self.live = bool(tlogs)
        self.sysids = sorted(set(range(1, len(mission.agents) + 1)) | set(tlogs))
        self.tlog = {}
        for s, p in tlogs.items():
            v = _TlogVehicle(s, p, frame)
            v.place(tmap)
            self.tlog[s] = v

        # Missions and what was on board.
        self.missions, missions = _mission_steps(by_kind, self.sysids, mapped)

        # What each vehicle is doing, as the ground station knew it.
        self.states = self._state_steps(by_kind, mapped)
        self.link_lost: dict[int, _Steps] = {}
        for e in by_kind.get("vehicle", []):
            s, ev, ft = _int(e.get("sysid")), e.get("event"), mapped(e)
            if s is not None and ft is not None and ev in ("LinkLost", "LinkRestored", "VehicleDiscovered"):
                self.link_lost.setdefault(s, []).append((ft, ev == "LinkLost"))
        self.link_lost = {s: _Steps(v) for s, v in self.link_lost.items()}

        # Replans and operator commands.
        self.replans = _Steps((e["t"], {
            "t": float(e["t"]), "plan": _int(e.get("plan")), "reasons": [str(r) for r in _list(e.get("reasons"))],
            "compute_ms": _num(e.get("compute_ms")),
            "assignments": [[_int(p[0]), _int(p[1])] for p in _list(e.get("assignments"))
                            if isinstance(p, list) and len(p) == 2]})
            for e in by_kind.get("replan", []) if _num(e.get("t")) is not None)
        self.commands = self._command_steps(by_kind.get("operator", []), mapped)

        # Tracks, scans, truth.
        tracks_path = run_dir / "tracks.jsonl"
        lines = read_jsonl(tracks_path) if tracks_path.exists() else by_kind.get("estimates", [])
        self.tracks = _Steps((ln["t"], (self._shape_tracks(ln.get("targets"), True),
                                        self._shape_tracks(ln.get("agents"), False)))
                             for ln in lines if _num(ln.get("t")) is not None)
        scans, _ = read_history(run_dir, frame)
        self.scans = _Steps((float(t), np.asarray(d, dtype=float).reshape(-1, 2)) for t, d, _ in scans)
        truth_path = find_truth(run_dir)
        truth_lines = sorted((ln for ln in (read_jsonl(truth_path) if truth_path else [])
                              if _num(ln.get("t")) is not None), key=lambda ln: float(ln["t"]))
        self.truth = _Steps((ln["t"], truth_rows(ln)) for ln in truth_lines)
        self._index_truth_agents(truth_lines)

        # The span of feed time.
        # (The simulator of a demo runs on after the ground station: its truth counts only
        # in a folder with nothing else on feed time.)
        stamps = (self.tracks.keys + self.scans.keys + self.replans.keys + self.clock_rates.keys
                  + [t for ms in missions.values() for t, _, _ in ms]) or self.truth.keys
        self.span = (min(stamps), max(stamps)) if stamps else (0.0, 0.0)

        # The static message (as a live run's, with the targets this run came to know).
        ids = set(range(len(mission.targets)))
        ids |= {m["target"] for ms in missions.values() for _, _, m in ms if m["target"] is not None}
        ids |= {tr["id"] for targets, _ in self.tracks.values for tr in targets if tr["id"] is not None}
        self._static = static_message(scenario, build_occupancy(mission), mode="replay", name=self.dir.name,
                                      replay={"t0": float(self.span[0]), "t1": float(self.span[1])})
        self._static["targets"] = [{"id": i} for i in sorted(ids)]

    def _state_steps(self, by_kind, mapped) -> dict[int, _Steps]:
        """Per sysid: ``(state, why)`` from the control, operator and ground events."""
        entries: dict[int, list] = {}
        order = 0
        for kind in ("ground", "control", "operator"):
            for e in by_kind.get(kind, []):
                ft = mapped(e, "feed_t" if kind == "control" else None)
                if ft is None:
                    continue
                if kind == "operator":
                    # A command acts on each vehicle that answered it "ok" (its results, by
                    # sysid as text; "all" names no sysid, the results do).
                    results = e.get("results") if isinstance(e.get("results"), dict) else {}
                    for key, r in results.items():
                        s = int(key) if str(key).isdigit() else None
                        if s is not None and (r is True or str(r).lower() == "ok"):
                            entries.setdefault(s, []).append((ft, order, kind, e))
                else:
                    s = _int(e.get("sysid"))
                    if s is not None:
                        entries.setdefault(s, []).append((ft, order, kind, e))
                order += 1
        out = {}
        for s, items in entries.items():
            items.sort(key=lambda p: (p[0], p[1]))
            ground = released = None
            operator = None
            steps = []
            for ft, _, kind, e in items:
                if kind == "ground":
                    st = str(e.get("state", ""))
                    ground = None if st in ("airborne", "given-up") else (
                        st + (f": {e['why']}" if e.get("why") and e.get("why") != st else ""))
                elif kind == "control":
                    if e.get("commandable"):
                        released = operator = None
                    else:
                        released = str(e.get("why") or "left its mission")
                else:
                    a = e.get("action")
                    operator = None if a == "resume" else (
                        ("held", f"operator hold ({e.get('id')})") if a == "hold" else
                        ("returning", f"operator RTL ({e.get('id')})") if a == "rtl" else operator)
                if ground is not None:
                    eff = ("on-ground", ground)
                elif operator is not None:
                    eff = operator
                elif released is not None:
                    eff = ("released", released)
                else:
                    eff = ("flying", "")
                steps.append((ft, eff))
            out[s] = _Steps(steps)
        return out

    @staticmethod
    def _command_steps(events: list[dict], mapped) -> _Steps:
        """After each operator event: the last 10 commands, each id at its latest event."""
        placed = sorted(((mapped(e), k, e) for k, e in enumerate(events) if mapped(e) is not None),
                        key=lambda p: (p[0], p[1]))
        latest: dict[str, dict] = {}
        pairs = []
        for ft, _, e in placed:
            cid = str(e.get("id"))
            sysids = e.get("sysids")
            latest[cid] = {"id": cid, "action": e.get("action"),
                           "sysids": [_int(s) for s in sysids] if isinstance(sysids, list) else sysids,
                           "state": e.get("state"),
                           "results": {str(k): v for k, v in (e.get("results") or {}).items()}
                           if isinstance(e.get("results"), dict) else {},
                           "wall": _num(e.get("wall"))}
            pairs.append((ft, list(latest.values())[-_LAST_N:]))    # dicts keep first-insertion order
        return _Steps(pairs)

    @staticmethod
    def _shape_tracks(rows, targets: bool) -> list[dict]:
        out = []
        for r in _list(rows):
            if not isinstance(r, dict):
                continue
            d = {"label": [_int(v) for v in _list(r.get("label"))], "x": _num(r.get("x")), "y": _num(r.get("y")),
                 "vx": _num(r.get("vx")), "vy": _num(r.get("vy")), "r": _num(r.get("r")), "cov": _cov(r.get("cov"))}
            if targets:
                d = {"label": d["label"], "id": _int(r.get("id")), **{k: v for k, v in d.items() if k != "label"}}
            out.append(d)
        return out

    def _index_truth_agents(self, lines: list[dict]) -> None:
        """Per sysid, the truth's agent in each line (None where a line lacks it) and the
        trail's lines (the first of each feed second)."""
        self.truth_agent: dict[int, list] = {s: [] for s in self.sysids}
        for ln in lines:
            here = {}
            for a in ln.get("agents") or []:
                s = _int(a.get("sysid")) if a.get("sysid") is not None else (_int(a.get("id")) or 0) + 1
                here[s] = a
            for s in self.sysids:
                self.truth_agent[s].append(here.get(s))
        keys = self.truth.keys
        _, first = np.unique(np.floor(np.array(keys, dtype=float)), return_index=True) if keys else (None, [])
        # Per sysid: the trail's lines where the agent has a position (line index, feed t, x, y).
        self.truth_trail: dict[int, tuple[list[int], list[float], np.ndarray]] = {}
        for s in self.sysids:
            idx, xy = [], []
            for i in sorted(int(i) for i in first):
                a = self.truth_agent[s][i]
                x, y = (_num(a.get("x")), _num(a.get("y"))) if a else (None, None)
                if x is not None and y is not None:
                    idx.append(i)
                    xy.append((round(x, 2), round(y, 2)))
            self.truth_trail[s] = (idx, [keys[i] for i in idx], np.array(xy, dtype=float).reshape(-1, 2))

    # -- messages -----------------------------------------------------------------------

    def static(self, *, commands: bool = False) -> dict:
        """The protocol's ``static`` message, mode ``"replay"``."""
        return copy.deepcopy(dict(self._static, commands=bool(commands)))

    def frame_at(self, t: float, *, seq: int = 0, playing: bool = False, speed: float = 1.0) -> dict:
        """The protocol's ``frame`` at feed time ``t`` (clamped into :attr:`span`)."""
        t0, t1 = self.span
        t = _num(t)
        t = t0 if t is None else min(max(t, t0), t1)
        wall = self.tmap.wall(t) if self.tmap else None
        vehicles = [self._vehicle(s, t, wall) for s in self.sysids]
        tracks = self.tracks.at(t)
        targets = [dict(d, label=list(d["label"]), cov=None if d["cov"] is None else list(d["cov"]))
                   for d in tracks[0]] if tracks else []
        agent_tracks = [dict(d, label=list(d["label"]), cov=None if d["cov"] is None else list(d["cov"]))
                        for d in tracks[1]] if tracks else []
        k = self.scans.index(t)
        detections = self.scans.values[k].tolist() if k >= 0 else []
        truth = self.truth.at(t)
        if truth is not None:
            truth = {"t": truth["t"], "agents": [dict(a) for a in truth["agents"]],
                     "targets": [dict(g) for g in truth["targets"]]}
        rate = None
        if len(self.clock_rates):
            rate = self.clock_rates.at(t, self.clock_rates.values[0])
        return {"type": "frame", "seq": int(seq), "t": t, "wall": wall, "rate": rate,
                "vehicles": vehicles, "targets": targets, "agent_tracks": agent_tracks,
                "detections": detections, "scan_t": self.scans.keys[k] if k >= 0 else None,
                "replans": [dict(r, reasons=list(r["reasons"]), assignments=[list(a) for a in r["assignments"]])
                            for r in self.replans.last(t, _LAST_N)],
                "commands": [dict(c, sysids=list(c["sysids"]) if isinstance(c["sysids"], list) else c["sysids"],
                                  results=dict(c["results"])) for c in self.commands.at(t, [])],
                "truth": truth,
                "counts": {"vehicles": sum(1 for v in vehicles if v["x"] is not None), "targets": len(targets), "agent_tracks": len(agent_tracks),
                           "detections": len(detections)},
                "replay": {"t": t, "playing": bool(playing), "speed": float(speed)}}

    def _mission(self, sysid: int, t: float, seq: int | None) -> dict | None:
        m = self.missions[sysid].at(t)
        if m is None:
            return None
        current = None if seq is None else seq - m["_offset"]
        return {"waypoints": m["waypoints"].tolist(), "current": current,
                "loiter_radius_m": m["loiter_radius_m"], "plan": m["plan"], "target": m["target"]}

    def _vehicle(self, sysid: int, t: float, wall: float | None) -> dict:
        state, why = ("flying", "")
        steps = self.states.get(sysid)
        if steps is not None:
            state, why = steps.at(t, ("flying", ""))
        out = {"sysid": sysid, "x": None, "y": None, "alt": None, "heading_deg": None, "mode": None, "armed": None,
               "speed": None, "battery": None, "voltage": None, "link": "lost", "age_s": None, "gps_fix": None,
               "text": None, "state": state, "why": why, "target": None, "trail": [], "mission": None}
        if self.live:
            self._tlog_fields(out, sysid, t, wall)
        else:
            self._truth_fields(out, sysid, t)
        if out["mission"] is not None:
            out["target"] = out["mission"]["target"]
        elif out["state"] == "flying":
            out["state"], out["why"] = "waiting", "no mission on board yet"
        return out

    def _tlog_fields(self, out: dict, sysid: int, t: float, wall: float | None) -> None:
        v = self.tlog.get(sysid)
        if v is None or wall is None or not v.hb or wall < v.hb[0]:
            out["state"], out["why"] = "waiting", "not heard yet"
            out["mission"] = self._mission(sysid, t, None)
            return
        h = bisect.bisect_right(v.hb, wall) - 1
        age = wall - v.hb[h]
        lost = self.link_lost.get(sysid)
        link_ok = not (lost.at(t, False) if lost is not None else False)
        out["age_s"] = round(age, 3)
        out["link"] = link_health(age, link_ok)
        st = v.status.at(wall)
        if st is not None:
            out["mode"], out["armed"], out["battery"], out["voltage"], out["gps_fix"], out["text"], seq = st
        else:
            seq = None
        i = bisect.bisect_right(v.pos_wall, wall) - 1
        if i >= 0:
            out["x"], out["y"], out["alt"], out["heading_deg"] = v.x[i], v.y[i], v.alt[i], v.hdg[i]
            gs = v.speed.at(wall)
            out["speed"] = gs if gs is not None else v.gpi_speed[i]
            j0 = bisect.bisect_left(v.trail_ft, t - TRAIL_S)
            j1 = bisect.bisect_right(v.trail_wall, wall)
            trail = v.trail_xy[j0:j1].tolist()
            if not j1 > j0 or v.trail_idx[j1 - 1] != i:
                trail.append([round(v.x[i], 2), round(v.y[i], 2)])
            out["trail"] = trail
        out["mission"] = self._mission(sysid, t, seq)
        if out["link"] == "lost":
            out["state"] = "offline"
            out["why"] = "link lost" + (f": no HEARTBEAT for {age:.0f} s" if age >= 1 else "")

    def _truth_fields(self, out: dict, sysid: int, t: float) -> None:
        k = self.truth.index(t)
        a = self.truth_agent[sysid][k] if k >= 0 else None
        if a is None:
            out["state"], out["why"] = "waiting", "not in the truth yet"
            out["mission"] = self._mission(sysid, t, None)
            return
        vx, vy = _num(a.get("vx")), _num(a.get("vy"))
        seq = _int(a.get("wp_seq"))
        out.update(x=_num(a.get("x")), y=_num(a.get("y")), alt=_num(a.get("alt")),
                   heading_deg=_num(a.get("heading_deg")), mode=a.get("mode"), armed=True,
                   speed=None if vx is None or vy is None else round(math.hypot(vx, vy), 3), link="ok")
        idx, ft, xy = self.truth_trail[sysid]
        j0 = bisect.bisect_left(ft, t - TRAIL_S)
        j1 = bisect.bisect_right(ft, t)
        trail = xy[j0:j1].tolist()
        if out["x"] is not None and out["y"] is not None and (not j1 > j0 or idx[j1 - 1] != k):
            trail.append([round(out["x"], 2), round(out["y"], 2)])
        out["trail"] = trail
        out["mission"] = self._mission(sysid, t, seq if seq is not None and seq >= 0 else None)
        if not a.get("alive", True):
            out["state"], out["why"], out["link"] = "offline", "not alive (simulator truth)", "lost"


def _main(argv=None) -> int:
    """``python -m gcs.view.replay RUN_DIR``: open a folder, time its frames (a quick check)."""
    import argparse
    import time

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--frames", type=int, default=500)
    args = ap.parse_args(argv)
    t_open = time.perf_counter()
    rp = RunReplay.open(args.run_dir)
    t_open = time.perf_counter() - t_open
    t0, t1 = rp.span
    ts = np.linspace(t0, t1, args.frames)
    start = time.perf_counter()
    for k, t in enumerate(ts):
        rp.frame_at(float(t), seq=k)
    per = (time.perf_counter() - start) / len(ts)
    print(f"{args.run_dir}: {'live' if rp.live else 'offline'}, {len(rp.sysids)} vehicles, span {t0:g}..{t1:g} s; "
          f"open {t_open:.2f} s, {per * 1e3:.2f} ms per frame over {len(ts)} frames")
    return 0


def _mission_steps(by_kind: dict, sysids, mapped) -> tuple[dict, dict]:
    """Each vehicle's missions as the steps of what was on board: a mission from the
    feed time its verified upload was acknowledged (matched to the last mission event
    written before it, by wall time), or from its event's time when uploads cannot be
    matched. ``mapped(event)`` gives an event's feed time. Returns the steps per sysid and
    the mission events read, ``sysid -> [(feed t, wall, mission)]``."""
    missions: dict[int, list[tuple[float, float | None, dict]]] = {}
    for e in by_kind.get("mission", []):
        s, t = _int(e.get("sysid")), _num(e.get("t"))
        if s is None or t is None:
            continue
        try:
            wps = np.array(e.get("waypoints") or [], dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            continue
        m = {"waypoints": wps, "loiter_radius_m": _num(e.get("loiter_radius_m")), "plan": _int(e.get("plan")),
             "target": _int(e.get("target")), "_offset": (_int(e.get("items")) or len(wps)) - len(wps)}
        missions.setdefault(s, []).append((t, _num(e.get("wall")), m))
    uploads: dict[int, list[dict]] = {}
    for e in by_kind.get("upload", []):
        s = _int(e.get("sysid"))
        if s is not None:
            uploads.setdefault(s, []).append(e)
    out: dict[int, _Steps] = {}
    for s in sysids:
        ms = missions.get(s, [])
        ups = uploads.get(s, [])
        if ups and all(w is not None for _, w, _ in ms):
            ms = sorted(ms, key=lambda m: m[1])
            walls = [w for _, w, _ in ms]
            pairs = []
            for u in ups:
                uw, ft = _num(u.get("wall")), mapped(u)
                if not u.get("ok") or uw is None or ft is None:
                    continue
                k = bisect.bisect_right(walls, uw) - 1   # the last mission written before it
                if k >= 0:
                    pairs.append((max(ft, ms[k][0]), ms[k][2]))
            out[s] = _Steps(pairs)
        else:
            out[s] = _Steps((t, m) for t, _, m in ms)
    return out, missions


if __name__ == "__main__":
    raise SystemExit(_main())
