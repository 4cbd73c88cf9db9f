"""Where scans come from in a live run: a UDP socket, or a recorded ``.jsonl`` file.

Both hand out raw datagrams (bytes); a feed adapter (:mod:`gcs.feeds`) decides what is a scan.
"""

from __future__ import annotations

import selectors
import socket
import time
from pathlib import Path

from feedwire import MAX_DATAGRAM

__all__ = ["JsonlReplay", "UdpFeed"]


class UdpFeed:
    """A UDP server for feed datagrams (feed v1 JSON or ASTERIX).

    Parameters
    ----------
    host, port : str, int
        Where to listen; loopback by default in the CLI (a sensor on another machine
        needs an explicit address). With ``multicast_group``, ``host`` is the address of
        the interface to join the group on (``0.0.0.0``: the one the OS picks).
    multicast_group : str, optional
        An IPv4 multicast group (224.0.0.0/4) to join, as radar distribution networks
        send ASTERIX; the socket is bound to the group's port.
    """

    def __init__(self, host: str, port: int, *, multicast_group: str | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if multicast_group is None:
            # No SO_REUSEADDR: a second process on the same port must fail loudly, not share it.
            self.sock.bind((host, port))
        else:
            try:
                group = socket.inet_aton(multicast_group)
                iface = socket.inet_aton(host)
            except OSError:
                self.sock.close()
                raise ValueError(f"not an IPv4 address: {multicast_group!r} / {host!r}") from None
            if not 224 <= group[0] <= 239:
                self.sock.close()
                raise ValueError(f"{multicast_group} is not a multicast group (224.0.0.0/4)")
            # Several receivers of one group on one machine is what multicast is for.
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                # Bound to the group's address, the socket gets that group's datagrams only.
                self.sock.bind((multicast_group, port))
                self.sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group + iface)
            except OSError:
                self.sock.close()
                raise
        self.multicast_group = multicast_group
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self._sel = selectors.DefaultSelector()
        self._sel.register(self.sock, selectors.EVENT_READ)
        self.received = 0
        self.oversize = 0

    def poll(self, timeout: float, *, limit: int = 256) -> list[bytes]:
        """Datagrams that arrived (waiting at most ``timeout`` s for the first)."""
        out: list[bytes] = []
        if not self._sel.select(timeout):
            return out
        while len(out) < limit:
            try:
                # One byte more than allowed tells an oversize datagram from a full one.
                data = self.sock.recv(MAX_DATAGRAM + 1)
            except BlockingIOError:
                break
            except OSError:
                break
            self.received += 1
            out.append(data)
        return out

    def close(self) -> None:
        self._sel.close()
        self.sock.close()


class JsonlReplay:
    """Replays a recorded feed, one line per scan, paced by the scans' ``t``.

    Parameters
    ----------
    path : path
    speedup : float
        Feed seconds per wall second; ``inf`` replays as fast as it is read.
    """

    def __init__(self, path: str | Path, *, speedup: float = 1.0, clock=time.monotonic) -> None:
        self._lines = Path(path).read_bytes().splitlines()
        self._i = 0
        self.speedup = speedup
        self._clock = clock
        self._t0_wall: float | None = None
        self._t0_feed: float | None = None

    @property
    def finished(self) -> bool:
        return self._i >= len(self._lines)

    def _t_of(self, line: bytes) -> float | None:
        import json

        try:
            t = json.loads(line).get("t")
            return float(t) if isinstance(t, (int, float)) else None
        except (ValueError, AttributeError, RecursionError):
            return None

    def poll(self, timeout: float, *, limit: int = 256) -> list[bytes]:
        out: list[bytes] = []
        now = self._clock()
        while self._i < len(self._lines) and len(out) < limit:
            line = self._lines[self._i]
            if not line.strip():
                self._i += 1
                continue
            t = self._t_of(line)
            if t is not None and self.speedup != float("inf"):
                if self._t0_wall is None:
                    self._t0_wall, self._t0_feed = now, t
                due = self._t0_wall + (t - self._t0_feed) / self.speedup
                if due > now:
                    break
            out.append(line)
            self._i += 1
        if not out and timeout > 0:
            time.sleep(min(timeout, 0.05))
        return out

    def close(self) -> None:
        self._lines = []
