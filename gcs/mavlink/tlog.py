"""Telemetry logs: one ``.tlog`` per vehicle, in pymavlink's format.

Each record is the wall-clock time in microseconds since the epoch as an 8-byte
big-endian integer, then the raw MAVLink packet, as ``mavutil`` writes ``--logfile``;
``mavutil.mavlink_connection(path)`` and MAVExplorer read it back. A vehicle's file holds
everything received from that sysid and everything sent to it (GCS heartbeats included).
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

__all__ = ["TlogRecorder", "tlog_name"]

_STAMP = struct.Struct(">Q")


def tlog_name(sysid: int) -> str:
    """File name of a vehicle's log, e.g. ``vehicle_003.tlog``."""
    return f"vehicle_{int(sysid):03d}.tlog"


class TlogRecorder:
    """Appends packets to per-vehicle files under ``directory`` (I/O thread only)."""

    def __init__(self, directory: str | Path) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self._files: dict[int, object] = {}
        self.errors = 0

    def path(self, sysid: int) -> Path:
        return self.dir / tlog_name(sysid)

    def write(self, sysid: int, packet: bytes, *, t: float | None = None) -> None:
        f = self._files.get(sysid)
        try:
            if f is None:
                f = self._files[sysid] = open(self.path(sysid), "ab")
            usec = int((time.time() if t is None else t) * 1e6)
            f.write(_STAMP.pack(usec) + bytes(packet))
        except OSError:
            # A full disk must not stop the link; the count shows it.
            self.errors += 1

    def flush(self) -> None:
        for f in self._files.values():
            try:
                f.flush()
            except OSError:
                self.errors += 1

    def close(self) -> None:
        for f in self._files.values():
            try:
                f.close()
            except OSError:
                self.errors += 1
        self._files.clear()
