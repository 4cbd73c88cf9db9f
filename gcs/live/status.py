"""The live run's status line and the process's health figures.

The status line, once per second::

    t=  42.0s x 5.0 v1:AUTO->T0 812m v2:AUTO->T3 40m* v3:--  | tracks A2 T4 | scans 42 (bad 0) | uploads 6 (+1)

``t`` is feed time and ``x`` the feed's rate (feed s per wall s). Per vehicle:
``v<sysid>:<mode>->T<target id>`` and its distance to that target's estimate, ``*`` when
it has reached its target, ``LOST`` when its link is lost, ``OFF`` when it left its
mission by itself (released), ``v<sysid>:--`` when it was never heard (``T-``: no
target). ``tracks A<n> T<m>``: agent and target tracks;
``scans`` accepted (refused), and for an ASTERIX feed ``dg`` datagrams, ``plots``,
``nm`` north markers; ``uploads`` finished (in flight). Vehicles are numbered by MAVLink
sysid and targets by their id everywhere a person reads them (``docs/run.md``).
"""

from __future__ import annotations

import resource
import threading

import numpy as np

__all__ = ["STATUS_LEGEND", "process_health", "status_line"]

STATUS_LEGEND = ("status line: t feed time, x feed seconds per wall second; v<sysid>:<mode>->T<target id> "
                 "<distance>, * reached, LOST link lost, OFF left its mission (released), -- never heard; "
                 "tracks A agents T targets; "
                 "scans accepted (bad refused); uploads done (+ in flight)")


def status_line(brain, vehicles: dict, feed_status: dict, *, rate: float, n: int, uploads: int,
                in_flight: int, notes: dict | None = None) -> str:
    """One status line.

    Parameters
    ----------
    brain : gcs.brain.Brain
    vehicles : dict of int to gcs.mavlink.VehicleSnapshot
        The hub's vehicles by sysid.
    feed_status : dict
        The feed adapter's :meth:`~gcs.feeds.FeedAdapter.status`.
    rate : float
        Feed seconds per wall second.
    n : int
        Vehicles in the scenario (sysids 1..n).
    uploads, in_flight : int
        Uploads finished and in flight.
    notes : dict of int to str, optional
        A word on a vehicle by sysid, shown in brackets after it (a vehicle on the ground:
        its state and why, e.g. ``[WAITING no GPS fix]``).
    """
    parts = [f"t={brain.t if brain.t is not None else 0.0:7.1f}s x{rate:4.1f}"]
    ids, txy, _ = brain.live_targets() if brain.targets is not None else ((), np.zeros((0, 2)), None)
    where = dict(zip(ids, txy))
    frame = brain.scenario.mission.area.origin
    for sysid in range(1, n + 1):
        v = vehicles.get(sysid)
        if v is None:
            parts.append(f"v{sysid}:--")
            continue
        tid = brain.assignment.get(sysid - 1)
        dist = ""
        if tid in where and v.lat is not None:
            xy = frame.latlon_to_xy(np.array([v.lat, v.lon]))
            dist = f" {np.hypot(*(xy - where[tid])):.0f}m"
        mark = "*" if (sysid - 1) in brain.captured else ""
        link = "" if v.link_ok else " LOST"
        if (sysid - 1) in getattr(brain, "released", ()):
            link += " OFF"       # left its mission by itself: released (gcs.live.control)
        note = (notes or {}).get(sysid)
        note = f" [{note}]" if note else ""
        parts.append(f"v{sysid}:{v.mode or '?'}->T{tid if tid is not None else '-'}{dist}{mark}{link}{note}")
    parts.append(f"| tracks A{len(brain.agent_estimates)} T{len(brain.target_estimates)}")
    bad = sum(feed_status.get("scans_rejected", {}).values())
    scans = f"| scans {feed_status.get('scans_accepted', 0)} (bad {bad})"
    ast = feed_status.get("asterix")
    if ast is not None:
        scans += f" dg {ast['datagrams']} plots {ast['plots']} nm {ast['north_markers']}"
    parts.append(scans)
    parts.append(f"| uploads {uploads} (+{in_flight})")
    return " ".join(parts)


def process_health() -> dict:
    """This process's memory (MB: resident now, peak) and thread count."""
    rss = None
    try:
        with open("/proc/self/statm") as f:
            rss = int(f.read().split()[1]) * resource.getpagesize() / 2**20
    except (OSError, ValueError, IndexError):
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux
    return {"rss_mb": None if rss is None else round(rss, 2), "peak_rss_mb": round(peak, 2),
            "threads": threading.active_count()}
