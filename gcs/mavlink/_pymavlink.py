"""The one place the ground station imports pymavlink from.

``MAVLINK20=1`` must be in the environment before :mod:`pymavlink.mavutil` is first
imported, or pymavlink encodes MAVLink 1 (no ``mission_type``; MAVLink 2 extension
arguments raise ``TypeError``). Every other ``gcs`` module imports ``mavutil`` and the
dialect through this module, so the order is guaranteed.

The GCS encodes and decodes with explicit ``pymavlink.dialects.v20.ardupilotmega``
objects (:func:`new_mav`), one per link, and never relies on mavutil's process-global
dialect or its automatic v1/v2 switch (a stored ``conn.mav`` can go stale after it).
``ardupilotmega`` is a superset of ``common``, so ArduPilot's and PX4's messages decode.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

__all__ = ["DIALECT", "mavlink", "mavutil", "new_mav", "new_parser"]

DIALECT = "ardupilotmega"

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    # Someone imported mavutil before us without MAVLINK20: switch its global dialect to
    # MAVLink 2 now (the environment variable is set), so helper functions agree with us.
    mavutil.set_dialect(DIALECT)


def new_mav(source_system: int, source_component: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder with our ids (the ``file`` is unused: we pack, then send)."""
    mav = mavlink.MAVLink(None, srcSystem=int(source_system), srcComponent=int(source_component))
    mav.robust_parsing = True
    return mav


def new_parser() -> mavlink.MAVLink:
    """A MAVLink 2 decoder (accepts MAVLink 1 frames too) that yields BAD_DATA, never raises."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    return mav
