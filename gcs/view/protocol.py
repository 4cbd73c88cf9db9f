"""The operator view's messages: what the server pushes and what the page may send.

Every message is one JSON object on the websocket ``/ws``; ``type`` names it. The live
run, the demo and the replay of a run folder all speak exactly this, so the page does
not know which one it is watching except by ``static.mode``.

Server to page
--------------
``static`` (on connect, and again when it changes)::

    {"type": "static", "mode": "live" | "replay", "name": "paper-horizontal",
     "area": {"xmin": 0, "ymin": 0, "xmax": 3000, "ymax": 2000},      # ENU m
     "cell_m": 50.0,
     "obstacles": [[x0, y0, x1, y1], ...],   # blocked cells merged into ENU rectangles (m)
     "vehicles": [{"sysid": 1, "colour": "#1f77b4"}, ...],   # the report figures' colours
     "targets": [{"id": 0}, ...],            # the mission's targets
     "commands": true,                       # this page's token is valid: commands allowed
     "replay": null | {"t0": 0.0, "t1": 95.0}}   # feed-time span of a replay

``frame`` (at :data:`FRAME_HZ` or faster)::

    {"type": "frame", "seq": 17, "t": 33.0, "wall": 1798033215.1, "rate": 10.0,
     "vehicles": [{"sysid": 1, "x": 812.0, "y": 401.5, "alt": 120.0, "heading_deg": 88.0,
                   "mode": "AUTO", "armed": true, "speed": 25.1, "battery": 87, "voltage": 12.3,
                   "link": "ok" | "stale" | "lost", "age_s": 0.2, "gps_fix": 3,
                   "text": "last STATUSTEXT", "state": "flying", "why": "",
                   "target": 0,
                   "trail": [[x, y], ...],                 # oldest first, about 1 s apart
                   "mission": null | {"waypoints": [[x, y], ...], "current": 2,
                                      "loiter_radius_m": 80.0, "plan": 4, "target": 0}}],
     "targets": [{"label": [4, 0], "id": 0, "x": ..., "y": ..., "vx": ..., "vy": ...,
                  "r": 0.97, "cov": [pxx, pxy, pyy]}],      # target tracks (m, m^2)
     "agent_tracks": [{"label": [0, 3], "x": ..., "y": ..., "vx": ..., "vy": ..., "r": ...,
                       "cov": [pxx, pxy, pyy]}],
     "detections": [[x, y], ...], "scan_t": 33.0,           # the last scan (clutter too)
     "replans": [{"t": 30.0, "plan": 4, "reasons": ["..."], "compute_ms": 12.0,
                  "assignments": [[agent, target], ...]}],  # newest last, at most 10
     "commands": [{"id": "c1", "action": "hold", "sysids": [2], "state": "pending" | "done",
                   "results": {"2": "ok"}, "wall": ...}],   # newest last, at most 10
     "truth": null | {"t": 33.0, "agents": [{"sysid": 1, "x": ..., "y": ..., "alive": true}],
                      "targets": [{"id": 0, "x": ..., "y": ..., "alive": true}]},
     "counts": {"vehicles": 4, "targets": 5, "agent_tracks": 4, "detections": 31},
     "replay": null | {"t": 33.0, "playing": true, "speed": 1.0}}

Trails and waypoints are in whole metres (integers: a frame carries thousands of them,
and integers serialise at half the cost of floats). ``t`` is feed time (s, the mission clock), ``null`` before the first scan; ``rate`` is feed
seconds per wall second (the speedup), ``null`` when unknown. ``x``/``y`` are the
mission's ENU metres; ``heading_deg`` is clockwise from north. ``state`` is one of
:data:`VEHICLE_STATES` and ``why`` says why when it is not ``flying``. ``current`` is the
index in ``waypoints`` of the waypoint being flown to (0 or less: home or the takeoff;
``len(waypoints) - 1``: the loiter at the target). Unknown values are ``null``.

``ack`` (to the page that sent a command, once it is refused or every vehicle answered)::

    {"type": "ack", "id": "c1", "action": "hold", "sysids": [2], "ok": true,
     "results": {"2": "ok"}, "error": ""}

Page to server
--------------
``hello`` (first, after every connect): ``{"type": "hello", "token": "..."}``, the token
from the page's URL fragment (``#token=...``: a fragment never travels in an HTTP request,
so no request log can hold it). The server answers with ``static`` (``commands`` true
when the token is the run's) and then frames.

``command``: ``{"type": "command", "id": "c1", "action": "hold" | "resume" | "rtl",
"sysids": [2] | "all", "token": "..."}``. ``hold`` loiters where the vehicle is,
``resume`` puts it back in its mission (AUTO), ``rtl`` returns it to launch.
``{"type": "command", "id": "c2", "action": "obstacle", "rect": [x0, y0, x1, y1],
"token": "..."}`` reports a no-fly rectangle (ENU m) that appeared: the brain blocks its
cells and replans the agents whose paths cross it; the ``ack``'s ``results`` say
``cells`` (newly blocked), ``touched`` and ``inside`` (sysids), and every page gets a new
``static`` with the obstacles. Refused (an ``ack`` with ``ok`` false and the reason, and
counted) without the run's token, in a replay, for an unknown action, vehicle or a bad
rectangle.

``replay`` (replay only): ``{"type": "replay", "op": "play" | "pause" | "seek" | "speed",
"t": 40.0, "speed": 4.0}``.
"""

from __future__ import annotations

__all__ = ["ACTIONS", "FRAME_HZ", "LINK_LOST_S", "LINK_STALE_S", "VEHICLE_STATES", "link_health"]

#: Frames per second pushed to each page (the issue asks for 5 or more; a loop that
#: wakes every 50 ms lands a little late on each, so aim above).
FRAME_HZ = 6.0
#: Seconds without a HEARTBEAT after which a vehicle's link shows as stale, and as lost
#: (MAVProxy turns a vehicle red after 4 s).
LINK_STALE_S = 2.0
LINK_LOST_S = 4.0
#: Operator commands, and the autopilot mode each one asks for.
ACTIONS = {"hold": "LOITER", "resume": "AUTO", "rtl": "RTL"}
#: What a vehicle is doing, as far as the ground station knows.
VEHICLE_STATES = ("flying", "on-ground", "released", "held", "returning", "offline", "waiting")


def link_health(age_s: float | None, link_ok: bool = True) -> str:
    """``"ok"``, ``"stale"`` or ``"lost"`` for a vehicle last heard ``age_s`` ago."""
    if age_s is None or not link_ok or age_s >= LINK_LOST_S:
        return "lost"
    return "stale" if age_s >= LINK_STALE_S else "ok"
