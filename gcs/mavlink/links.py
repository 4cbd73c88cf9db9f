"""Links: one socket and one pymavlink encoder per connection URL.

URLs as pymavlink spells them:

``udpin:HOST:PORT`` (also ``udp:``)
    A server socket (:class:`UdpServerLink`). Many vehicles may share it (mavlink-router,
    Skybrush, ``swarm-sim --single-port``). pymavlink's own ``udpin`` sends every reply
    to every peer it has heard (older versions: only to the last sender), which breaks a
    shared port, so this link is our own small router: it remembers the address each
    datagram came from, and the hub sends to a vehicle at the address its sysid was last
    heard from. The socket is bound *without* ``SO_REUSEADDR`` so a port already taken
    by another process is an error, not a silent split of the traffic.
``udpout:HOST:PORT``
    A client socket with one fixed destination (:class:`UdpClientLink`), opened with
    ``mavutil.mavlink_connection``.
``tcp:HOST:PORT``
    A TCP client (ArduPilot SITL's 5760), opened with ``mavutil.mavlink_connection``
    (:class:`TcpLink`). A closed connection is reported and not reopened.

Every UDP datagram is parsed on its own: a broken or truncated datagram cannot swallow
the start of the next one. Bad packets (bad CRC, bad prefix, truncation, unknown ids)
are counted per link and dropped.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import logging
import socket
import time
from dataclasses import dataclass

from ._pymavlink import mavutil, new_mav, new_parser
from .signing import LinkSigner

__all__ = ["Link", "LinkStats", "TcpLink", "UdpClientLink", "UdpServerLink", "open_link", "parse_url"]

log = logging.getLogger("gcs.mavlink")

MAX_DATAGRAM = 65535
#: A server link keeps sending broadcasts (GCS heartbeat) to a peer this long after it
#: was last heard, so a vehicle whose link comes back finds us still talking.
PEER_TTL_S = 60.0
MAX_PEERS = 1024
#: At most this many datagrams per link per read, so one flooding peer cannot starve others.
READ_BURST = 512

Peer = tuple[str, int] | None


@dataclass(frozen=True)
class LinkStats:
    """Counters of one link (a snapshot)."""

    url: str
    rx_datagrams: int
    rx_messages: int
    rx_bad: int
    tx_packets: int
    tx_errors: int
    peers: int
    open: bool
    rx_unsigned: int = 0
    rx_bad_signature: int = 0
    rx_replayed: int = 0
    reconnects: int = 0


def parse_url(url: str) -> tuple[str, str, int]:
    """``(kind, host, port)`` of a link URL; ``kind`` is ``udpin``, ``udpout`` or ``tcp``.

    Raises
    ------
    ValueError
        For an unsupported scheme or a bad port.
    """
    scheme, sep, rest = url.partition(":")
    if not sep:
        raise ValueError(f"link URL needs a scheme (udpin:, udpout:, tcp:): {url!r}")
    kind = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp"}.get(scheme.lower())
    if kind is None:
        raise ValueError(f"unsupported link scheme {scheme!r} in {url!r} (use udpin:, udpout: or tcp:)")
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected {scheme}:HOST:PORT, got {url!r}")
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"port must be an integer in {url!r}") from None
    if not 0 < p <= 65535:
        raise ValueError(f"port out of range in {url!r}")
    return kind, host, p


class Link(ABC):
    """Base of the links: counters, the encoder and per-datagram parsing."""

    url: str

    def __init__(self, url: str, *, source_system: int, source_component: int,
                 signer: LinkSigner | None = None) -> None:
        self.url = url
        self.mav = new_mav(source_system, source_component)
        self._parser = new_parser()
        self.signer = signer
        if signer is not None:
            signer.attach(self.mav)
        self._refusals_logged: set[tuple[int, str]] = set()
        self.rx_datagrams = 0
        self.rx_messages = 0
        self.rx_bad = 0
        self.rx_refused = {"unsigned": 0, "bad_signature": 0, "replayed": 0}
        self.tx_packets = 0
        self.tx_errors = 0
        self.reconnects = 0
        self.is_open = True

    # -- encoding ------------------------------------------------------------------------
    def pack(self, msg) -> bytes:
        """Encode ``msg`` with this link's ids and sequence number (I/O thread only)."""
        if self.signer is not None:
            self.signer.stamp(self.mav)
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    # -- decoding ------------------------------------------------------------------------
    def _parse_datagram(self, data: bytes) -> list:
        """Messages of one datagram; bad packets counted, the parser reset afterwards."""
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed input from the network must not escape
            msgs = []
            self.rx_bad += 1
            self._parser = new_parser()
            return []
        if self._parser.buf_len():
            # A truncated packet is left in the buffer; drop it with the datagram.
            self.rx_bad += 1
            self._parser = new_parser()
        return self._accept(msgs)

    def _accept(self, msgs: list) -> list:
        """The decodable messages of ``msgs`` that pass the signature check (others counted)."""
        good = []
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA" or t.startswith("UNKNOWN"):
                self.rx_bad += 1
                continue
            if self.signer is not None:
                reason = self.signer.check(m)
                if reason is not None:
                    self._refused(m, reason)
                    continue
            good.append(m)
        self.rx_messages += len(good)
        return good

    def _refused(self, msg, reason: str) -> None:
        self.rx_refused[reason] += 1
        key = (msg.get_srcSystem(), reason)
        if key not in self._refusals_logged and len(self._refusals_logged) < 256:
            # Once per sender and reason: enough to diagnose a vehicle without the key,
            # bounded against a flood.
            self._refusals_logged.add(key)
            hint = {"unsigned": "is signing set up on it?", "bad_signature": "does it have the same key?",
                    "replayed": "an old timestamp: a replay, or its clock went back"}[reason]
            log.warning("%s: refused %s %s from sysid %d/%d (%s); further ones only counted", self.url,
                        reason.replace("_", " "), msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent(), hint)

    # -- interface -----------------------------------------------------------------------
    @abstractmethod
    def fileno(self) -> int:
        ...

    @abstractmethod
    def receive(self) -> list[tuple[object, Peer]]:
        """Pending messages with the address each came from (non-blocking)."""
        ...

    @abstractmethod
    def send(self, buf: bytes, peer: Peer) -> None:
        """Send to one peer (ignored by links with a fixed destination); never raises."""
        ...

    @abstractmethod
    def broadcast(self, buf: bytes) -> list[Peer]:
        """Send to every live peer; returns the peers reached."""
        ...

    def describe(self, peer: Peer) -> str:
        """The endpoint name used in events and logs."""
        return self.url if peer is None else f"{self.url} from {peer[0]}:{peer[1]}"

    def stats(self) -> LinkStats:
        return LinkStats(url=self.url, rx_datagrams=self.rx_datagrams, rx_messages=self.rx_messages,
                         rx_bad=self.rx_bad, tx_packets=self.tx_packets, tx_errors=self.tx_errors,
                         peers=self.n_peers(), open=self.is_open, rx_unsigned=self.rx_refused["unsigned"],
                         rx_bad_signature=self.rx_refused["bad_signature"],
                         rx_replayed=self.rx_refused["replayed"], reconnects=self.reconnects)

    def n_peers(self) -> int:
        return 1

    @abstractmethod
    def close(self) -> None:
        ...


