"""UDP links of the simulated vehicles (loopback only).

:class:`UdpLink` is one socket bound to ``127.0.0.1`` on an ephemeral port that sends to a
fixed destination (pymavlink's ``udpout``, ArduPilot SITL's ``--out``): the GCS binds the
destination port. Replies also reach any *other* peer that wrote to the socket in the
last :data:`PEER_TTL_S` seconds (at most :data:`MAX_PEERS`), as a MAVLink router does, so
a second tool (MAVProxy beside the GCS) can talk to the same vehicle.

Every datagram is parsed on its own with a fresh parser state: a broken or truncated
datagram from one peer cannot swallow the start of the next one.

Faults: ``drop`` is a callable deciding per datagram (either direction) whether it is
lost; the vehicle layer passes one that applies link-loss windows and random loss.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

__all__ = ["MAX_PEERS", "PEER_TTL_S", "UdpLink"]

PEER_TTL_S = 5.0
MAX_PEERS = 4
MAX_DATAGRAM = 65535


class UdpLink:
    """One UDP socket with a fixed destination and a short list of heard peers.

    Parameters
    ----------
    dest : (str, int)
        Where everything is sent (the GCS's port).
    bind : (str, int)
        Local address; default ``("127.0.0.1", 0)``.
    clock : callable
        Wall clock (s) for peer expiry.
    """

    def __init__(self, dest: tuple[str, int], *, bind: tuple[str, int] = ("127.0.0.1", 0),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.dest = (dest[0], int(dest[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self._clock = clock
        self._peers: dict[tuple[str, int], float] = {}
        self.tx_packets = 0
        self.tx_errors = 0
        self.rx_packets = 0

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        """Send to the destination and to the live extra peers; never raises."""
        now = self._clock()
        targets = [self.dest]
        if self._peers:
            for addr, seen in list(self._peers.items()):
                if now - seen > PEER_TTL_S:
                    del self._peers[addr]
                elif addr != self.dest:
                    targets.append(addr)
        for addr in targets:
            try:
                self.sock.sendto(data, addr)
                self.tx_packets += 1
            except OSError:
                # ECONNREFUSED from an earlier ICMP, or a full buffer: UDP is lossy anyway.
                self.tx_errors += 1

    def receive(self, *, limit: int = 256) -> list[bytes]:
        """Up to ``limit`` pending datagrams (non-blocking)."""
        out = []
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port unreachable surfaces here on Linux; skip it.
                continue
            self.rx_packets += 1
            if addr != self.dest:
                if addr in self._peers or len(self._peers) < MAX_PEERS:
                    self._peers[addr] = self._clock()
            out.append(data)
        return out

    def close(self) -> None:
        self.sock.close()
