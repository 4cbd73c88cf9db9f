"""MAVLink 2 message signing: the key file, the timestamp state file, sign and check.

Shared by both ends of our MAVLink, the ground station (``gcs.mavlink``) and the simulated
vehicles (``vehicle_sim.mav``): one implementation of security-critical code, in a package
that depends on neither. A *channel* names one signing end in the state file (a ground
station link, or one simulated vehicle).

Signing (MAVLink 2 only) appends 13 bytes to a frame: ``link_id`` (1), a 48-bit
``timestamp`` in 10 us units since 2015-01-01 00:00 UTC (6), and the first 6 bytes of
``SHA-256(key + frame-without-those-6-bytes)``. A receiver accepts a signed frame when the
signature matches and the timestamp is newer than the last one it accepted on the same
*stream* ``(link_id, sysid, compid)``; a stream it has never seen is accepted when its
timestamp is at most one minute behind the receiver's own clock (the MAVLink spec's rule).

Sending
    pymavlink signs (``mav.signing.secret_key``, ``sign_outgoing``, ``link_id``,
    ``timestamp``, incremented by one per packet); :meth:`LinkSigner.stamp` sets the
    timestamp before each packet to ``max(last + 1, wall clock)`` so it never goes back,
    even across restarts: the state file holds a *reservation* ``tx_reserved`` and no
    timestamp at or beyond it is ever sent before a new reservation (10 s ahead) is on
    disk, so a restarted process starts at the reservation, after everything it sent.
Receiving
    The parsers stay keyless (pymavlink then decodes signed frames without checking them)
    and :meth:`LinkSigner.check` checks each decoded message itself: pymavlink's own check
    records a stream's timestamp *before* comparing the signature, so one forged packet
    with a large timestamp would lock a genuine stream out. Here a stream only advances on
    a good signature. The highest accepted timestamp per stream is written to the state
    file (at most once a second while it changes, and on close), so a packet captured
    before a restart is still refused after it. After a crash (the file not closed
    cleanly) every stream's floor is raised by :data:`CRASH_MARGIN_TICKS` (2 s of
    timestamps), covering what was accepted after the last write.

Key file: 32 raw bytes, or 64 hex digits (whitespace around them ignored; the form
``sha256sum`` prints, so ``printf %s PASSPHRASE | sha256sum`` gives MAVProxy's
``signing setup PASSPHRASE`` key). It must not be readable or writable by group or others
(as ssh insists for its keys), and an all-zero key is refused (MAVLink's "signing off").
The key is never printed or logged; objects holding it leave it out of their ``repr``.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import math
import os
import stat
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["CRASH_MARGIN_TICKS", "KEY_LEN", "LinkSigner", "SigningKeyError", "SigningState", "SigningStateError",
           "load_key", "signing_timestamp"]

log = logging.getLogger("mavsign")

KEY_LEN = 32
#: 2015-01-01T00:00:00Z as a Unix time: the epoch of signing timestamps.
EPOCH_2015 = 1420070400
TICKS_PER_S = 100_000
#: How far ahead of the timestamp in use a reservation is written.
RESERVE_TICKS = 10 * TICKS_PER_S
#: Stream floors are raised by this much when the state file was not closed cleanly.
CRASH_MARGIN_TICKS = 2 * TICKS_PER_S
#: A stream never seen may be this far behind our own timestamp (the spec's one minute).
NEW_STREAM_WINDOW_TICKS = 60 * TICKS_PER_S
#: Accepted-stream changes are written at most this often (s, monotonic).
SAVE_INTERVAL_S = 1.0
_SIGNATURE_LEN = 13
_MAGIC_V2 = 0xFD
_IFLAG_SIGNED = 0x01
_FORMAT = "mavlink-signing-state"

REASONS = ("unsigned", "bad_signature", "replayed")


class SigningKeyError(ValueError):
    """A key file that cannot be used (the message names the file, never the key)."""


class SigningStateError(ValueError):
    """A signing state file that cannot be read or written."""


def signing_timestamp(unix_s: float) -> int:
    """Signing timestamp (10 us ticks since 2015-01-01 UTC) of a Unix time in seconds."""
    return max(0, int((unix_s - EPOCH_2015) * TICKS_PER_S))


def load_key(path: str | os.PathLike) -> bytes:
    """Read a signing key file (32 raw bytes or 64 hex digits, mode 0600 or stricter).

    Raises
    ------
    SigningKeyError
        Missing or unreadable file, group/other permissions, wrong length, all zeros.
    """
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise SigningKeyError(f"signing key {p}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"signing key {p}: not a regular file")
    if st.st_mode & 0o077:
        raise SigningKeyError(f"signing key {p}: permissions {stat.S_IMODE(st.st_mode):04o} are too open "
                              f"(group or others have access); run: chmod 600 {p}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"signing key {p}: {exc.strerror or exc}") from None
    if len(data) == KEY_LEN:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_LEN else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_LEN:
            raise SigningKeyError(f"signing key {p}: expected {KEY_LEN} raw bytes or {2 * KEY_LEN} hex digits, "
                                  f"got a {len(data)}-byte file")
    if key == bytes(KEY_LEN):
        raise SigningKeyError(f"signing key {p}: an all-zero key means 'signing off' in MAVLink; use a random key")
    return key



def _stream_name(k: tuple[int, int, int]) -> str:
    return f"{k[0]}/{k[1]}/{k[2]}"


def _stream_key(name: str) -> tuple[int, int, int]:
    a, b, c = (int(x) for x in name.split("/"))
    if not (0 <= a <= 255 and 0 <= b <= 255 and 0 <= c <= 255):
        raise ValueError(name)
    return a, b, c


class SigningState:
    """The timestamp state of one process: the send reservation and, per channel (a link
    of the GCS, a simulated vehicle), the highest accepted timestamp of every stream.

    Parameters
    ----------
    path : path or None
        JSON file, written atomically (temporary file + rename, mode 0600). ``None``: in
        memory only.
    clock : callable() -> float
        Monotonic seconds, for the write interval.

    Raises
    ------
    SigningStateError
        An unreadable or malformed file (refusing to start is safer than forgetting which
        timestamps were used: delete the file only knowing that replays from before are
        then refused by the one-minute rule alone).
    """

    def __init__(self, path: str | os.PathLike | None, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.path = None if path is None else Path(path)
        self._clock = clock
        self.tx_reserved = 0
        self.channels: dict[str, dict[tuple[int, int, int], int]] = {}
        self.recovered_from_crash = False
        self._dirty = False
        self._last_save = -math.inf
        self.saves = 0
        if self.path is not None and self.path.exists():
            self._load()
        #: Every timestamp sent by an earlier run is below this.
        self.start_floor = self.tx_reserved

    def _load(self) -> None:
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
            if doc.get("format") != _FORMAT or doc.get("version") != 1:
                raise ValueError("not a version 1 signing state file")
            reserved = int(doc["tx_reserved"])
            clean = bool(doc.get("clean", False))
            channels = {}
            for name, streams in dict(doc.get("channels", {})).items():
                channels[str(name)] = {_stream_key(k): int(v) for k, v in dict(streams).items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise SigningStateError(f"signing state {self.path}: cannot be read ({exc}); it records which "
                                    f"timestamps were used, fix or remove it knowingly") from None
        margin = 0 if clean else CRASH_MARGIN_TICKS
        self.recovered_from_crash = not clean
        self.tx_reserved = max(0, reserved)
        self.channels = {n: {k: v + margin for k, v in s.items()} for n, s in channels.items()}
        if not clean:
            log.warning("signing state %s was not closed cleanly; stream floors raised by %.0f s of timestamps",
                        self.path, margin / TICKS_PER_S)

    def streams(self, channel: str) -> dict[tuple[int, int, int], int]:
        """The (mutable) stream table of ``channel``: ``(link_id, sysid, compid) -> timestamp``."""
        return self.channels.setdefault(channel, {})

    def reserve(self, ticks: int) -> None:
        """Raise the send reservation to ``ticks`` and write it before returning."""
        if ticks > self.tx_reserved:
            self.tx_reserved = int(ticks)
            self.save(clean=False)

    def touch(self) -> None:
        """A stream advanced: write within :data:`SAVE_INTERVAL_S` (see :meth:`maybe_save`)."""
        self._dirty = True

    def maybe_save(self) -> None:
        """Write if something changed and the last write is at least SAVE_INTERVAL_S old."""
        if self._dirty and self._clock() - self._last_save >= SAVE_INTERVAL_S:
            self.save(clean=False)

    def save(self, *, clean: bool = False) -> None:
        """Write the file now (atomically); a failed write is logged and retried later."""
        self._dirty = False
        self._last_save = self._clock()
        if self.path is None:
            return
        doc = {"format": _FORMAT, "version": 1, "tx_reserved": self.tx_reserved, "clean": bool(clean),
               "channels": {n: {_stream_name(k): v for k, v in sorted(s.items())}
                            for n, s in sorted(self.channels.items())}}
        try:
            fd, tmp = tempfile.mkstemp(prefix=self.path.name + ".", suffix=".tmp", dir=self.path.parent)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as f:
                    json.dump(doc, f, separators=(",", ":"))
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, self.path)
            except BaseException:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
                raise
        except OSError as exc:
            self._dirty = True
            log.error("signing state %s: cannot write (%s)", self.path, exc.strerror or exc)
            return
        self.saves += 1

    def check_writable(self) -> None:
        """Write the file once now (raises :class:`SigningStateError` if that fails)."""
        if self.path is None:
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SigningStateError(f"signing state {self.path}: {exc.strerror or exc}") from None
        before = self.saves
        self.save(clean=False)
        if self.saves == before:
            raise SigningStateError(f"signing state {self.path}: cannot be written")

    def close(self) -> None:
        """Final write, marked clean (idempotent)."""
        self.save(clean=True)


class LinkSigner:
    """Signing of one channel: stamps what its encoder sends, checks what it receives.

    Parameters
    ----------
    key : bytes
        32-byte secret (never in ``repr``).
    state : SigningState
    channel : str
        Name of this channel's stream table in the state file (e.g. the link URL).
    link_id : int
        0..255, this channel's link id in the signature.
    clock : callable() -> float
        Unix time in seconds (the signing timestamps follow it when it is ahead).
    """

    def __init__(self, key: bytes, state: SigningState, *, channel: str, link_id: int,
                 clock: Callable[[], float] = time.time) -> None:
        if len(key) != KEY_LEN:
            raise ValueError(f"signing key must be {KEY_LEN} bytes")
        if not 0 <= int(link_id) <= 255:
            raise ValueError("link_id must be 0..255")
        self._key = bytes(key)
        self.state = state
        self.channel = channel
        self.link_id = int(link_id)
        self._clock = clock
        self._streams = state.streams(channel)
        #: The last timestamp used or seen; the next one sent is above it.
        self.ts = max(state.start_floor, signing_timestamp(clock())) - 1
        self.counts = {"accepted": 0, **{r: 0 for r in REASONS}}

    def __repr__(self) -> str:
        return f"LinkSigner(channel={self.channel!r}, link_id={self.link_id})"

    # -- sending ------------------------------------------------------------------------
    def attach(self, mav) -> None:
        """Make pymavlink encoder ``mav`` sign everything it packs."""
        mav.signing.secret_key = self._key
        mav.signing.link_id = self.link_id
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = self.ts + 1

    def stamp(self, mav) -> None:
        """Set ``mav``'s timestamp for the next packet (call right before packing it)."""
        ts = max(self.ts + 1, int(mav.signing.timestamp), signing_timestamp(self._clock()))
        if ts >= self.state.tx_reserved:
            self.state.reserve(ts + RESERVE_TICKS)
        mav.signing.timestamp = ts
        self.ts = ts

    # -- receiving ----------------------------------------------------------------------
    def check(self, msg) -> str | None:
        """``None`` if the decoded message ``msg`` is signed with our key and new on its
        stream, else the reason (``unsigned``, ``bad_signature``, ``replayed``), counted."""
        reason = self._verdict(bytes(msg.get_msgbuf()), msg.get_srcSystem(), msg.get_srcComponent())
        self.counts["accepted" if reason is None else reason] += 1
        return reason

    def _verdict(self, buf: bytes, src: int, comp: int) -> str | None:
        if len(buf) < 12 + _SIGNATURE_LEN or buf[0] != _MAGIC_V2 or not buf[2] & _IFLAG_SIGNED:
            return "unsigned"
        want = hashlib.sha256(self._key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(want, buf[-6:]):
            return "bad_signature"
        link_id = buf[-13]
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, int(src), int(comp))
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                return "replayed"
        elif ts + NEW_STREAM_WINDOW_TICKS < self.ts:
            return "replayed"
        self._streams[stream] = ts
        self.ts = max(self.ts, ts)
        self.state.touch()
        return None
