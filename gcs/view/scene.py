"""What a live frame and a replayed one share: the ``static`` message and the rows of
tracks, vehicles and truth, each in the shape :mod:`gcs.view.protocol` gives."""

from __future__ import annotations

import math

import numpy as np

from planner.fence import obstacle_blocks

__all__ = ["agent_track_rows", "mission_current", "static_message", "target_track_rows", "truth_rows",
           "vehicle_colours"]


def vehicle_colours(n: int) -> list[str]:
    """The report figures' colour of each of ``n`` vehicles, as ``#rrggbb``."""
    from matplotlib.colors import to_hex

    from ..report import vehicle_colour

    return [to_hex(vehicle_colour(i)) for i in range(n)]


def static_message(scenario, grid, *, mode: str, name: str = "", commands: bool = False,
                   replay: dict | None = None) -> dict:
    """The protocol's ``static`` message for ``scenario`` planned on ``grid``.

    ``name`` is what the page's title says (the scenario file's stem). Obstacles are the blocked cells merged into rectangles (:func:`planner.fence.obstacle_blocks`:
    disjoint, their union exactly the blocked cells), as ENU ``[x0, y0, x1, y1]`` metres.
    """
    xmin, ymin, xmax, ymax = scenario.mission.area.bounds_m
    geom = grid.geometry
    rects = []
    for b in obstacle_blocks(grid):
        c = geom.block_corners(b.row0, b.col0, b.row1, b.col1)
        rects.append([round(float(c[0, 0]), 2), round(float(c[0, 1]), 2),
                      round(float(c[2, 0]), 2), round(float(c[2, 1]), 2)])
    n = len(scenario.mission.agents)
    return {"type": "static", "mode": mode, "name": name,
            "area": {"xmin": float(xmin), "ymin": float(ymin), "xmax": float(xmax), "ymax": float(ymax)},
            "cell_m": float(geom.cell_m), "obstacles": rects,
            "vehicles": [{"sysid": i + 1, "colour": c} for i, c in enumerate(vehicle_colours(n))],
            "targets": [{"id": j} for j in range(len(scenario.mission.targets))],
            "commands": bool(commands), "replay": replay}


def _track_rows(estimates) -> list[dict]:
    """Rows of ``tracker.TrackEstimate``: rounded in arrays, not value by value (a frame
    has a hundred of them, five times a second)."""
    if not estimates:
        return []
    mean = np.round(np.array([e.mean for e in estimates], dtype=float), 2).tolist()
    cov = np.array([e.cov for e in estimates], dtype=float)
    pos = np.round(np.stack([cov[:, 0, 0], cov[:, 0, 2], cov[:, 2, 2]], axis=1), 2).tolist()
    r = np.round(np.array([e.existence for e in estimates], dtype=float), 3).tolist()
    return [{"label": [int(e.label[0]), int(e.label[1])], "x": m[0], "y": m[2], "vx": m[1], "vy": m[3], "r": rk,
             "cov": c} for e, m, c, rk in zip(estimates, mean, pos, r)]


def target_track_rows(estimates, ids_by_label: dict | None = None) -> list[dict]:
    """Target tracks (``tracker.TrackEstimate``) with their mission target id (or None)."""
    ids = ids_by_label or {}
    rows = _track_rows(estimates)
    for row, e in zip(rows, estimates):
        row["id"] = ids.get(tuple(e.label))
    return rows


def agent_track_rows(estimates) -> list[dict]:
    """Agent tracks (``tracker.TrackEstimate``)."""
    return _track_rows(estimates)


def _finite(v) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def truth_rows(line: dict | None) -> dict | None:
    """A simulator truth line (``truth.jsonl``) as the frame's ``truth``; an agent without
    ``sysid`` is agent ``id`` (sysid ``id + 1``), values that are not numbers are None."""
    if not line:
        return None
    agents = []
    for i, a in enumerate(line.get("agents") or ()):
        sysid = a.get("sysid")
        if not isinstance(sysid, int):
            aid = a.get("id")
            sysid = (aid if isinstance(aid, int) else i) + 1
        agents.append({"sysid": sysid, "x": _finite(a.get("x")), "y": _finite(a.get("y")),
                       "alive": bool(a.get("alive", True))})
    targets = [{"id": g.get("id") if isinstance(g.get("id"), int) else j, "x": _finite(g.get("x")),
                "y": _finite(g.get("y")), "alive": bool(g.get("alive", True))}
               for j, g in enumerate(line.get("targets") or ())]
    return {"t": _finite(line.get("t")), "agents": agents, "targets": targets}


def mission_current(seq: int | None, items: int | None, n_waypoints: int) -> int | None:
    """The waypoint a vehicle flies to, from its ``MISSION_CURRENT.seq``.

    A mission of ``items`` items holds the ``n_waypoints`` waypoints last (home and the
    takeoff, when there, come first: :func:`gcs.missions.build_mission`), so waypoint ``i``
    is item ``i + items - n_waypoints``; 0 or less is home or the takeoff.
    """
    if seq is None or items is None or n_waypoints < 2:
        return None
    return int(seq) - (int(items) - int(n_waypoints))


def heading_or_none(value) -> float | None:
    return None if value is None or not math.isfinite(float(value)) else round(float(value), 1)
