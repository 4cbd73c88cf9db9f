"""The vehicle side of the MAVLink mission protocol.

Implements, per ``mission_type`` (MISSION 0, FENCE 1, RALLY 2):

Upload (vehicle driven)
    ``MISSION_COUNT`` -> the vehicle sends ``MISSION_REQUEST_INT`` for seq 0, 1, ...;
    each ``MISSION_ITEM_INT`` (or legacy ``MISSION_ITEM``) is checked and stored; after
    the last one ``MISSION_ACK(ACCEPTED)`` and the new list replaces the old atomically.
    No answer within :data:`ITEM_TIMEOUT_S` (250 ms, wall clock): the request is re-sent,
    up to :data:`MAX_RETRIES` (20) times for one item, i.e. 5 s without progress, then the
    upload is abandoned with ``MISSION_ACK(OPERATION_CANCELLED)`` and the old list kept.
Errors (ACK codes)
    ``NO_SPACE`` (count over the list's capacity; the FENCE list may have a smaller one, as a
    real autopilot's fence store is small), ``INVALID_SEQUENCE`` (an item other than the one
    requested; the transfer goes on and the right one is re-requested), ``DENIED``
    (another system/component uploads while a transfer is in progress; that transfer is
    not disturbed), ``UNSUPPORTED_FRAME`` and ``UNSUPPORTED`` (command or mission type;
    the upload is abandoned), ``ERROR`` (an item when nothing is being uploaded), or what the
    ``validate`` callback answers for a complete list (e.g. ``INVALID_PARAM1`` for a fence
    polygon whose vertices disagree on their count; the old list is kept).
Download
    ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT``; ``MISSION_REQUEST_INT`` ->
    ``MISSION_ITEM_INT``, legacy ``MISSION_REQUEST`` -> ``MISSION_ITEM``; stateless, so
    a GCS may request in any order and repeat requests; an out-of-range seq gets
    ``MISSION_ACK(INVALID_SEQUENCE)``.
Clear
    ``MISSION_CLEAR_ALL`` (``mission_type`` 255 clears all three) -> ``MISSION_ACK``.

Item 0 of the MISSION list is home (ArduPilot): a vehicle without an uploaded mission
reports one item, its home position; after a clear the same. Without a ``home`` (PX4, which
keeps no home item) item 0 is an item like any other and an empty list is empty.

This class knows nothing of sockets: it receives decoded messages and emits messages
through the ``send`` callback, so it is tested without a network.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["ITEM_TIMEOUT_S", "MAX_RETRIES", "StoredItem", "MissionServer"]

#: Re-request a missing upload item after this long (wall clock): the mission protocol's
#: default item timeout (PX4's MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT, 250 ms).
ITEM_TIMEOUT_S = 0.25
#: Re-requests of one item before the upload is cancelled: 20 x 0.25 s = 5 s without
#: progress, the protocol's overall transfer timeout (PX4's 5 s).
MAX_RETRIES = 20

MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
TYPES = (MISSION, FENCE, RALLY)

#: Frames with latitude/longitude (degE7 in the INT messages) we accept for nav items.
GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
#: Commands with a position, flown by the navigator.
NAV_COMMANDS = frozenset({
    mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM, mavlink.MAV_CMD_NAV_LOITER_TURNS,
    mavlink.MAV_CMD_NAV_LOITER_TIME, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mavlink.MAV_CMD_NAV_LOITER_TO_ALT, mavlink.MAV_CMD_NAV_LAND,
})
#: Commands accepted in a mission but not acted on (kept, reported back on download).
PASSIVE_COMMANDS = frozenset({
    mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_DO_SET_SERVO, mavlink.MAV_CMD_DO_SET_RELAY,
    mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_CMD_DO_SET_HOME, mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    mavlink.MAV_CMD_DO_DIGICAM_CONTROL, mavlink.MAV_CMD_CONDITION_DELAY,
    mavlink.MAV_CMD_CONDITION_DISTANCE, mavlink.MAV_CMD_DO_LAND_START,
})
FENCE_COMMANDS = frozenset({
    mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
})
RALLY_COMMANDS = frozenset({mavlink.MAV_CMD_NAV_RALLY_POINT})
#: Frames without a position (DO_/CONDITION_ items).
NONGLOBAL_OK = frozenset({mavlink.MAV_FRAME_MISSION}) | GLOBAL_FRAMES


@dataclass(frozen=True)
class StoredItem:
    """One item as the autopilot stores it, in the units of ``MISSION_ITEM_INT`` (x, y in
    degE7). The ground station's own item type is ``gcs.missions.MissionItem`` (degrees)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @property
    def lat(self) -> float:
        return self.x * 1e-7

    @property
    def lon(self) -> float:
        return self.y * 1e-7


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list
    next_seq: int = 0
    last_tx: float = 0.0
    retries: int = 0


