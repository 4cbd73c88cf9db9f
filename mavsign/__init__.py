"""MAVLink 2 message signing shared by the ground station and the simulator.

Its own package because both ``gcs`` and ``vehicle_sim`` need the same rules (key file,
timestamps that never go back across restarts, per-stream replay protection) and neither
may import the other (docs/architecture.md). See
:mod:`mavsign.signing`.
"""

from .signing import (CRASH_MARGIN_TICKS, KEY_LEN, LinkSigner, SigningKeyError, SigningState, SigningStateError,
                      load_key, signing_timestamp)

__all__ = ["CRASH_MARGIN_TICKS", "KEY_LEN", "LinkSigner", "SigningKeyError", "SigningState", "SigningStateError",
           "load_key", "signing_timestamp"]
