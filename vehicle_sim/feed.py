"""Feed v1 writer: scans and obstacle reports as JSON, to a UDP peer and/or a ``.jsonl`` file.

The wire format (limits, encoding, the optional ``mac`` member) is :mod:`feedwire`'s, the
one module the ground station reads it with too; ``docs/feed.md`` describes it. A scan
that would not fit in a datagram is cut to the detections that fit (counted in
``truncated``).
"""

from __future__ import annotations

import socket
from pathlib import Path

import feedwire

from .sensor import ObstacleMessage, Scan

__all__ = ["FeedWriter", "UdpSender", "encode_sim_obstacle", "encode_sim_scan"]


def encode_sim_scan(s: Scan, *, sensor: str, key: bytes | None = None) -> tuple[bytes, int]:
    """Feed v1 datagram of a simulated scan, and the detections it carries
    (:func:`feedwire.encode_scan`)."""
    return feedwire.encode_scan(sensor=sensor, seq=s.seq, t=s.t, detections=s.detections, key=key)


def encode_sim_obstacle(m: ObstacleMessage, *, sensor: str, key: bytes | None = None) -> bytes:
    """Feed v1 ``obstacle`` datagram of a pop-up obstacle's report (:func:`feedwire.encode_obstacle`)."""
    return feedwire.encode_obstacle(sensor=sensor, seq=m.seq, t=m.t, rect=m.rect, id=m.id, key=key)


class UdpSender:
    """Datagrams to one destination, unicast or multicast, counted; a send never raises.

    Parameters
    ----------
    dest : (host, port)
        A multicast group (224.0.0.0/4) is sent to with TTL ``multicast_ttl``, looped back
        to this host, out of ``interface`` when given (an IPv4 address, e.g. ``127.0.0.1``).
    """

    def __init__(self, dest: tuple[str, int], *, interface: str | None = None, multicast_ttl: int = 1) -> None:
        self.dest = (dest[0], int(dest[1]))
        self.sent = 0
        self.send_errors = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if is_multicast(self.dest[0]):
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, int(multicast_ttl))
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            if interface:
                self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(interface))

    def send(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self.dest)
            self.sent += 1
        except OSError:
            # Nobody listening (ICMP refused) must not stop the simulation.
            self.send_errors += 1

    def close(self) -> None:
        self._sock.close()


def is_multicast(host: str) -> bool:
    """Whether ``host`` is an IPv4 multicast address (224.0.0.0/4)."""
    try:
        first = int(socket.inet_aton(host)[0])
    except OSError:
        return False
    return 224 <= first <= 239


class FeedWriter:
    """Sends scans (and obstacle reports) to ``udp=(host, port)`` and appends them to
    ``jsonl`` (either optional).

    Parameters
    ----------
    sensor : str
        The ``sensor`` field.
    udp : (str, int), optional
        Destination of the datagrams.
    jsonl : path, optional
        File to append one JSON object per line to.
    key : bytes, optional
        Shared feed key: every scan and obstacle report carries a ``mac`` member.
    """

    def __init__(self, *, sensor: str, udp: tuple[str, int] | None = None, jsonl: str | Path | None = None,
                 key: bytes | None = None) -> None:
        self.sensor = sensor
        self._key = key
        self.truncated = 0
        self.obstacles = 0
        self._udp = UdpSender(udp) if udp is not None else None
        self._file = open(jsonl, "a", encoding="utf-8") if jsonl is not None else None

    def write(self, s: Scan) -> bytes:
        """Emit one scan; returns the encoded datagram."""
        data, kept = encode_sim_scan(s, sensor=self.sensor, key=self._key)
        if kept < len(s.detections):
            self.truncated += 1
        self._out(data)
        return data

    def write_obstacle(self, m: ObstacleMessage) -> bytes:
        """Emit one obstacle report; returns the encoded datagram."""
        data = encode_sim_obstacle(m, sensor=self.sensor, key=self._key)
        self.obstacles += 1
        self._out(data)
        return data

    def _out(self, data: bytes) -> None:
        if self._udp is not None:
            self._udp.send(data)
        if self._file is not None:
            self._file.write(data.decode("utf-8") + "\n")
            self._file.flush()

    @property
    def sent(self) -> int:
        return self._udp.sent if self._udp is not None else 0

    @property
    def send_errors(self) -> int:
        return self._udp.send_errors if self._udp is not None else 0

    def close(self) -> None:
        if self._udp is not None:
            self._udp.close()
            self._udp = None
        if self._file is not None:
            self._file.close()
            self._file = None
