"""Per-vehicle state kept by the hub, and the frozen snapshot handed to the application."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ._pymavlink import mavlink, mavutil

__all__ = ["NON_VEHICLE_TYPES", "VehicleSnapshot", "VehicleRecord", "is_autopilot_heartbeat", "mode_name"]

#: HEARTBEAT types that are never a vehicle's autopilot (other GCSs, payloads, routers).
NON_VEHICLE_TYPES = frozenset({
    mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_TYPE_ADSB, mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
    mavlink.MAV_TYPE_CAMERA, mavlink.MAV_TYPE_ANTENNA_TRACKER, mavlink.MAV_TYPE_FLARM, mavlink.MAV_TYPE_SERVO,
    mavlink.MAV_TYPE_ODID, mavlink.MAV_TYPE_BATTERY, mavlink.MAV_TYPE_CHARGING_STATION, mavlink.MAV_TYPE_LOG,
    mavlink.MAV_TYPE_OSD, mavlink.MAV_TYPE_IMU, mavlink.MAV_TYPE_GPS, mavlink.MAV_TYPE_WINCH,
    mavlink.MAV_TYPE_GENERIC,
})


def is_autopilot_heartbeat(msg) -> bool:
    """A vehicle's flight controller (not a GCS, gimbal, camera or companion computer)."""
    return msg.type not in NON_VEHICLE_TYPES and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID


def mode_name(msg) -> str:
    """The autopilot's name of the mode in a HEARTBEAT (ArduPlane ``AUTO``, PX4 ``MISSION``...)."""
    try:
        return mavutil.mode_string_v10(msg)
    except Exception:  # noqa: BLE001 - an odd heartbeat must not stop the link
        return f"Mode({int(msg.custom_mode)})"


@dataclass(frozen=True)
class VehicleSnapshot:
    """One vehicle as the hub last saw it.

    Parameters
    ----------
    sysid : int
    link : str
        URL of the link it is heard on.
    lat, lon : float or None
        Degrees (``GLOBAL_POSITION_INT``); None before the first position.
    alt_rel_m : float or None
        Metres above home.
    heading_deg : float or None
        Clockwise from north.
    mode : str
        Autopilot mode name from the last HEARTBEAT.
    armed : bool
    mission_seq : int or None
        ``MISSION_CURRENT.seq``.
    last_heard : float
        ``time.monotonic()`` of the last message from it.
    link_ok : bool
        False after ``link_timeout_s`` without HEARTBEAT.
    mavlink_version : int
        1 or 2, from the last HEARTBEAT's frame.
    compid, autopilot, mav_type : int
    peer : str or None
        ``HOST:PORT`` it was last heard from (server links).
    mission_total : int or None
        ``MISSION_CURRENT.total`` (MAVLink 2), items excluding home.
    last_heartbeat : float
    x_m, y_m : float or None
        Position in the mission's local ENU frame (pymap3d), when the hub was given an
        ``origin``.
    system_status : int
        HEARTBEAT ``system_status`` (``MAV_STATE``: 3 standby, 4 active, ...).
    gps_fix : int or None
        ``GPS_RAW_INT.fix_type`` (``GPS_FIX_TYPE``: 3 is a 3D fix); None before one.
    satellites : int or None
        ``GPS_RAW_INT.satellites_visible``.
    sensors_present, sensors_enabled, sensors_health : int or None
        ``SYS_STATUS`` bitmasks (``MAV_SYS_STATUS_SENSOR``); None before one.
    battery_remaining : int or None
        Percent (``SYS_STATUS``, or ``BATTERY_STATUS`` of battery 0); None when unknown.
    voltage_v : float or None
        Battery voltage (``SYS_STATUS.voltage_battery``).
    last_text : str
        The last ``STATUSTEXT`` (``""`` before one), and ``last_text_severity``.
    groundspeed_mps, climb_mps : float or None
        ``VFR_HUD``.
    """

    sysid: int
    link: str
    lat: float | None
    lon: float | None
    alt_rel_m: float | None
    heading_deg: float | None
    mode: str
    armed: bool
    mission_seq: int | None
    last_heard: float
    link_ok: bool
    mavlink_version: int
    compid: int = 1
    autopilot: int = 0
    mav_type: int = 0
    peer: str | None = None
    mission_total: int | None = None
    last_heartbeat: float = 0.0
    x_m: float | None = None
    y_m: float | None = None
    system_status: int = 0
    gps_fix: int | None = None
    satellites: int | None = None
    sensors_present: int | None = None
    sensors_enabled: int | None = None
    sensors_health: int | None = None
    battery_remaining: int | None = None
    voltage_v: float | None = None
    last_text: str = ""
    last_text_severity: int = 6
    groundspeed_mps: float | None = None
    climb_mps: float | None = None

    def sensor_ok(self, bit: int) -> bool | None:
        """Whether ``SYS_STATUS`` reports sensor ``bit`` healthy (None: not reported present)."""
        if self.sensors_present is None or not self.sensors_present & bit:
            return None
        return bool(self.sensors_health & bit)


