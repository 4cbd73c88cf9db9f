"""The ``polar-scan`` record: one radar scan as the trackers consumed it, one JSON line.

A live run records every accepted scan in ``feed.jsonl``; for ASTERIX plots the line is::

    {"type": "polar-scan", "v": 1, "sensor": "asterix:0/1", "seq": 17, "t": 17.0,
     "tod": 43217.0, "radar_xy": [-6000.026, -8000.034],
     "sigma_range_m": 10.0, "sigma_azimuth_rad": 0.0026179938779914945,
     "plots": [[11715.417, 0.6947], [13312.443, 0.7322]]}

``radar_xy`` is the radar in the mission's ENU frame (m); each plot is ``[ground range (m),
azimuth (rad, clockwise from the mission frame's north)]`` about it, after the slant-range
correction and the change of frame (``docs/asterix.md``). Numbers are written with full
precision (``repr``), so a replay (``swarm-gcs track``, ``swarm-gcs run --feed-replay``)
hands the trackers bit for bit the scans of the live run. ``tod`` (the radar's time of day
of the scan, s) is informative.
"""

from __future__ import annotations

import json

import numpy as np

from feedwire import MAX_DETECTIONS, FeedRejected, decode_header
from feedwire.wire import is_finite_number

from ..brain.records import PolarPlots, ScanInput

__all__ = ["decode_polar_record", "encode_polar_record"]


def encode_polar_record(scan: ScanInput, *, sensor: str, tod: float | None = None) -> bytes:
    """The ``polar-scan`` line (UTF-8, no newline) of a scan that carries polar plots."""
    p = scan.polar
    if p is None:
        raise ValueError("the scan has no polar plots")
    obj = {"type": "polar-scan", "v": 1, "sensor": sensor, "seq": int(scan.seq), "t": float(scan.t)}
    if tod is not None:
        obj["tod"] = float(tod)
    obj.update({"radar_xy": [float(v) for v in p.sensor_xy], "sigma_range_m": p.sigma_range_m,
                "sigma_azimuth_rad": p.sigma_azimuth_rad,
                "plots": [[float(r), float(a)] for r, a in zip(p.range_m, p.azimuth_rad)]})
    return json.dumps(obj, separators=(",", ":")).encode("utf-8")


def decode_polar_record(data: bytes | str) -> tuple[str, ScanInput]:
    """Validate one ``polar-scan`` object; returns ``(sensor, scan)``.

    Raises
    ------
    FeedRejected
        With reasons of the feed v1 kind (``json``, ``version``, ``field-...``).
    """
    obj, sensor, seq, t = decode_header(data, kind="polar-scan")
    xy = obj.get("radar_xy")
    if not (isinstance(xy, list) and len(xy) == 2 and all(is_finite_number(v) for v in xy)):
        raise FeedRejected("field-radar_xy", "radar_xy must be [x, y] with finite numbers")
    sr, sa = obj.get("sigma_range_m"), obj.get("sigma_azimuth_rad")
    if not (is_finite_number(sr) and sr > 0 and is_finite_number(sa) and sa > 0):
        raise FeedRejected("field-sigma", "sigma_range_m and sigma_azimuth_rad must be finite and > 0")
    plots = obj.get("plots")
    if not isinstance(plots, list):
        raise FeedRejected("field-plots", "plots must be an array")
    if len(plots) > MAX_DETECTIONS:
        raise FeedRejected("too-many-detections", f"{len(plots)} > {MAX_DETECTIONS}")
    for p in plots:
        if not (isinstance(p, list) and len(p) == 2 and is_finite_number(p[0]) and is_finite_number(p[1]) and p[0] >= 0):
            raise FeedRejected("plot", f"each plot must be [range_m >= 0, azimuth_rad], got {str(p)[:40]}")
    arr = np.array(plots, dtype=float).reshape(-1, 2)
    polar = PolarPlots(np.array(xy, dtype=float), arr[:, 0], arr[:, 1], float(sr), float(sa))
    return sensor, ScanInput(float(t), int(seq), polar.cartesian(), polar=polar)