class UdpServerLink(Link):
    """``udpin``: a bound UDP socket shared by any number of vehicles."""

    def __init__(self, url: str, host: str, port: int, *, source_system: int, source_component: int,
                 signer: LinkSigner | None = None) -> None:
        super().__init__(url, source_system=source_system, source_component=source_component, signer=signer)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise OSError(exc.errno, f"cannot bind {url}: {exc.strerror} (another ground station on this port?)") \
                from None
        self.sock.setblocking(False)
        self._peers: dict[tuple[str, int], float] = {}

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> list[tuple[object, Peer]]:
        out = []
        now = time.monotonic()
        for _ in range(READ_BURST):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port unreachable from an earlier send surfaces here on Linux.
                continue
            self.rx_datagrams += 1
            if addr in self._peers or len(self._peers) < MAX_PEERS:
                self._peers[addr] = now
            for m in self._parse_datagram(data):
                out.append((m, addr))
        return out

    def send(self, buf: bytes, peer: Peer) -> None:
        if peer is None:
            self.broadcast(buf)
            return
        try:
            self.sock.sendto(buf, peer)
            self.tx_packets += 1
        except OSError:
            self.tx_errors += 1

    def broadcast(self, buf: bytes) -> list[Peer]:
        now = time.monotonic()
        reached = []
        for addr, seen in list(self._peers.items()):
            if now - seen > PEER_TTL_S:
                del self._peers[addr]
                continue
            self.send(buf, addr)
            reached.append(addr)
        return reached

    def n_peers(self) -> int:
        return len(self._peers)

    def close(self) -> None:
        self.is_open = False
        self.sock.close()


