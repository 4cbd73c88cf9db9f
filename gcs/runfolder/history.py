"""A run's history read back from its folder (both processes of a resumed run)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from feedwire import FeedRejected

from ..feeds import decode_polar_record, decode_scan
from .jsonl import read_jsonl

__all__ = ["read_history"]


def read_history(out: Path, frame) -> tuple[list, list]:
    """The scans and track lines recorded in run folder ``out``.

    Parameters
    ----------
    out : Path
    frame : planner.geodesy.LocalFrame
        The mission frame (for ``wgs84`` scans).

    Returns
    -------
    scans : list of (float, ndarray of shape (K, 2), ndarray of shape (K,) of bool)
        ``feed.jsonl``'s scans; every detection marked as possible clutter.
    estimates : list of dict
        ``tracks.jsonl``'s lines.
    """
    out = Path(out)
    scans = []
    feed = out / "feed.jsonl"
    for raw in feed.read_bytes().splitlines() if feed.exists() else []:
        try:
            sc = decode_polar_record(raw)[1] if b'"polar-scan"' in raw else decode_scan(raw, frame=frame).scan
        except FeedRejected:
            continue
        scans.append((sc.t, sc.detections, np.ones(len(sc.detections), dtype=bool)))
    tracks = out / "tracks.jsonl"
    return scans, read_jsonl(tracks) if tracks.exists() else []
