"""One simulated ArduPlane-like vehicle on MAVLink 2.

The vehicle is a view onto aircraft ``index`` of a :class:`vehicle_sim.world.World`: it
reports the aircraft's state, serves its mission (:class:`MissionServer`) and its
parameters (:class:`~vehicle_sim.mav.param_server.ParamServer`, ArduPlane's names; the
values live in the world, see :mod:`vehicle_sim.params`), and turns modes and mission
changes into :class:`~vehicle_sim.navigator.NavPoint` routes.

Identity: ``sysid = index + 1``, ``compid = 1`` (MAV_COMP_ID_AUTOPILOT1), HEARTBEAT type
``MAV_TYPE_FIXED_WING`` and autopilot ``MAV_AUTOPILOT_ARDUPILOTMEGA`` with ArduPlane's
custom mode numbers, so MAVProxy and QGroundControl show mode names.

Modes (ArduPlane numbers)
    ``AUTO`` (10) flies the mission from the current item; ``LOITER`` (12) and
    ``CIRCLE`` (1) circle where the aircraft is; ``RTL`` (11) flies home and circles it;
    ``MANUAL`` (0) keeps the heading. Other modes are refused (``MAV_RESULT_DENIED``).
    Circles without a radius of their own follow ``WP_LOITER_RAD``; RTL flies at
    ``RTL_ALTITUDE`` and circles at ``RTL_RADIUS`` (:meth:`vehicle_sim.world.World.rtl_point`).
    The vehicle starts airborne, armed, in AUTO without a mission, circling its launch
    point.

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
    storage); a parameter list being sent is dropped.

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

from ..navigator import NavPoint
from .mission_server import MISSION, MissionServer, StoredItem
from .param_server import ParamServer
from .signing import LinkSigner

__all__ = ["MODES", "Vehicle"]

MANUAL, CIRCLE, AUTO, RTL, LOITER = 0, 1, 10, 11, 12
MODES = {"MANUAL": MANUAL, "CIRCLE": CIRCLE, "AUTO": AUTO, "RTL": RTL, "LOITER": LOITER}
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
}
STEP_S = 0.01  # the world's step; intervals are kept in whole steps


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
    signer : LinkSigner, optional
        MAVLink 2 signing: everything the vehicle sends is signed, and every message that
        is not signed with the key, or repeats an old timestamp of its stream, is refused
        before it is looked at (counted in :attr:`signing_rejects`): no command, mission
        write or other request is acted on unless it is signed.
    """

    def __init__(self, index: int, world, send: Callable[[bytes], None], *, frame: LocalFrame,
                 clock: Callable[[], float] = time.monotonic, capacity: int = 724,
                 signer: LinkSigner | None = None) -> None:
        self.index = index
        self.sysid = index + 1
        self.compid = mavlink.MAV_COMP_ID_AUTOPILOT1
        self.world = world
        self.frame = frame
        self._send_bytes = send
        self.signer = signer
        self.mav = self._new_encoder()
        self.mode = AUTO
        self.armed = True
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
        self.missions = MissionServer(self.mav, self._send_msg, home=self._home_item,
                                      on_change=self._mission_changed, capacity=capacity, clock=clock)
        self.params = ParamServer(index, world, self.mav, self._send_msg)
        self._nav_seqs: list[int] = []
        self._after_ack: list = []
        #: message id -> interval in world steps (0: off); and the step each is next due.
        self.interval_steps = {k: max(1, int(round(v / STEP_S))) for k, v in DEFAULT_INTERVALS_S.items()}
        self.next_due = {k: 0 for k in DEFAULT_INTERVALS_S}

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
        self.missions = MissionServer(self.mav, self._send_msg, home=self._home_item,
                                      on_change=self._mission_changed, capacity=self._capacity, clock=self._clock)
        # The values are in the world's store (storage); only a list being sent is lost.
        self.params = ParamServer(self.index, self.world, self.mav, self._send_msg)
        self.mode = LOITER
        self.armed = True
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
        """The MISSION list's navigation items as ENU NavPoints (item 0, home, excluded)."""
        pts = []
        acc_default = self.world.acceptance_m
        for it in self.missions.items(MISSION)[1:]:
            cmd = it.command
            if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                pts.append(self.world.rtl_point(self.index, self.home_xy, seq=it.seq))
                continue
            if cmd not in (mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_LOITER_UNLIM,
                           mavlink.MAV_CMD_NAV_LOITER_TURNS, mavlink.MAV_CMD_NAV_LOITER_TIME,
                           mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LOITER_TO_ALT):
                continue
            if it.x == 0 and it.y == 0:
                continue  # "no position" (e.g. a takeoff at the current location)
            xy = self.frame.latlon_to_xy(np.array([it.lat, it.lon]))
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
        absolute frames less the origin's altitude. This aircraft does not land, so an
        altitude at or below the ground (a 0 some ground stations send for "unchanged")
        keeps the altitude it has.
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
            return
        if self.current == 0:
            self.current = 1
        n = self.missions.count(MISSION)
        self.current = min(self.current, n - 1)
        idx = next((k for k, s in enumerate(self._nav_seqs) if s >= self.current), len(route) - 1)
        self.world.set_route(self.index, route, index=idx)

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

    def _set_current(self, seq: int) -> bool:
        if not 0 <= seq < self.missions.count(MISSION):
            return False
        self.current = seq
        if self.mode == AUTO:
            self._fly_auto()
        self.send_mission_current()
        return True

    def _mission_changed(self, mission_type: int) -> None:
        if mission_type != MISSION:
            return
        n = self.missions.count(MISSION)
        if n <= 1:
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
                self._set_mode(int(msg.custom_mode))

    def _command(self, cmd: int, p: list) -> int:
        ok, no, unsup = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_UNSUPPORTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                self.armed = True
                return ok
            # ArduPlane refuses to disarm in flight unless forced.
            if int(round(p[1])) == FORCE_DISARM_MAGIC:
                self.armed = False
                return ok
            return no
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return ok if self._set_mode(int(p[1])) else no
            return no
        if cmd == mavlink.MAV_CMD_MISSION_START:
            if not self._route():
                return no
            first = int(p[0])
            self.current = first if first > 0 else 1
            return ok if self._set_mode(AUTO) else no
        if cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return ok if self._set_current(int(p[0])) else no
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ok if self._set_mode(RTL) else no
        if cmd == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            return ok if self._set_mode(LOITER) else no
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ok if self.set_interval(int(p[0]), float(p[1])) else unsup
        if cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            msgid = int(p[0])
            if msgid not in self.interval_steps:
                return unsup
            steps = self.interval_steps[msgid]
            self._after_ack.append(lambda: self._send_msg(self.mav.message_interval_encode(
                msgid, int(round(steps * STEP_S * 1e6)) if steps else -1)))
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
            }
            fn = senders.get(int(p[0]))
            if fn is None:
                return unsup
            self._after_ack.append(fn)
            return ok
        return unsup

    def set_interval(self, msgid: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL: -1 disables, 0 restores the default, > 0 microseconds."""
        if msgid not in self.interval_steps or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            self.interval_steps[msgid] = 0
        elif interval_us == 0:
            self.interval_steps[msgid] = max(1, int(round(DEFAULT_INTERVALS_S[msgid] / STEP_S)))
        else:
            self.interval_steps[msgid] = max(1, int(round(interval_us * 1e-6 / STEP_S)))
        self.next_due[msgid] = 0
        return True

    def due(self, step: int) -> list[int]:
        """Stream message ids due at world step ``step`` (and schedules their next time)."""
        out = []
        for msgid, n in self.interval_steps.items():
            if n and step >= self.next_due[msgid]:
                out.append(msgid)
                # Keep a fixed phase (no drift) unless we fell more than a period behind.
                nxt = self.next_due[msgid] + n
                self.next_due[msgid] = nxt if nxt > step else step + n
        return out

    def next_due_step(self) -> int:
        """The earliest step at which a stream, or the next values of a parameter list, is
        due (a large number when nothing is)."""
        streams = min((self.next_due[k] for k, n in self.interval_steps.items() if n), default=1 << 62)
        return min(streams, self.params.next_due_step())

    # -- events from the world -----------------------------------------------------------
    def on_reached(self, seq: int) -> None:
        """The navigator reached mission item ``seq``."""
        self._send_msg(self.mav.mission_item_reached_encode(seq))
        if self.mode != AUTO:
            return
        # The navigator has moved on (or, after the last item, stays on it and circles).
        cur = self.world.navigator.current_seq(self.index)
        if cur >= 0:
            self.current = cur
        self.send_mission_current()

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
        self._send_msg(self.mav.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                 base, self.mode, status, 3))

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
            int(round(float(vel[1]) * 100.0)), int(round(float(vel[0]) * 100.0)), 0, hdg))

    def send_attitude(self) -> None:
        """ATTITUDE: bank, heading and body rates from the lateral state (pitch 0)."""
        w, i = self.world, self.index
        psi = float(w.fleet.heading[i])
        lat_state = w.fleet.lat[i]
        self._send_msg(self.mav.attitude_encode(self.t_boot_ms, float(lat_state[3]), 0.0, psi,
                                                float(lat_state[1]), 0.0, float(lat_state[2])))

    def send_sys_status(self, *, drop_rate_pct: float = 0.0) -> None:
        self._send_msg(self.mav.sys_status_encode(0, 0, 0, 100, 12600, -1, 100,
                                                  int(min(10000, drop_rate_pct * 100)), 0, 0, 0, 0, 0))

    def send_mission_current(self) -> None:
        """MISSION_CURRENT with MAVLink 2's total (home excluded: on the last item seq == total),
        mission state and mode."""
        n = self.missions.count(MISSION)
        if n <= 1:
            total, state = 65535, mavlink.MISSION_STATE_NO_MISSION
        else:
            total = n - 1
            if self.current == 0:
                state = mavlink.MISSION_STATE_NOT_STARTED
            elif self.mode == AUTO and self.current == total and self.world.navigator.complete[self.index]:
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
        self._send_msg(self.mav.autopilot_version_encode(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, self.sysid))
