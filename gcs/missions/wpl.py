"""QGC WPL 110 mission files, the plain-text format of QGroundControl, MAVProxy and
Mission Planner.

One header line ``QGC WPL 110``, then one tab-separated line per item::

    seq  current  frame  command  p1  p2  p3  p4  lat  lon  alt  autocontinue
"""

from __future__ import annotations

from pathlib import Path

from .items import MissionItem

__all__ = ["WPL_HEADER", "format_wpl", "write_wpl"]

WPL_HEADER = "QGC WPL 110"


def _num(v: float) -> str:
    # Eight decimals keep 1 mm in latitude and longitude; repr-free formatting keeps the
    # file stable across Python versions.
    return f"{v:.8f}"


def format_wpl(items: tuple[MissionItem, ...] | list[MissionItem]) -> str:
    """The WPL text of a mission (items in seq order, seq 0 first)."""
    lines = [WPL_HEADER]
    for expected, it in enumerate(items):
        if it.seq != expected:
            raise ValueError(f"items must be numbered 0..n-1 in order; got seq {it.seq} at position {expected}")
        fields = [str(it.seq), str(it.current), str(it.frame), str(it.command),
                  _num(it.param1), _num(it.param2), _num(it.param3), _num(it.param4),
                  _num(it.lat), _num(it.lon), f"{it.alt:.6f}", str(it.autocontinue)]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def write_wpl(path: str | Path, items) -> Path:
    """Write a mission to ``path`` (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_wpl(items), encoding="ascii")
    return path
