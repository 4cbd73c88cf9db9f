"""The track line: both trackers' estimates after one scan, one JSON object.

``tracks.jsonl`` of a run folder and the output of ``swarm-gcs track`` are these lines::

    {"t": 17.0,
     "agents":  [{"label": [0, 3], "x": 512.3, "y": -88.1, "vx": 24.9, "vy": 0.4, "r": 0.999}],
     "targets": [{"label": [4, 0], "x": 1204.9, "y": 330.0, "vx": 1.2, "vy": 0.0, "r": 0.97}]}

``label`` is the GLMB label (birth scan, index), ``x, y`` ENU m, ``vx, vy`` m/s, ``r`` the
track's existence probability.
"""

from __future__ import annotations

__all__ = ["track_line"]


def track_line(t: float, agents, targets) -> dict:
    """The track line of one scan.

    Parameters
    ----------
    t : float
        Scan time (s).
    agents, targets : sequence of tracker.Estimate
        Each with ``label``, ``mean`` (``[x, vx, y, vy]``) and ``existence``.
    """
    def row(e):
        return {"label": list(e.label), "x": round(float(e.mean[0]), 3), "y": round(float(e.mean[2]), 3),
                "vx": round(float(e.mean[1]), 3), "vy": round(float(e.mean[3]), 3),
                "r": round(float(e.existence), 4)}
    return {"t": round(float(t), 6), "agents": [row(e) for e in agents], "targets": [row(e) for e in targets]}