class UdpClientLink(Link):
    """``udpout``: a pymavlink ``mavudp`` connection with a fixed destination."""

    def __init__(self, url: str, host: str, port: int, *, source_system: int, source_component: int,
                 signer: LinkSigner | None = None) -> None:
        super().__init__(url, source_system=source_system, source_component=source_component, signer=signer)
        self.conn = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=source_system,
                                               source_component=source_component)
        self.sock = self.conn.port
        # The socket has no local port until it first sends; bind an ephemeral one now so
        # reads work before our first heartbeat.
        self.sock.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
        self.dest = (socket.gethostbyname(host), port)

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> list[tuple[object, Peer]]:
        out = []
        for _ in range(READ_BURST):
            try:
                data, _addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue
            self.rx_datagrams += 1
            for m in self._parse_datagram(data):
                out.append((m, None))
        return out

    def send(self, buf: bytes, peer: Peer) -> None:
        try:
            self.sock.sendto(buf, self.dest)
            self.tx_packets += 1
        except OSError:
            self.tx_errors += 1

    def broadcast(self, buf: bytes) -> list[Peer]:
        self.send(buf, None)
        return [None]

    def close(self) -> None:
        self.is_open = False
        self.conn.close()


class TcpLink(Link):
    """``tcp``: a pymavlink ``mavtcp`` client (one stream, one parser state kept across reads)."""

    def __init__(self, url: str, host: str, port: int, *, source_system: int, source_component: int,
                 signer: LinkSigner | None = None) -> None:
        super().__init__(url, source_system=source_system, source_component=source_component, signer=signer)
        self.conn = mavutil.mavlink_connection(f"tcp:{host}:{port}", source_system=source_system,
                                               source_component=source_component, retries=1)
        self.sock = self.conn.port
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def receive(self) -> list[tuple[object, Peer]]:
        if not self.is_open:
            return []
        try:
            data = self.sock.recv(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError as exc:
            log.error("%s: connection error %s; link closed", self.url, exc)
            self.is_open = False
            return []
        if not data:
            log.error("%s: connection closed by the peer", self.url)
            self.is_open = False
            return []
        self.rx_datagrams += 1
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001
            self.rx_bad += 1
            self._parser = new_parser()
            return []
        return [(m, None) for m in self._accept(msgs)]

    def send(self, buf: bytes, peer: Peer) -> None:
        if not self.is_open:
            self.tx_errors += 1
            return
        try:
            self.sock.sendall(buf)
            self.tx_packets += 1
        except OSError:
            self.tx_errors += 1

    def broadcast(self, buf: bytes) -> list[Peer]:
        self.send(buf, None)
        return [None]

    def close(self) -> None:
        self.is_open = False
        try:
            self.conn.close()
        except OSError:
            pass


def open_link(url: str, *, source_system: int, source_component: int, signer: LinkSigner | None = None) -> Link:
    """Open the link a URL names (raises ``ValueError`` / ``OSError`` with the URL in it).

    With ``signer`` everything sent is signed and only correctly signed, new packets are
    passed on (:mod:`gcs.mavlink.signing`)."""
    kind, host, port = parse_url(url)
    cls = {"udpin": UdpServerLink, "udpout": UdpClientLink, "tcp": TcpLink}[kind]
    try:
        return cls(url, host, port, source_system=source_system, source_component=source_component, signer=signer)
    except OSError as exc:
        if url in str(exc):
            raise
        raise OSError(exc.errno, f"cannot open {url}: {exc.strerror or exc}") from None
