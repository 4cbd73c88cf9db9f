"""One simulated ArduPlane-like vehicle on MAVLink 2.

The vehicle is a view onto aircraft ``index`` of a :class:`vehicle_sim.world.World`: it
reports the aircraft's state, serves its mission (:class:`MissionServer`) and its
parameters (:class:`~vehicle_sim.mav.param_server.ParamServer`, ArduPlane's names; the
values live in the world, see :mod:`vehicle_sim.params`), and turns modes and mission
changes into :class:`~vehicle_sim.navigator.NavPoint` routes.

Identity: ``sysid = index + 1``, ``compid = 1`` (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT type
``MAV_TYPE_FIXED_WING`` and autopilot ``MAV_AUTOPILOT_ARDUPILOTMEGA`` with ArduPlane's
custom mode numbers, so MAVProxy and QGroundControl show mode names. With
``[[sim.agents]] autopilot = "px4"`` it presents itself as PX4 instead (HEARTBEAT, modes,
parameter names and encoding, missions without a home item: :mod:`vehicle_sim.mav.px4`).

Modes (ArduPlane numbers)
    ``AUTO`` (10) flies the mission from the current item; ``LOITER`` (12) and
    ``CIRCLE`` (1) circle where the aircraft is; ``RTL`` (11) flies home and circles it;
    ``MANUAL`` (0) and ``FBWA`` (5) keep the heading (no pilot's sticks to follow). Other
    modes are refused (``MAV_RESULT_DENIED``).
    Circles without a radius of their own follow ``WP_LOITER_RAD``; RTL flies at
    ``RTL_ALTITUDE`` and circles at ``RTL_RADIUS`` (:meth:`vehicle_sim.world.World.rtl_point`).
    The vehicle starts airborne, armed, in AUTO without a mission, circling its launch
    point; or, with ``[[sim.agents]] on_ground``, parked, disarmed, in MANUAL.

Ground start (:mod:`vehicle_sim.ground`, the world's state)
    Arming is refused (``PreArm:`` STATUSTEXT, then ``MAV_RESULT_FAILED``) until the
    prearm checks pass (the GPS fix); the reason is also said every 30 s while parked,
    disarmed and not ready. Armed in AUTO with a ``NAV_TAKEOFF`` current item, the
    aircraft takes off (:meth:`Vehicle._maybe_take_off`); the item is reached at its
    altitude and AUTO goes on to the next one. Disarming on the ground is accepted.

Landing (:mod:`vehicle_sim.landing`, the world's state)
    A ``MAV_CMD_NAV_LAND`` item is flown as ArduPlane flies it: the leg to it on the glide
    slope from the previous item's altitude, the flare at ``LAND_FLARE_ALT``, touchdown
    (the item is reached), roll-out, and the disarm ``LAND_DISARMDELAY`` s after touchdown.
    ``MAV_CMD_DO_LAND_START`` is a marker item: setting the current item to it (or
    ``MISSION_START`` from it) flies the items after it, and the ``MAV_CMD_DO_LAND_START``
    command jumps to the nearest marker in AUTO. Each phase is said
    (:mod:`vehicle_sim.mav.landing_report`) with an ``EXTENDED_SYS_STATE``.

Telemetry (:mod:`vehicle_sim.mav.telemetry`)
    Per-message schedules, streaming from the start or only on request (``[sim]
    telemetry``), changed by ``MAV_CMD_SET_MESSAGE_INTERVAL`` and ``REQUEST_DATA_STREAM``.

Current item rules (ArduPilot's)
    Entering AUTO (or ``MISSION_START``) with current item 0 starts at item 1.
    A mission uploaded while none was running (current item 0) starts at item 1 if the
    vehicle is in AUTO. A mission **replaced in flight keeps the current index**: the
    vehicle flies on to the *new* list's item with that index (clamped to the last item)
    until the GCS sets another one with ``MISSION_SET_CURRENT`` or
    ``MAV_CMD_DO_SET_MISSION_CURRENT``. After the last item the vehicle circles it and the
    current index stays on it.

Reboot (``[faults]`` ``kind = "reboot"``, :meth:`Vehicle.reboot`)
    While the autopilot is off the runtime drops everything it would send or receive. It
    comes back as ArduPlane does after a reboot that reset its storage: the mission is
    cleared (home only), current item 0, LOITER where it is, ``time_boot_ms`` from 0,
    sequence numbers from 0, no upload in progress. It stays **armed** (a simplification: a
    real autopilot boots disarmed and cannot be rebooted in flight safely; here the aircraft
    keeps flying so the ground station's recovery can be tested). Home, stream intervals,
    the parameter values and the signing state are kept (they live in parameters and
    storage); a parameter list being sent is dropped. Parked on the ground it boots
    disarmed in MANUAL, as at the start.

Fence, battery, pilot (:mod:`vehicle_sim.autopilot`)
    The world decides breaches, battery failsafes and the pilot's mode switches and hands
    each to :meth:`Vehicle.on_autopilot_event` at the step it happens: the STATUSTEXT, a
    FENCE_STATUS on a breach, and the mode. The FENCE list is parsed into the world's zones
    when it changes (a malformed one is refused, ``MAV_MISSION_INVALID_PARAM1``);
    ``MAV_CMD_DO_FENCE_ENABLE`` sets ``FENCE_ENABLE``. SYS_STATUS carries the geofence and
    battery bits and the battery's voltage, current and remaining charge; BATTERY_STATUS
    (with a battery monitor) and FENCE_STATUS (while the fence is on) stream at 1 Hz.

Targeting: messages with ``target_system``/``target_component`` are handled when they name
this vehicle or broadcast (0). Any exception while handling one message is counted and
the message dropped, so no datagram can stop the vehicle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geodesy import LocalFrame

from .. import ground as _ground
from .. import landing as _landing
from ..fence import BREACH_NONE, FenceError, parse_fence_items
from ..modes import AUTO, CIRCLE, LOITER, MANUAL, MODES, RTL  # ArduPlane's custom modes (FBWA flies as MANUAL)
from ..navigator import NavPoint
from . import px4 as _px4
from .landing_report import LANDED_STATES, landing_texts
from .mission_server import FENCE, MISSION, MissionServer, StoredItem
from .param_server import ParamServer
from .signing import LinkSigner
from .telemetry import TelemetrySchedule

__all__ = ["MODES", "Vehicle"]

FORCE_DISARM_MAGIC = 21196

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
#: Reported as ArduPlane 4.5.0 (official), so tools pick the plane's mode table.
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | 255


#: Telemetry streams: message id -> default interval (s of simulated time). A GCS may
#: change each with MAV_CMD_SET_MESSAGE_INTERVAL (-1 off, 0 default, else microseconds).
DEFAULT_INTERVALS_S = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.25,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 0.25,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 10.0,
    # After the older streams, so that those go out in the order they always did.
    # Slow by default: pymavlink's packing is most of the simulator's cost with 50
    # vehicles (lab.bench.sim), and nothing here needs these faster; a ground station that
    # wants more asks (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM).
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 1.0,
    # Sent only with a battery monitor (BATT_MONITOR != 0) / while the fence is enabled.
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,
}
STEP_S = 0.01  # the world's step; intervals are kept in whole steps
#: ``STATUSTEXT`` of an aircraft armed in AUTO on the ground whose current item is not a
#: NAV_TAKEOFF: it stays there (ArduPlane would not take off either).
NO_TAKEOFF_TEXT = "AUTO: no takeoff item, staying on the ground"
#: VFR_HUD throttle (%): a takeoff at full throttle; in flight a nominal cruise setting
#: (there is no longitudinal model to take it from).
THROTTLE_TAKEOFF_PCT, THROTTLE_CRUISE_PCT = 100, 50
_SENSORS = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
_GEOFENCE, _BATTERY = mavlink.MAV_SYS_STATUS_GEOFENCE, mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
_UINT16_MAX, _INT16_MAX = 65535, 32767
#: BATTERY_STATUS charge_state per failsafe level (none, low, critical).
_CHARGE_STATE = (mavlink.MAV_BATTERY_CHARGE_STATE_OK, mavlink.MAV_BATTERY_CHARGE_STATE_LOW,
                 mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL)
_NEVER = 1 << 62


class _Writer:
    """The file object a pymavlink ``MAVLink`` encoder writes packed bytes to."""

    def __init__(self, sink: Callable[[bytes], None]) -> None:
        self.write = sink


class Vehicle:
    """MAVLink endpoint of one simulated aircraft.

    Parameters
    ----------
    index : int
        Aircraft index in the world (sysid = index + 1).
    world : World
    send : callable(bytes)
        Transmits one datagram (the runtime routes it to the vehicle's link).
    frame : LocalFrame
        Mission origin, for ENU <-> WGS84.
    clock : callable() -> float
        Wall clock (s) of the mission protocol timeouts.
    capacity : int
        Mission items per type.
    fence_capacity : int, optional
        FENCE items (default: the world's, ``[sim] fence_capacity`` or the agent's own).
    signer : LinkSigner, optional
        MAVLink 2 signing: everything the vehicle sends is signed, and every message that
        is not signed with the key, or repeats an old timestamp of its stream, is refused
        before it is looked at (counted in :attr:`signing_rejects`): no command, mission
        write or other request is acted on unless it is signed.
    """

    def __init__(self, index: int, world, send: Callable[[bytes], None], *, frame: LocalFrame,
                 clock: Callable[[], float] = time.monotonic, capacity: int = 724,
                 signer: LinkSigner | None = None, fence_capacity: int | None = None) -> None:
        self.index = index
        self.sysid = index + 1
        #: Presented as PX4 (``[[sim.agents]] autopilot``); the first item flown: 1 after
        #: ArduPilot's home item, 0 on PX4 (no home item).
        self.px4 = world.scenario.sim.agent(index).px4
        self.first_seq = _px4.FIRST_SEQ if self.px4 else 1
        self.compid = mavlink.MAV_COMP_ID_AUTOPILOT1
        self.world = world
        self.frame = frame
        self._send_bytes = send
        self.signer = signer
        self.mav = self._new_encoder()
        self.mode = AUTO
        self.armed = True
        if world.ground.on_ground[index]:
            # A ground start boots as ArduPlane does: disarmed, in its INITIAL_MODE (MANUAL).
            self.mode, self.armed = MANUAL, False
        self.current = 0
        self.errors = 0
        self.handled = 0
        self.reboots = 0
        #: Simulated time (s) of the last boot: ``time_boot_ms`` counts from it.
        self.boot_t = 0.0
        self.last_gcs_heartbeat: float | None = None
        self._clock = clock
        self._capacity = capacity
        home_xy = world.start_xy[index]
        lat, lon, _ = frame.enu_to_geodetic(float(home_xy[0]), float(home_xy[1]), 0.0)
        self.home_latlon = (float(lat), float(lon))
        self.home_xy = np.array(home_xy, dtype=float)
        self._fence_capacity = world.fence_capacity[index] if fence_capacity is None else int(fence_capacity)
        self.missions = self._new_mission_server()
        self.params = self._new_param_server()
        self._sync_fence()
        # This vehicle reports and flies what its autopilot decides by itself (fence, battery, pilot).
        world.attach_autopilot(index, self)
        self._nav_seqs: list[int] = []
        self._after_ack: list = []
        #: message id -> interval in world steps (0: off); and the step each is next due.
        # Stream schedules ([sim] telemetry: streaming from the start, or on request only).
        self.telemetry = TelemetrySchedule(DEFAULT_INTERVALS_S, step_s=STEP_S, mode=world.scenario.sim.telemetry,
                                           always_on=(mavlink.MAVLINK_MSG_ID_HEARTBEAT,))
        #: World step the next ``PreArm:`` STATUSTEXT is due (the first at once).
        self._prearm_due = 0

    @property
    def interval_steps(self) -> dict[int, int]:
        """Message id -> interval in world steps (0: off) (:class:`TelemetrySchedule`)."""
        return self.telemetry.interval_steps

    @property
    def next_due(self) -> dict[int, int]:
        """Message id -> the world step it is next due."""
        return self.telemetry.next_due

    def _new_mission_server(self) -> MissionServer:
        return MissionServer(self.mav, self._send_msg, home=None if self.px4 else self._home_item,
                             on_change=self._mission_changed,
                             capacity=self._capacity, clock=self._clock, fence_capacity=self._fence_capacity,
                             validate=self._validate_list)

    def _new_param_server(self) -> ParamServer:
        if self.px4:
            return _px4.Px4ParamServer(self.index, self.world, self.mav, self._send_msg,
                                       on_change=lambda name: self._sync_fence())
        return ParamServer(self.index, self.world, self.mav, self._send_msg)

    def _sync_fence(self) -> None:
        """PX4 has no fence switch: on while GF_ACTION != 0 and a fence is on board."""
        if self.px4:
            _px4.sync_fence(self.world, self.index, bool(self.missions.items(FENCE)))

    def _new_encoder(self):
        mav = mavlink.MAVLink(_Writer(self._write), srcSystem=self.sysid, srcComponent=self.compid)
        if self.signer is not None:
            self.signer.attach(mav)
        return mav

    def reboot(self) -> None:
        """The autopilot is back from a restart: fresh MAVLink state (module docstring).

        The aircraft's guidance (LOITER where it is) is set by the world, which also held
        its heading while the autopilot was off.
        """
        self.mav = self._new_encoder()
        self.missions = self._new_mission_server()   # the FENCE list too (the world clears its zones)
        # The values are in the world's store (storage); only a list being sent is lost.
        self.params = self._new_param_server()
        self._sync_fence()   # the FENCE list is gone
        self.mode = LOITER
        self.armed = True
        if self.world.ground.parked(self.index):
            # Parked on the ground it boots as at the start: disarmed, MANUAL, prearm
            # checks said again (a takeoff under way goes on, armed, as a flight does).
            self.mode, self.armed = MANUAL, False
            self._prearm_due = 0
        self.current = 0
        self._nav_seqs = []
        self._after_ack = []
        self.last_gcs_heartbeat = None
        self.boot_t = self.world.t
        self.reboots += 1
        self.send_heartbeat()

    # -- transmit ------------------------------------------------------------------------
    def _write(self, buf) -> None:
        self._send_bytes(bytes(buf))

    def _send_msg(self, msg) -> None:
        if self.signer is not None:
            self.signer.stamp(self.mav)
        self.mav.send(msg)

    @property
    def signing_rejects(self) -> dict[str, int]:
        """Messages refused by the signature check, by reason (all 0 without signing)."""
        c = self.signer.counts if self.signer is not None else {}
        return {r: int(c.get(r, 0)) for r in ("unsigned", "bad_signature", "replayed")}

    @property
    def t_boot_ms(self) -> int:
        return int(round((self.world.t - self.boot_t) * 1000.0))

    # -- state helpers -------------------------------------------------------------------
    def _home_item(self) -> StoredItem:
        return StoredItem(seq=0, frame=mavlink.MAV_FRAME_GLOBAL, command=mavlink.MAV_CMD_NAV_WAYPOINT, current=0,
                           autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                           x=int(round(self.home_latlon[0] * 1e7)), y=int(round(self.home_latlon[1] * 1e7)),
                           z=float(self.frame.alt0))

    def _route(self) -> tuple[NavPoint, ...]:
        """The MISSION list's navigation items as ENU NavPoints (ArduPilot's item 0, home, excluded)."""
        pts = []
        acc_default = self.world.acceptance_m
        for it in self.missions.items(MISSION)[self.first_seq:]:
            cmd = it.command
            if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                pts.append(self.world.rtl_point(self.index, self.home_xy, seq=it.seq))
                continue
            if cmd not in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM,
                           mavlink.MAV_CMD_NAV_LOITER_TURNS, mavlink.MAV_CMD_NAV_LOITER_TIME,
                           mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
                           mavlink.MAV_CMD_NAV_LAND):
                continue
            if it.x == 0 and it.y == 0:
                continue  # "no position" (e.g. a takeoff at the current location)
            xy = self.frame.latlon_to_xy(np.array([it.lat, it.lon]))
            if cmd == mavlink.MAV_CMD_NAV_LAND:
                # On the ground at the origin's height, whatever the item's altitude says.
                pts.append(NavPoint(float(xy[0]), float(xy[1]), seq=it.seq, acceptance_m=acc_default, land=True))
                continue
            acc = acc_default
            given = cmd == mavlink.MAV_CMD_NAV_WAYPOINT and math.isfinite(it.param2) and it.param2 > 0
            if given:
                acc = float(it.param2)
            radius, direction = None, 1  # None: the aircraft's WP_LOITER_RAD, as ArduPlane's param3 = 0
            if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM and math.isfinite(it.param3) and it.param3 != 0:
                radius, direction = abs(float(it.param3)), (1 if it.param3 > 0 else -1)
            pts.append(NavPoint(float(xy[0]), float(xy[1]), seq=it.seq, acceptance_m=acc, acceptance_given=given,
                                loiter=cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM, loiter_radius_m=radius,
                                direction=direction, alt_m=self._item_alt(it)))
        return tuple(pts)

    def _item_alt(self, it) -> float | None:
        """An item's altitude above the origin (m), or None to keep the current one.

        Relative and terrain frames are taken above home (flat ground at the origin);
        absolute frames less the origin's altitude. Only a NAV_LAND item goes to the ground,
        so an altitude at or below it (a 0 some ground stations send for "unchanged") keeps
        the altitude it has.
        """
        absolute = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)
        alt = float(it.z) - (self.frame.alt0 if it.frame in absolute else 0.0)
        return alt if math.isfinite(alt) and alt > 0 else None

    def _fly_auto(self) -> None:
        """Point the navigator at the mission from the current item."""
        route = self._route()
        self._nav_seqs = [p.seq for p in route]
        if not route:
            self.world.loiter(self.index, self.home_xy)
            self._maybe_take_off()
            return
        if self.current < self.first_seq:
            self.current = self.first_seq
        n = self.missions.count(MISSION)
        self.current = min(self.current, n - 1)
        idx = next((k for k, s in enumerate(self._nav_seqs) if s >= self.current), len(route) - 1)
        self.world.set_route(self.index, route, index=idx)
        self._maybe_take_off()

    def _maybe_take_off(self) -> None:
        """Parked, armed, in AUTO: take off if the current item (item 1 when none is yet) is a
        NAV_TAKEOFF, as ArduPlane's AUTO takeoff: to the item's altitude (z; 0 or below:
        ``TKOFF_ALT``) at its param1 pitch (0: the default, :mod:`vehicle_sim.ground`).
        Any other item keeps the aircraft on the ground, with a STATUSTEXT saying so."""
        i = self.index
        if self.mode != AUTO or not self.armed or not self.world.ground.parked(i):
            return
        items = self.missions.items(MISSION)
        seq = max(self.current, self.first_seq)
        it = items[seq] if seq < len(items) else None
        if it is None or it.command != mavlink.MAV_CMD_NAV_TAKEOFF:
            self.send_statustext(mavlink.MAV_SEVERITY_WARNING, NO_TAKEOFF_TEXT)
            return
        alt = self._item_alt(it)
        if alt is None:
            alt = float(self.world.params[i].get("TKOFF_ALT"))
        if not alt > 0:
            self.send_statustext(mavlink.MAV_SEVERITY_WARNING, NO_TAKEOFF_TEXT)
            return
        pitch = float(it.param1) if math.isfinite(it.param1) and it.param1 > 0 else _ground.DEFAULT_TAKEOFF_PITCH_DEG
        if self.world.takeoff(i, alt_m=alt, pitch_deg=pitch, seq=it.seq):
            self.current = it.seq

    def _set_mode(self, mode: int) -> bool:
        if mode not in MODES.values():
            return False
        self.mode = mode
        if mode == AUTO:
            self._fly_auto()
        elif mode in (LOITER, CIRCLE):
            self.world.loiter(self.index)
        elif mode == RTL:
            self.world.return_to_launch(self.index, home=self.home_xy)
        else:
            self.world.hold_heading(self.index)
        self.send_heartbeat()
        return True

    def _land_start(self) -> bool:
        """``MAV_CMD_DO_LAND_START`` as a command: fly the mission from its ``DO_LAND_START``
        marker nearest the aircraft (ArduPlane's choice among several), in AUTO. False when
        the mission has none."""
        items = self.missions.items(MISSION)
        marks = [it for it in items[self.first_seq:] if it.command == mavlink.MAV_CMD_DO_LAND_START]
        if not marks:
            return False
        here = self.world.fleet.xy[self.index]

        def dist(it) -> float:
            if it.x == 0 and it.y == 0:
                return 0.0   # a marker without a position: as near as can be (the first wins)
            xy = self.frame.latlon_to_xy(np.array([it.lat, it.lon]))
            return float(np.hypot(*(xy - here)))

        self.current = min(marks, key=dist).seq
        return self._set_mode(AUTO)

    def _set_current(self, seq: int) -> bool:
        if not 0 <= seq < self.missions.count(MISSION):
            return False
        self.current = seq
        if self.mode == AUTO:
            self._fly_auto()
        self.send_mission_current()
        return True

    def _validate_list(self, mission_type: int, items: list[StoredItem]) -> int:
        """A complete upload, before it replaces the list: a FENCE list must describe zones
        (ArduPilot refuses a malformed fence too); other lists are taken as they are."""
        if mission_type != FENCE:
            return mavlink.MAV_MISSION_ACCEPTED
        try:
            parse_fence_items(items, self.frame.latlon_to_xy)
        except FenceError as exc:
            self.send_statustext(mavlink.MAV_SEVERITY_WARNING, str(exc)[:50])
            return mavlink.MAV_MISSION_INVALID_PARAM1
        return mavlink.MAV_MISSION_ACCEPTED

    def _mission_changed(self, mission_type: int) -> None:
        if mission_type == FENCE:
            # Parsed once, here, into the world's ENU (the frame mission items use).
            items = self.missions.items(FENCE)
            self.world.set_fence(self.index, parse_fence_items(items, self.frame.latlon_to_xy) if items else None)
            self._sync_fence()
            return
        if mission_type != MISSION:
            return
        n = self.missions.count(MISSION)
        if n <= self.first_seq:
            self.current = 0
        elif self.current >= n:
            self.current = n - 1
        if self.mode == AUTO:
            self._fly_auto()
        self.send_mission_current()

    # -- receive -------------------------------------------------------------------------
    def handle(self, msg) -> None:
        """Handle one decoded message (any exception is contained and counted)."""
        try:
            if self.signer is not None and msg.get_type() != "BAD_DATA" and self.signer.check(msg) is not None:
                return
            self._handle(msg)
        except Exception:  # noqa: BLE001 - one bad message must never stop the vehicle
            self.errors += 1

    def _addressed(self, msg) -> bool:
        ts = getattr(msg, "target_system", None)
        if ts is None:
            return True
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _handle(self, msg) -> None:
        t = msg.get_type()
        if t == "BAD_DATA":
            self.errors += 1
            return
        if t == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.last_gcs_heartbeat = self._clock()
            return
        if not self._addressed(msg):
            return
        self.handled += 1
        if self.missions.handle(msg) or self.params.handle(msg):
            return
        if t == "MISSION_SET_CURRENT":
            if not self._set_current(int(msg.seq)):
                self.send_mission_current()
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if t == "COMMAND_LONG":
                params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
            else:
                params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z]
            self._after_ack = []
            result = self._command(int(msg.command), params)
            self._send_msg(self.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()))
            # Requested messages follow their ACK (MAV_CMD_REQUEST_MESSAGE's order).
            for fn in self._after_ack:
                fn()
            self._after_ack = []
        elif t == "SET_MODE":
            if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self._set_mode(_px4.mode_from_custom(msg.custom_mode) if self.px4 else int(msg.custom_mode))
        elif t == "REQUEST_DATA_STREAM":
            # ArduPilot's legacy stream groups; no reply, as ArduPilot.
            self.telemetry.request_data_stream(int(msg.req_stream_id), float(msg.req_message_rate),
                                               bool(msg.start_stop))

    def _command(self, cmd: int, p: list) -> int:
        ok, no, unsup = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                why = self.world.arm(self.index)
                if why is not None:
                    # ArduPilot says why, then answers FAILED (a failed prearm check).
                    self.send_statustext(mavlink.MAV_SEVERITY_CRITICAL, f"PreArm: {why}")
                    return mavlink.MAV_RESULT_FAILED
                self.armed = True
                self._maybe_take_off()
                return ok
            if self.world.disarm(self.index):   # on the ground (a ground roll stops)
                self.armed = False
                return ok
            # ArduPlane refuses to disarm in flight unless forced.
            if int(round(p[1])) == FORCE_DISARM_MAGIC:
                self.armed = False
                return ok
            return no
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                # PX4: param2 main mode, param3 sub mode; ArduPilot: param2 the custom mode.
                mode = _px4.mode_from(p[1], p[2]) if self.px4 else int(p[1])
                return ok if mode is not None and self._set_mode(mode) else no
            return no
        if cmd == mavlink.MAV_CMD_MISSION_START:
            if not self._route():
                return no
            first = int(p[0])
            self.current = first if first > 0 else self.first_seq
            return ok if self._set_mode(AUTO) else no
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return ok if self._set_current(int(p[0])) else no
        if cmd == mavlink.MAV_CMD_DO_LAND_START:
            return ok if self._land_start() else mavlink.MAV_RESULT_FAILED
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ok if self._set_mode(RTL) else no
        if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            return ok if self._set_mode(LOITER) else no
        if cmd == mavlink.MAV_CMD_DO_FENCE_ENABLE and self.px4:
            return unsup   # PX4's fence follows GF_ACTION and the uploaded fence (_sync_fence)
        if cmd == mavlink.MAV_CMD_DO_FENCE_ENABLE:
            # ArduPilot's enable() sets FENCE_ENABLE (a PARAM_REQUEST reads it back); 2 turns
            # off only a floor fence, which this autopilot has none of.
            action = int(round(p[0])) if math.isfinite(p[0]) else -1
            if action in (0, 1):
                self.world.set_parameter(self.index, "FENCE_ENABLE", action)
            return ok if action in (0, 1, 2) else mavlink.MAV_RESULT_FAILED
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ok if self.set_interval(int(p[0]), float(p[1])) else unsup
        if cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            msgid = int(p[0])
            us = self.telemetry.interval_us(msgid)
            if us is None:
                return unsup
            self._after_ack.append(lambda: self._send_msg(self.mav.message_interval_encode(msgid, us)))
            return ok
        if cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._after_ack.append(self.send_autopilot_version)
            return ok
        if cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            self._after_ack.append(self.send_home_position)
            return ok
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            senders = {
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.send_autopilot_version,
                mavlink.MAVLINK_MSG_ID_HOME_POSITION: self.send_home_position,
                mavlink.MAVLINK_MSG_ID_HEARTBEAT: self.send_heartbeat,
                mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: self.send_mission_current,
                mavlink.MAVLINK_MSG_ID_SYS_STATUS: self.send_sys_status,
                mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: lambda: self.send_position(*self._position()),
                mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: lambda: self.send_gps_raw(*self._position()),
                mavlink.MAVLINK_MSG_ID_ATTITUDE: self.send_attitude,
                mavlink.MAVLINK_MSG_ID_VFR_HUD: self.send_vfr_hud,
                mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: self.send_battery_status,
                mavlink.MAVLINK_MSG_ID_FENCE_STATUS: self.send_fence_status,
                mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.send_extended_sys_state,
            }
            fn = senders.get(int(p[0]))
            if fn is None:
                return unsup
            self._after_ack.append(fn)
            return ok
        return unsup

    def set_interval(self, msgid: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL: -1 disables, 0 restores the default, > 0 microseconds
        (:meth:`TelemetrySchedule.set_interval`)."""
        return self.telemetry.set_interval(msgid, interval_us)

    def due(self, step: int) -> list[int]:
        """Stream message ids due at world step ``step`` (and schedules their next time)."""
        return self.telemetry.due(step)

    def next_due_step(self) -> int:
        """The earliest step at which a stream, the next values of a parameter list or a
        ``PreArm:`` text is due (a large number when nothing is)."""
        return min(self.telemetry.next_due_step(), self.params.next_due_step(), self._prearm_due)

    def pump_prearm(self, step: int) -> None:
        """While parked, disarmed and failing its prearm checks: the ``PreArm:`` STATUSTEXT
        (CRITICAL) at once, then every :data:`vehicle_sim.ground.PREARM_PERIOD_S` of
        simulated time, as ArduPilot repeats it. Ready once, ready for good (the GPS keeps
        its fix), so the texts then stop."""
        if step < self._prearm_due:
            return
        g, i = self.world.ground, self.index
        why = g.prearm_failure(i, self.world.t)
        if why is None:
            self._prearm_due = _NEVER
            return
        if not self.armed and g.parked(i):
            self.send_statustext(mavlink.MAV_SEVERITY_CRITICAL, f"PreArm: {why}")
        self._prearm_due = step + int(round(_ground.PREARM_PERIOD_S / STEP_S))

    # -- events from the world -----------------------------------------------------------
    def on_reached(self, seq: int, *, takeoff: bool = False) -> None:
        """The navigator reached mission item ``seq``; ``takeoff``: a NAV_TAKEOFF flown from the
        ground reached its altitude, and AUTO goes on to the next item (another mode, set
        during the takeoff, takes over from there)."""
        self._send_msg(self.mav.mission_item_reached_encode(seq))
        if takeoff and self.mode != AUTO:
            # The world holds the heading at the takeoff's end: fly the mode from here.
            self._set_mode(self.mode)
            return
        if self.mode != AUTO:
            return
        if takeoff:
            # On to the next item (unless the GCS set another one during the takeoff); the
            # world holds the heading until a route is given, so give it one either way.
            if self.current == seq:
                self.current = min(seq + 1, max(self.missions.count(MISSION) - 1, 0))
            self._fly_auto()
            self.send_mission_current()
            return
        # The navigator has moved on (or, after the last item, stays on it and circles).
        cur = self.world.navigator.current_seq(self.index)
        if cur >= 0:
            self.current = cur
        self.send_mission_current()

    def on_landing_event(self, ev) -> None:
        """The world's :class:`vehicle_sim.landing.LandingEvent` for this aircraft, at the step
        it happens: its texts and EXTENDED_SYS_STATE; at the disarm, disarmed, said in a
        HEARTBEAT at once (armed bit cleared, STANDBY). The NAV_LAND item's MISSION_ITEM_REACHED
        at touchdown comes with the world's other reached items (:meth:`on_reached`)."""
        if ev.kind == "disarm":
            self.armed = False
        texts = landing_texts(ev.kind, px4=self.px4, flare_alt_m=ev.alt_m)
        for severity, text in texts:
            self.send_statustext(severity, text)
        if ev.kind != "stopped":
            self.send_extended_sys_state()
        if ev.kind == "disarm":
            self.send_heartbeat()

    def send_extended_sys_state(self) -> None:
        """EXTENDED_SYS_STATE: no VTOL state, the landed state (on the ground, taking off,
        landing, in the air). Sent at each landing phase and on request (not streamed)."""
        state = LANDED_STATES[self.world.landed_state(self.index)]
        self._send_msg(self.mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, state))

    # -- telemetry -----------------------------------------------------------------------
    def send_heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode == MANUAL:
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.mode in (AUTO, RTL, LOITER, CIRCLE):
                base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        autopilot, custom = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, self.mode
        if self.px4:
            autopilot, custom = mavlink.MAV_AUTOPILOT_PX4, _px4.custom_mode(self.mode)
        self._send_msg(self.mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, autopilot, base, custom, status, 3))

    def send_position(self, lat: float, lon: float, vel) -> None:
        """GLOBAL_POSITION_INT; ``lat``/``lon`` (deg) and ENU ``vel`` (2,) (m/s) are computed
        in one batch for all vehicles by the caller."""
        w, i = self.world, self.index
        alt = float(w.fleet.alt[i])
        psi = float(w.fleet.heading[i])
        hdg = int(round(math.degrees(psi) * 100.0)) % 36000
        self._send_msg(self.mav.global_position_int_encode(
            self.t_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round((self.frame.alt0 + alt) * 1000.0)), int(round(alt * 1000.0)),
            int(round(float(vel[1]) * 100.0)), int(round(float(vel[0]) * 100.0)),
            # vz is down-positive; the climb of the last step (a takeoff, a layer change).
            int(round(-float(w.fleet.climb[i]) * 100.0)), hdg))

    def _position(self) -> tuple[float, float, np.ndarray]:
        """This aircraft's latitude, longitude (deg) and ENU ground velocity (m/s), for a
        message sent alone (the runtime computes the streams' in one batch)."""
        w, i = self.world, self.index
        lat, lon, _ = self.frame.enu_to_geodetic(float(w.fleet.xy[i, 0]), float(w.fleet.xy[i, 1]), 0.0)
        return float(lat), float(lon), w.agent_velocity[i]

    def _pitch(self) -> float:
        """Flight-path pitch (rad): the climb over the forward speed (0 when level or parked)."""
        f, i = self.world.fleet, self.index
        return math.atan2(float(f.climb[i]), float(f.speed[i])) if f.climb[i] else 0.0

    def send_attitude(self) -> None:
        """ATTITUDE: bank, heading and body rates from the lateral state, pitch from the climb."""
        w, i = self.world, self.index
        psi = float(w.fleet.heading[i])
        lat_state = w.fleet.lat[i]
        self._send_msg(self.mav.attitude_encode(self.t_boot_ms, float(lat_state[3]), self._pitch(), psi,
                                                float(lat_state[1]), 0.0, float(lat_state[2])))

    def send_gps_raw(self, lat: float, lon: float, vel) -> None:
        """GPS_RAW_INT: the fix of :meth:`vehicle_sim.ground.GroundState.gps` (an aircraft that
        starts airborne has a 3D fix from the start); without a fix no position (zeros, as
        a receiver without one reports). ``lat``/``lon`` (deg), ENU ``vel`` (2,) (m/s)."""
        w, i = self.world, self.index
        gps = w.ground.gps(i, w.t)
        if not gps.fixed:
            self._send_msg(self.mav.gps_raw_int_encode(self.t_boot_ms * 1000, gps.fix_type, 0, 0, 0, gps.eph_cm,
                                                       gps.epv_cm, 0, 65535, gps.satellites))
            return
        speed = math.hypot(float(vel[0]), float(vel[1]))
        # Course over ground (cdeg); at rest the heading (ArduPilot reports the last course).
        cog = math.degrees(math.atan2(float(vel[0]), float(vel[1]))) if speed > 0.1 \
            else math.degrees(float(w.fleet.heading[i]))
        alt = float(w.fleet.alt[i])
        self._send_msg(self.mav.gps_raw_int_encode(
            self.t_boot_ms * 1000, gps.fix_type, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round((self.frame.alt0 + alt) * 1000.0)), gps.eph_cm, gps.epv_cm, int(round(speed * 100.0)),
            int(round(cog * 100.0)) % 36000, gps.satellites))

    def send_vfr_hud(self) -> None:
        """VFR_HUD: airspeed (the forward speed, no wind), ground speed, heading (deg),
        throttle (0 on the ground unless taking off, 100 taking off, else a nominal cruise
        setting), altitude (m above mean sea level) and climb (m/s)."""
        w, i = self.world, self.index
        f, g = w.fleet, w.ground
        vel = w.agent_velocity[i]
        phase = int(g.phase[i])
        if phase == _ground.PARKED or w.landing.phase[i] >= _landing.FLARE:
            throttle = 0   # parked, rolling out, or flaring (the throttle is cut in the flare)
        elif phase in (_ground.ROLL, _ground.CLIMB):
            throttle = THROTTLE_TAKEOFF_PCT
        else:
            throttle = THROTTLE_CRUISE_PCT
        hdg = int(round(math.degrees(float(f.heading[i])))) % 360
        self._send_msg(self.mav.vfr_hud_encode(float(f.speed[i]), math.hypot(float(vel[0]), float(vel[1])), hdg,
                                               throttle, self.frame.alt0 + float(f.alt[i]), float(f.climb[i])))

    def send_statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT (``MAV_SEVERITY_*``), cut to the field's 50 characters."""
        self._send_msg(self.mav.statustext_encode(severity, text[:50].encode("ascii", errors="replace")))

    def _sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS sensors (present, enabled, healthy): the GPS, healthy with a 3D fix, and
        ArduPilot's prearm-check bit, healthy when the checks pass."""
        w, i = self.world, self.index
        health = 0
        if w.ground.gps(i, w.t).fixed:
            health |= mavlink.MAV_SYS_STATUS_SENSOR_GPS
        if w.ground.ready(i, w.t):
            health |= mavlink.MAV_SYS_STATUS_PREARM_CHECK
        present, enabled = _SENSORS, _SENSORS
        # The geofence, as ArduPilot: always present, enabled while on, unhealthy while breached.
        ap = w.autopilot
        present |= _GEOFENCE
        if ap.fence_enabled(i):
            enabled |= _GEOFENCE
        if not ap.fence.breaches[i]:
            health |= _GEOFENCE
        # The battery, with a monitor: unhealthy once a failsafe level is reached.
        batt = ap.battery_report(i)
        if batt is not None:
            present |= _BATTERY
            enabled |= _BATTERY
            if batt.level == 0:
                health |= _BATTERY
        return present, enabled, health

    def _battery_fields(self) -> tuple[int, int, int]:
        """SYS_STATUS ``voltage_battery`` (mV), ``current_battery`` (cA) and
        ``battery_remaining`` (%): UINT16_MAX, -1, -1 where not measured (no monitor; no
        current sensor)."""
        batt = self.world.autopilot.battery_report(self.index)
        if batt is None:
            return _UINT16_MAX, -1, -1
        current = -1 if batt.current_a is None else int(round(batt.current_a * 100.0))
        return int(round(batt.volts * 1000.0)), current, batt.remaining_pct

    def send_sys_status(self, *, drop_rate_pct: float = 0.0) -> None:
        self._send_msg(self.mav.sys_status_encode(*self._sensor_bits(), 100, *self._battery_fields(),
                                                  int(min(10000, drop_rate_pct * 100)), 0, 0, 0, 0, 0))

    def send_battery_status(self) -> None:
        """BATTERY_STATUS of battery 0, with a monitor (none with ``BATT_MONITOR`` 0): the pack
        voltage in ``voltages[0]`` (the others UINT16_MAX: no cell monitor), current (cA),
        charge used (mAh), energy used (hJ), remaining (%), charge state from the failsafe
        level; -1 where not measured."""
        batt = self.world.autopilot.battery_report(self.index)
        if batt is None:
            return
        volts = [int(round(batt.volts * 1000.0))] + [_UINT16_MAX] * 9
        current = -1 if batt.current_a is None else int(round(batt.current_a * 100.0))
        used = -1 if batt.used_mah is None else int(round(batt.used_mah))
        energy = -1 if batt.energy_j is None else int(round(batt.energy_j / 100.0))
        self._send_msg(self.mav.battery_status_encode(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, _INT16_MAX, volts, current, used,
            energy, batt.remaining_pct, 0, _CHARGE_STATE[batt.level]))

    def send_fence_status(self) -> None:
        """FENCE_STATUS while the fence is enabled (nothing otherwise, as ArduPilot): breached
        now, breaches since boot, the breach type now, when the last breach began (ms since
        boot) and the mitigation (NONE when FENCE_ACTION reports only, else UNKNOWN: MAVLink
        has no value for an RTL)."""
        ap, i = self.world.autopilot, self.index
        if not ap.fence_enabled(i):
            return
        f = ap.fence
        bt = float(f.breach_t[i])
        t_ms = 0 if not math.isfinite(bt) else max(0, int(round((bt - self.boot_t) * 1000.0)))
        kind = f.breach_type(i)
        action = int(self.world.params[i].get("FENCE_ACTION"))
        mitigation = mavlink.FENCE_MITIGATE_NONE if action == 0 else mavlink.FENCE_MITIGATE_UNKNOWN
        self._send_msg(self.mav.fence_status_encode(int(kind != BREACH_NONE), min(int(f.count[i]), 65535), kind,
                                                    t_ms, mitigation))

    # -- what the autopilot decides by itself (vehicle_sim.autopilot) ---------------------
    def on_autopilot_event(self, ev) -> None:
        """The world's :class:`vehicle_sim.autopilot.AutopilotEvent` for this aircraft, at the
        step it happens: its texts, FENCE_STATUS at once on a breach (ArduPilot sends it
        then), and the mode it asks for unless already in it (ArduPlane's ``set_mode`` to the
        current mode does nothing, so an RTL under way is not restarted)."""
        for severity, text in ev.texts:
            self.send_statustext(severity, _px4.px4_text(text, self.world.params[self.index]) if self.px4 else text)
        if ev.kind == "fence":
            self.send_fence_status()
        if ev.mode is not None and MODES[ev.mode] != self.mode:
            self._set_mode(MODES[ev.mode])

    def send_mission_current(self) -> None:
        """MISSION_CURRENT with MAVLink 2's total (ArduPilot: home excluded, on the last item
        seq == total; PX4: the number of items), mission state and mode."""
        n = self.missions.count(MISSION)
        if n <= self.first_seq:
            total, state = 65535, mavlink.MISSION_STATE_NO_MISSION
        else:
            total = n if self.px4 else n - 1
            if self.current == 0 and not (self.px4 and self.mode == AUTO):
                state = mavlink.MISSION_STATE_NOT_STARTED
            elif self.mode == AUTO and self.current == n - 1 and self.world.navigator.complete[self.index]:
                state = mavlink.MISSION_STATE_COMPLETE
            else:
                state = mavlink.MISSION_STATE_ACTIVE
        self._send_msg(self.mav.mission_current_encode(self.current, total, state, 1 if self.mode == AUTO else 2))

    def send_home_position(self) -> None:
        lat, lon = self.home_latlon
        self._send_msg(self.mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                                     int(round(self.frame.alt0 * 1000)), 0.0, 0.0, 0.0,
                                                     [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.t_boot_ms * 1000))

    def send_autopilot_version(self) -> None:
        caps, version = (CAPABILITIES | _px4.CAPABILITY_BYTEWISE, _px4.FLIGHT_SW_VERSION) if self.px4 \
            else (CAPABILITIES, FLIGHT_SW_VERSION)
        self._send_msg(self.mav.autopilot_version_encode(caps, version, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, self.sysid))
