"""MAVLink 2 message signing of the simulated vehicles.

The same implementation as the ground station's (:mod:`mavsign.signing`). In the simulator a
*channel* is one vehicle: it signs as ``(link_id 0, its sysid, component 1)`` and keeps the
table of the streams (GCSs) it accepted.
"""

from __future__ import annotations

from mavsign.signing import (CRASH_MARGIN_TICKS, KEY_LEN, LinkSigner, SigningKeyError, SigningState,
                             SigningStateError, load_key, signing_timestamp)

__all__ = ["CRASH_MARGIN_TICKS", "KEY_LEN", "LinkSigner", "SigningKeyError", "SigningState", "SigningStateError",
           "load_key", "signing_timestamp"]