def _f(v) -> float:
    """NaN params (allowed by MAVLink for 'unset') stored as NaN floats."""
    return float(v)


class MissionServer:
    """Mission storage and protocol state of one vehicle.

    Parameters
    ----------
    mav : pymavlink MAVLink object
        Used only to *encode* replies (``*_encode``), with the vehicle's ids.
    send : callable(message)
        Emits a reply.
    home : callable() -> StoredItem, or None
        The home item (seq 0) reported when no mission was uploaded; None: the MISSION list
        has no home item (PX4): item 0 is checked and flown as any other.
    on_change : callable(mission_type)
        Called after a completed upload or a clear.
    capacity : int
        Maximum items per mission type (``NO_SPACE`` beyond).
    clock : callable() -> float
        Wall clock (s) for the upload timeouts.
    fence_capacity : int, optional
        Maximum FENCE items (default: ``capacity``).
    validate : callable(mission_type, items) -> int, optional
        Checks a complete upload before it replaces the list: ``MAV_MISSION_ACCEPTED`` or
        the ``MAV_MISSION_RESULT`` to refuse it with.
    """

    def __init__(self, mav, send: Callable, *, home: Callable[[], StoredItem] | None,
                 on_change: Callable[[int], None], capacity: int = 724, clock: Callable[[], float],
                 fence_capacity: int | None = None,
                 validate: Callable[[int, list[StoredItem]], int] | None = None) -> None:
        self.mav = mav
        self._send = send
        self._home = home
        self._on_change = on_change
        self.capacity = int(capacity)
        self.capacities = {MISSION: self.capacity, RALLY: self.capacity,
                           FENCE: self.capacity if fence_capacity is None else int(fence_capacity)}
        self._validate = validate
        self._clock = clock
        self.lists: dict[int, list[StoredItem]] = {t: [] for t in TYPES}
        self.upload: _Upload | None = None
        self._last_done: tuple[tuple[int, int], int, int] | None = None  # partner, type, count
        self.counters = {"uploads": 0, "denied": 0, "cancelled": 0, "rejected": 0}

    # -- queries -------------------------------------------------------------------------
    def items(self, mission_type: int = MISSION) -> list[StoredItem]:
        """The list as a GCS would download it (MISSION with a home: item 0 is home, always present)."""
        items = self.lists[mission_type]
        if mission_type == MISSION and not items and self._home is not None:
            return [self._home()]
        return list(items)

    def count(self, mission_type: int = MISSION) -> int:
        return len(self.items(mission_type))

    # -- dispatch ------------------------------------------------------------------------
    def handle(self, msg) -> bool:
        """Handle one decoded message if it belongs to the mission protocol."""
        t = msg.get_type()
        fn = _HANDLERS.get(t)
        if fn is None:
            return False
        fn(self, msg)
        return True

    def poll(self) -> None:
        """Re-request on timeout; abandon after :data:`MAX_RETRIES` (call often)."""
        up = self.upload
        if up is None:
            return
        if self._clock() - up.last_tx < ITEM_TIMEOUT_S:
            return
        if up.retries >= MAX_RETRIES:
            self.upload = None
            self.counters["cancelled"] += 1
            self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            return
        up.retries += 1
        self._request(up)

    # -- replies -------------------------------------------------------------------------
    def _ack(self, partner, result: int, mission_type: int) -> None:
        self._send(self.mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self, up: _Upload) -> None:
        up.last_tx = self._clock()
        self._send(self.mav.mission_request_int_encode(up.partner[0], up.partner[1], up.next_seq, up.mission_type))

    # -- upload --------------------------------------------------------------------------
    def _on_count(self, msg) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype not in TYPES:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self.upload is not None and self.upload.partner != partner:
            self.counters["denied"] += 1
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
            return
        if msg.count > self.capacities[mtype]:
            self.upload = None
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mtype)
            return
        if msg.count == 0:
            self.upload = None
            self.lists[mtype] = []
            self._last_done = (partner, mtype, 0)
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
            self._on_change(mtype)
            return
        self.upload = _Upload(mission_type=mtype, count=int(msg.count), partner=partner, items=[])
        self._request(self.upload)

    def _on_item(self, msg) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        up = self.upload
        if up is None:
            done = self._last_done
            if done is not None and done[0] == partner and done[1] == mtype and msg.seq == done[2] - 1:
                # Our ACK was lost and the GCS resent its last item: ACK again.
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
            else:
                self._ack(partner, mavlink.MAV_MISSION_ERROR, mtype)
            return
        if up.partner != partner:
            self.counters["denied"] += 1
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
            return
        if mtype != up.mission_type:
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        if msg.seq != up.next_seq:
            if msg.seq > up.next_seq or msg.seq < up.next_seq - 1:
                self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            # A duplicate of the previous item (our request crossed it) is ignored.
            self._request(up)
            return
        result = self._check(msg, mtype)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self.upload = None
            self.counters["rejected"] += 1
            self._ack(partner, result, mtype)
            return
        up.items.append(self._store(msg, mtype))
        up.next_seq += 1
        up.retries = 0
        if up.next_seq < up.count:
            self._request(up)
            return
        self.upload = None
        verdict = mavlink.MAV_MISSION_ACCEPTED if self._validate is None else self._validate(mtype, up.items)
        if verdict != mavlink.MAV_MISSION_ACCEPTED:
            self.counters["rejected"] += 1
            self._ack(partner, verdict, mtype)
            return
        self.lists[mtype] = up.items
        self._last_done = (partner, mtype, up.count)
        self.counters["uploads"] += 1
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
        self._on_change(mtype)

    def _check(self, msg, mtype: int) -> int:
        frame, cmd = int(msg.frame), int(msg.command)
        allowed = {MISSION: NAV_COMMANDS | PASSIVE_COMMANDS, FENCE: FENCE_COMMANDS, RALLY: RALLY_COMMANDS}[mtype]
        if mtype == MISSION and msg.seq == 0 and self._home is not None:
            # Item 0 is home; ArduPilot takes whatever command the GCS puts there.
            return mavlink.MAV_MISSION_ACCEPTED if frame in NONGLOBAL_OK else mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if cmd not in allowed:
            return mavlink.MAV_MISSION_UNSUPPORTED
        needs_position = cmd in NAV_COMMANDS and cmd != mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
        if needs_position or mtype != MISSION:
            if frame not in GLOBAL_FRAMES:
                return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        elif frame not in NONGLOBAL_OK:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if needs_position or mtype != MISSION:
            lat, lon = self._latlon(msg)
            if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
                return mavlink.MAV_MISSION_INVALID_PARAM5_X
            if not math.isfinite(float(msg.z)):
                return mavlink.MAV_MISSION_INVALID_PARAM7
        return mavlink.MAV_MISSION_ACCEPTED

    @staticmethod
    def _latlon(msg) -> tuple[float, float]:
        if msg.get_type() == "MISSION_ITEM_INT":
            return msg.x * 1e-7, msg.y * 1e-7
        return float(msg.x), float(msg.y)

    @staticmethod
    def _store(msg, mtype: int) -> StoredItem:
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:
            x = int(round(float(msg.x) * 1e7)) if math.isfinite(float(msg.x)) else 0
            y = int(round(float(msg.y) * 1e7)) if math.isfinite(float(msg.y)) else 0
        return StoredItem(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
                           current=int(msg.current), autocontinue=int(msg.autocontinue),
                           param1=_f(msg.param1), param2=_f(msg.param2), param3=_f(msg.param3),
                           param4=_f(msg.param4), x=x, y=y, z=float(msg.z), mission_type=mtype)

    # -- download / clear ----------------------------------------------------------------
    def _on_request_list(self, msg) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype not in TYPES:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self._send(self.mav.mission_count_encode(partner[0], partner[1], self.count(mtype), mtype))

    def _on_request(self, msg) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype not in TYPES:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        items = self.items(mtype)
        if not 0 <= msg.seq < len(items):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[msg.seq]
        if msg.get_type() == "MISSION_REQUEST_INT":
            out = self.mav.mission_item_int_encode(partner[0], partner[1], it.seq, it.frame, it.command,
                                                   it.current, it.autocontinue, it.param1, it.param2, it.param3,
                                                   it.param4, it.x, it.y, it.z, mtype)
        else:
            out = self.mav.mission_item_encode(partner[0], partner[1], it.seq, it.frame, it.command,
                                               it.current, it.autocontinue, it.param1, it.param2, it.param3,
                                               it.param4, it.lat, it.lon, it.z, mtype)
        self._send(out)

    def _on_clear(self, msg) -> None:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype not in TYPES and mtype != ALL:
            self._ack(partner, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self.upload is not None and self.upload.partner != partner:
            self.counters["denied"] += 1
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mtype)
            return
        types = TYPES if mtype == ALL else (mtype,)
        if self.upload is not None and self.upload.mission_type in types:
            self.upload = None
        for t in types:
            self.lists[t] = []
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mtype)
        for t in types:
            self._on_change(t)

    def _on_ack(self, msg) -> None:
        # The GCS's ACK closing a download: nothing to do (downloads are stateless).
        pass


_HANDLERS = {
    "MISSION_COUNT": MissionServer._on_count,
    "MISSION_ITEM_INT": MissionServer._on_item,
    "MISSION_ITEM": MissionServer._on_item,
    "MISSION_REQUEST_LIST": MissionServer._on_request_list,
    "MISSION_REQUEST_INT": MissionServer._on_request,
    "MISSION_REQUEST": MissionServer._on_request,
    "MISSION_CLEAR_ALL": MissionServer._on_clear,
    "MISSION_ACK": MissionServer._on_ack,
}
