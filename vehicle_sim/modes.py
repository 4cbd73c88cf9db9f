"""The simulated ArduPlane's flight modes: names and custom mode numbers.

Kept apart from :mod:`vehicle_sim.mav.vehicle` (which needs pymavlink) so that the scenario
parser can check a ``mode_change`` fault's mode, and the world can fly one, without the
MAVLink layer.

``AUTO`` flies the mission, ``LOITER`` and ``CIRCLE`` circle where the aircraft is,
``RTL`` flies home and circles it, ``MANUAL`` and ``FBWA`` keep the heading (the aircraft
has no pilot's sticks to follow: a pilot who switches to one of them and lets go of the
sticks gets a wings-level aircraft on its heading).
"""

from __future__ import annotations

__all__ = ["AUTO", "CIRCLE", "FBWA", "HEADING_MODES", "LOITER", "MANUAL", "MODES", "MODE_NAMES", "RTL"]

#: ArduPlane's custom mode numbers (HEARTBEAT ``custom_mode``).
MANUAL, CIRCLE, FBWA, AUTO, RTL, LOITER = 0, 1, 5, 10, 11, 12
#: Mode name -> custom mode number: the modes the simulated vehicle flies.
MODES: dict[str, int] = {"MANUAL": MANUAL, "CIRCLE": CIRCLE, "FBWA": FBWA, "AUTO": AUTO, "RTL": RTL,
                         "LOITER": LOITER}
#: Custom mode number -> name.
MODE_NAMES: dict[int, str] = {v: k for k, v in MODES.items()}
#: Modes flown by holding the heading.
HEADING_MODES = frozenset({MANUAL, FBWA})
