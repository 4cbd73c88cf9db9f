"""The simulator's MAVLink side: links, the mission server and the vehicle endpoint.

``MAVLINK20=1`` is set here, before anything of pymavlink is imported through this
package, so a later ``pymavlink.mavutil`` import in the same process (tests, tools)
also speaks MAVLink 2. The simulator itself encodes and decodes with explicit
``pymavlink.dialects.v20.ardupilotmega.MAVLink`` objects, one per vehicle and link, and
keeps no process-global state of its own.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
