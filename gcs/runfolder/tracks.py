"""The track line: both trackers' estimates after one scan, one JSON object.

``tracks.jsonl`` of a run folder and the output of ``swarm-gcs track`` are these lines::

    {"t": 17.0,
     "agents":  [{"label": [0, 3], "x": 512.3, "y": -88.1, "vx": 24.9, "vy": 0.4, "r": 0.999}],
     "targets": [{"label": [4, 0], "x": 1204.9, "y": 330.0, "vx": 1.2, "vy": 0.0, "r": 0.97}]}

``label`` is the GLMB label (birth scan, index), ``x, y`` ENU m, ``vx, vy`` m/s, ``r`` the
track's existence probability, ``cov`` the position covariance ``[pxx, pxy, pyy]`` (m^2;
runs recorded before it was added lack it), and a target's ``id`` the mission target the
ground station took it for (null when none; absent in older runs).
"""

from __future__ import annotations

__all__ = ["track_line"]


def track_line(t: float, agents, targets, *, target_ids: dict | None = None) -> dict:
    """The track line of one scan.

    Parameters
    ----------
    t : float
        Scan time (s).
    agents, targets : sequence of tracker.Estimate
        Each with ``label``, ``mean`` (``[x, vx, y, vy]``), ``existence`` and, when it has
        one, ``cov`` (4, 4).
    target_ids : dict of label to int, optional
        The mission target id of each target track's label (then every target row has an ``id``).
    """
    def row(e):
        r = {"label": list(e.label), "x": round(float(e.mean[0]), 3), "y": round(float(e.mean[2]), 3),
             "vx": round(float(e.mean[1]), 3), "vy": round(float(e.mean[3]), 3),
             "r": round(float(e.existence), 4)}
        cov = getattr(e, "cov", None)
        if cov is not None:
            r["cov"] = [round(float(cov[0][0]), 2), round(float(cov[0][2]), 2), round(float(cov[2][2]), 2)]
        return r

    rows = [row(e) for e in targets]
    if target_ids is not None:
        for r, e in zip(rows, targets):
            r["id"] = target_ids.get(tuple(e.label))
    return {"t": round(float(t), 6), "agents": [row(e) for e in agents], "targets": rows}
