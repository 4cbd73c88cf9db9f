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
    A TCP client (ArduPilot SITL's 5760) (:class:`TcpLink`). A closed or failed connection
    is reopened with a bounded back-off, without blocking the other links.

``serial:DEVICE:BAUD`` (also ``/dev/ttyUSB0[,BAUD]``)
    A serial port through pyserial (:class:`SerialLink`), reopened when it fails.

Every UDP datagram is parsed on its own: a broken or truncated datagram cannot swallow
the start of the next one. Bad packets (bad CRC, bad prefix, truncation, unknown ids)
are counted per link and dropped.
"""

from __future__ import annotations

import errno
import logging
import math
import os
import select
import socket
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

from ._pymavlink import mavutil, new_mav, new_parser
from .signing import LinkSigner

__all__ = ["Link", "LinkStats", "SerialLink", "TcpLink", "UdpClientLink", "UdpServerLink", "open_link", "parse_url"]

log = logging.getLogger("gcs.mavlink")

MAX_DATAGRAM = 65535
#: A server link keeps sending broadcasts (GCS heartbeat) to a peer this long after it
#: was last heard, so a vehicle whose link comes back finds us still talking.
PEER_TTL_S = 60.0
MAX_PEERS = 1024
#: At most this many datagrams per link per read, so one flooding peer cannot starve others.
READ_BURST = 512
#: TCP reconnection: first delay, longest delay, longest wait for one connect.
TCP_BACKOFF_S = 0.5
TCP_BACKOFF_MAX_S = 10.0
TCP_CONNECT_TIMEOUT_S = 5.0
#: Serial links: baud rate when the URL gives none (SiK radios, ArduPilot TELEM ports).
DEFAULT_BAUD = 57600
#: A serial device that failed (unplugged USB radio) is reopened after this long.
SERIAL_REOPEN_S = 1.0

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
    connect_failures: int = 0


def parse_url(url: str) -> tuple[str, str, int]:
    """``(kind, host, port)`` of a link URL; ``kind`` is ``udpin``, ``udpout``, ``tcp`` or
    ``serial`` (then ``host`` is the device and ``port`` the baud rate).

    Serial links: ``serial:DEVICE:BAUD``, ``serial:DEVICE`` (57600 baud), or pymavlink's
    plain device forms ``/dev/ttyUSB0``, ``/dev/ttyUSB0,921600``, ``COM3,57600``.

    Raises
    ------
    ValueError
        For an unsupported scheme or a bad port or baud rate.
    """
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        dev, sep, baud = url.partition(",")
        return "serial", dev, _baud(baud, url) if sep else DEFAULT_BAUD
    scheme, sep, rest = url.partition(":")
    if not sep:
        raise ValueError(f"link URL needs a scheme (udpin:, udpout:, tcp:, serial:): {url!r}")
    if scheme.lower() == "serial":
        dev, sep, baud = rest.rpartition(":")
        if not sep or not baud.isdigit():
            dev, baud = rest, ""
        if not dev:
            raise ValueError(f"expected serial:DEVICE[:BAUD], got {url!r}")
        return "serial", dev, _baud(baud, url) if baud else DEFAULT_BAUD
    kind = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcp"}.get(scheme.lower())
    if kind is None:
        raise ValueError(f"unsupported link scheme {scheme!r} in {url!r} (use udpin:, udpout:, tcp: or serial:)")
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


def _baud(text: str, url: str) -> int:
    try:
        b = int(text)
    except ValueError:
        raise ValueError(f"baud rate must be an integer in {url!r}") from None
    if not 50 <= b <= 20_000_000:
        raise ValueError(f"baud rate out of range in {url!r}")
    return b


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
        self.connect_failures = 0
        #: Incremented whenever the link gets a new socket (the hub re-registers it).
        self.socket_generation = 0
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

    def _parse_stream(self, data: bytes) -> list:
        """Messages completed by one read of a byte stream (TCP, serial): a packet split
        across reads stays in the parser for the next one; a parser error resets it."""
        self.rx_datagrams += 1
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed input from the network must not escape
            self.rx_bad += 1
            self._parser = new_parser()
            return []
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
                         rx_replayed=self.rx_refused["replayed"], reconnects=self.reconnects,
                         connect_failures=self.connect_failures)

    def n_peers(self) -> int:
        return 1

    def tick(self, now: float) -> None:
        """Periodic upkeep (reconnection), called by the hub's I/O thread at least every 50 ms."""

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
            msgs = self._parse_datagram(data)
            # With signing, an address becomes (or stays) a peer, the destination of our
            # broadcasts, only by a packet that passed the check: an unsigned, forged or
            # replayed sender gets nothing from us and cannot fill the table with spoofed
            # addresses (MAX_PEERS) so that a real vehicle misses our heartbeat.
            if (self.signer is None or msgs) and (addr in self._peers or len(self._peers) < MAX_PEERS):
                self._peers[addr] = now
            for m in msgs:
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
    """``tcp``: a TCP client (one byte stream, one parser state kept across reads).

    The first connection is made in the constructor (refused: ``OSError`` naming the URL, so
    a wrong address fails at start). Once up, a connection that closes or fails is reopened
    by :meth:`tick` with a back-off of ``min(0.5 s * 2**k, 10 s)`` after the ``k``-th
    failure in a row, without blocking (a non-blocking connect checked on every tick, at
    most :data:`TCP_CONNECT_TIMEOUT_S`); every attempt and its outcome is logged. While the
    link is down, sends are dropped (counted in ``tx_errors``) and its vehicles go
    link-lost in the hub as usual; the other links are not affected.
    """

    def __init__(self, url: str, host: str, port: int, *, source_system: int, source_component: int,
                 signer: LinkSigner | None = None, clock=time.monotonic) -> None:
        super().__init__(url, source_system=source_system, source_component=source_component, signer=signer)
        self.addr = (host, port)
        self._clock = clock
        self.sock: socket.socket | None = socket.create_connection(self.addr, timeout=TCP_CONNECT_TIMEOUT_S)
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._state = "up"
        self._failures = 0
        self._retry_at = math.inf
        self._connect_deadline = math.inf

    def fileno(self) -> int:
        return -1 if self.sock is None else self.sock.fileno()

    @property
    def state(self) -> str:
        """``up``, ``connecting`` or ``down`` (waiting for the next attempt)."""
        return self._state

    def _drop_socket(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
        self.sock = None

    def _down(self, why: str) -> None:
        """Lose the connection (or an attempt) and schedule the next attempt."""
        was_up = self._state == "up"
        self._drop_socket()
        self.is_open = False
        self._parser = new_parser()  # a new connection is a new byte stream
        if not was_up:
            self.connect_failures += 1
        delay = min(TCP_BACKOFF_S * 2 ** self._failures, TCP_BACKOFF_MAX_S)
        self._failures += 1
        self._state = "down"
        self._retry_at = self._clock() + delay
        log.error("%s: %s; reconnecting in %.1f s", self.url, why, delay)

    def tick(self, now: float) -> None:
        if self._state == "down" and now >= self._retry_at:
            self._connect(now)
        elif self._state == "connecting":
            self._check_connect(now)

    def _connect(self, now: float) -> None:
        log.info("%s: connecting", self.url)
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        except OSError as exc:
            self._down(f"cannot make a socket ({exc})")
            return
        sock.setblocking(False)
        self.sock = sock
        self.socket_generation += 1
        err = sock.connect_ex(self.addr)
        if err in (0, errno.EINPROGRESS, errno.EALREADY, errno.EWOULDBLOCK):
            self._state = "connecting"
            self._connect_deadline = now + TCP_CONNECT_TIMEOUT_S
            self._check_connect(now)
        else:
            self._down(f"connect failed: {os.strerror(err)}")

    def _check_connect(self, now: float) -> None:
        try:
            _, writable, _ = select.select([], [self.sock], [], 0)
        except (OSError, ValueError) as exc:
            self._down(f"connect failed: {exc}")
            return
        if not writable:
            if now >= self._connect_deadline:
                self._down(f"connect timed out after {TCP_CONNECT_TIMEOUT_S:g} s")
            return
        err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if err:
            self._down(f"connect failed: {os.strerror(err)}")
            return
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._state = "up"
        self._failures = 0
        self.is_open = True
        self.reconnects += 1
        log.warning("%s: reconnected", self.url)

    def receive(self) -> list[tuple[object, Peer]]:
        if self._state != "up":
            return []
        try:
            data = self.sock.recv(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError as exc:
            self._down(f"connection error ({exc.strerror or exc})")
            return []
        if not data:
            self._down("connection closed by the peer")
            return []
        return [(m, None) for m in self._parse_stream(data)]

    def send(self, buf: bytes, peer: Peer) -> None:
        if self._state != "up":
            self.tx_errors += 1
            return
        try:
            # Non-blocking: a full socket buffer drops the rest of this packet rather than
            # stalling every link; MAVLink's CRC and framing resynchronise the peer.
            n = self.sock.send(buf)
            if n < len(buf):
                self.tx_errors += 1
            else:
                self.tx_packets += 1
        except (BlockingIOError, InterruptedError):
            self.tx_errors += 1
        except OSError as exc:
            self.tx_errors += 1
            self._down(f"send failed ({exc.strerror or exc})")

    def broadcast(self, buf: bytes) -> list[Peer]:
        self.send(buf, None)
        return [None]

    def close(self) -> None:
        self.is_open = False
        self._state = "closed"
        self._retry_at = math.inf
        self._drop_socket()


class SerialLink(Link):
    """``serial:DEVICE:BAUD`` (or a plain ``/dev/...`` path): a telemetry radio or an
    autopilot's USB/TELEM port, through pyserial, 8N1 without flow control.

    A byte stream like TCP: one parser state kept across reads. A device that fails (a USB
    radio unplugged) is closed, logged, and reopened every :data:`SERIAL_REOPEN_S` by
    :meth:`tick` until it is back. Opening fails at start with the URL in the error.
    """

    def __init__(self, url: str, device: str, baud: int, *, source_system: int, source_component: int,
                 signer: LinkSigner | None = None, clock=time.monotonic) -> None:
        super().__init__(url, source_system=source_system, source_component=source_component, signer=signer)
        self.device, self.baud = device, int(baud)
        self._clock = clock
        self._retry_at = math.inf
        self.ser = None
        self._open()

    def _open(self) -> None:
        import serial  # pyserial; imported here so UDP-only use does not need it loaded

        try:
            self.ser = serial.Serial(self.device, baudrate=self.baud, timeout=0, write_timeout=0,
                                     exclusive=True)
        except (serial.SerialException, ValueError) as exc:
            raise OSError(errno.EIO, f"cannot open {self.url}: {exc}") from None
        self.socket_generation += 1
        self.is_open = True

    def fileno(self) -> int:
        return -1 if self.ser is None else self.ser.fileno()

    def _down(self, why: str) -> None:
        log.error("%s: %s; reopening in %.1f s", self.url, why, SERIAL_REOPEN_S)
        try:
            if self.ser is not None:
                self.ser.close()
        except Exception:  # noqa: BLE001 - closing a failed device may fail too
            pass
        self.ser = None
        self.is_open = False
        self._parser = new_parser()
        self._retry_at = self._clock() + SERIAL_REOPEN_S

    def tick(self, now: float) -> None:
        if self.ser is None and now >= self._retry_at:
            try:
                self._open()
            except OSError as exc:
                self.connect_failures += 1
                self._down(str(exc))
                return
            self.reconnects += 1
            log.warning("%s: reopened", self.url)

    def receive(self) -> list[tuple[object, Peer]]:
        if self.ser is None:
            return []
        try:
            data = self.ser.read(MAX_DATAGRAM)
        except Exception as exc:  # noqa: BLE001 - serial.SerialException, OSError
            self._down(f"read failed ({exc})")
            return []
        if not data:
            return []
        return [(m, None) for m in self._parse_stream(data)]

    def send(self, buf: bytes, peer: Peer) -> None:
        if self.ser is None:
            self.tx_errors += 1
            return
        try:
            n = self.ser.write(buf)
        except Exception as exc:  # noqa: BLE001 - SerialTimeoutException when the buffer is full
            self.tx_errors += 1
            if not type(exc).__name__.endswith("TimeoutException"):
                self._down(f"write failed ({exc})")
            return
        if n is not None and n < len(buf):
            self.tx_errors += 1
        else:
            self.tx_packets += 1

    def broadcast(self, buf: bytes) -> list[Peer]:
        self.send(buf, None)
        return [None]

    def close(self) -> None:
        self.is_open = False
        self._retry_at = math.inf
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:  # noqa: BLE001
                pass
            self.ser = None


def open_link(url: str, *, source_system: int, source_component: int, signer: LinkSigner | None = None) -> Link:
    """Open the link a URL names (raises ``ValueError`` / ``OSError`` with the URL in it).

    With ``signer`` everything sent is signed and only correctly signed, new packets are
    passed on (:mod:`gcs.mavlink.signing`)."""
    kind, host, port = parse_url(url)
    cls = {"udpin": UdpServerLink, "udpout": UdpClientLink, "tcp": TcpLink, "serial": SerialLink}[kind]
    try:
        return cls(url, host, port, source_system=source_system, source_component=source_component, signer=signer)
    except OSError as exc:
        if url in str(exc):
            raise
        raise OSError(exc.errno, f"cannot open {url}: {exc.strerror or exc}") from None
