"""The ground station's MAVLink layer.

Import pymavlink's ``mavutil`` through :mod:`gcs.mavlink._pymavlink` (it sets
``MAVLINK20=1`` first). Start with :class:`MavlinkHub`; see ``docs/mavlink.md``.
"""

from ._pymavlink import mavlink, mavutil  # noqa: F401  (first: sets MAVLINK20)
from .events import DuplicateSysid, ItemReached, LinkLost, LinkRestored, Mavlink1Peer, StatusText, VehicleDiscovered
from .hub import MavlinkHub
from .links import LinkStats
from .param_client import ParamFetch, ParamSetResult, ParamTimeouts
from .param_values import ParamValue, ParamValueError
from .results import CommandResult, CommandTimeouts, MissionTimeouts, MissionTransferError, TransferResult
from .signing import SigningConfig, SigningKeyError, SigningStateError, load_key
from .telemetry_request import TelemetryRequestResult
from .tlog import tlog_name
from .vehicles import VehicleSnapshot
from .wire import WireItem, items_match, to_wire

__all__ = ["CommandResult", "CommandTimeouts", "DuplicateSysid", "ItemReached", "LinkLost", "LinkRestored",
           "LinkStats", "Mavlink1Peer", "MavlinkHub", "MissionTimeouts", "MissionTransferError", "ParamFetch",
           "ParamSetResult", "ParamTimeouts", "ParamValue", "ParamValueError", "SigningConfig", "SigningKeyError",
           "SigningStateError", "StatusText", "TelemetryRequestResult", "TransferResult", "VehicleDiscovered",
           "VehicleSnapshot", "WireItem", "items_match", "load_key", "tlog_name", "to_wire"]