#: The messages :meth:`VehicleRecord.update` folds in (the hub hands it these only).
STATE_MESSAGES = frozenset({"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "MISSION_CURRENT", "GPS_RAW_INT",
                            "SYS_STATUS", "BATTERY_STATUS", "VFR_HUD", "STATUSTEXT"})


@dataclass
class VehicleRecord:
    """Mutable record owned by the hub's I/O thread (read under the hub's lock)."""

    sysid: int
    compid: int
    link: object
    peer: tuple[str, int] | None
    first_heard: float
    last_heard: float
    last_heartbeat: float
    autopilot: int = 0
    mav_type: int = 0
    mode: str = ""
    armed: bool = False
    lat: float | None = None
    lon: float | None = None
    alt_rel_m: float | None = None
    heading_deg: float | None = None
    mission_seq: int | None = None
    mission_total: int | None = None
    link_ok: bool = True
    mavlink_version: int = 2
    v1_reported: bool = False
    #: endpoint name -> monotonic time of the last autopilot heartbeat from it
    endpoints: dict[str, float] = field(default_factory=dict)
    duplicate_reported: bool = False
    #: name -> ParamValue, the last value heard of each parameter
    params: dict = field(default_factory=dict)
    #: message type -> monotonic time it was last heard from the autopilot
    rx_last: dict = field(default_factory=dict)
    system_status: int = 0
    gps_fix: int | None = None
    satellites: int | None = None
    sensors_present: int | None = None
    sensors_enabled: int | None = None
    sensors_health: int | None = None
    battery_remaining: int | None = None
    voltage_v: float | None = None
    last_text: str = ""
    last_text_severity: int = 6
    groundspeed_mps: float | None = None
    climb_mps: float | None = None

    def update(self, msg) -> None:
        """Fold one telemetry message into the state."""
        t = msg.get_type()
        if t == "HEARTBEAT":
            self.autopilot = int(msg.autopilot)
            self.mav_type = int(msg.type)
            self.mode = mode_name(msg)
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.system_status = int(msg.system_status)
        elif t == "GLOBAL_POSITION_INT":
            self.lat = msg.lat * 1e-7
            self.lon = msg.lon * 1e-7
            self.alt_rel_m = msg.relative_alt * 1e-3
            if msg.hdg != 65535:
                self.heading_deg = msg.hdg * 0.01
        elif t == "ATTITUDE" and self.heading_deg is None:
            self.heading_deg = math.degrees(msg.yaw) % 360.0
        elif t == "MISSION_CURRENT":
            self.mission_seq = int(msg.seq)
            total = int(getattr(msg, "total", 0) or 0)
            self.mission_total = None if total in (0, 65535) else total
        elif t == "GPS_RAW_INT":
            self.gps_fix = int(msg.fix_type)
            self.satellites = None if msg.satellites_visible == 255 else int(msg.satellites_visible)
        elif t == "SYS_STATUS":
            self.sensors_present = int(msg.onboard_control_sensors_present)
            self.sensors_enabled = int(msg.onboard_control_sensors_enabled)
            self.sensors_health = int(msg.onboard_control_sensors_health)
            if msg.battery_remaining >= 0:
                self.battery_remaining = int(msg.battery_remaining)
            if msg.voltage_battery != 65535:
                self.voltage_v = msg.voltage_battery * 1e-3
        elif t == "BATTERY_STATUS" and int(msg.id) == 0 and msg.battery_remaining >= 0:
            self.battery_remaining = int(msg.battery_remaining)
        elif t == "VFR_HUD":
            self.groundspeed_mps = float(msg.groundspeed)
            self.climb_mps = float(msg.climb)
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            self.last_text = text.rstrip("\0")
            self.last_text_severity = int(msg.severity)

    def snapshot(self) -> VehicleSnapshot:
        return VehicleSnapshot(
            sysid=self.sysid, link=self.link.url, lat=self.lat, lon=self.lon, alt_rel_m=self.alt_rel_m,
            heading_deg=self.heading_deg, mode=self.mode, armed=self.armed, mission_seq=self.mission_seq,
            last_heard=self.last_heard, link_ok=self.link_ok, mavlink_version=self.mavlink_version,
            compid=self.compid, autopilot=self.autopilot, mav_type=self.mav_type,
            peer=None if self.peer is None else f"{self.peer[0]}:{self.peer[1]}", mission_total=self.mission_total,
            last_heartbeat=self.last_heartbeat, system_status=self.system_status, gps_fix=self.gps_fix,
            satellites=self.satellites, sensors_present=self.sensors_present, sensors_enabled=self.sensors_enabled,
            sensors_health=self.sensors_health, battery_remaining=self.battery_remaining, voltage_v=self.voltage_v,
            last_text=self.last_text, last_text_severity=self.last_text_severity,
            groundspeed_mps=self.groundspeed_mps, climb_mps=self.climb_mps)
