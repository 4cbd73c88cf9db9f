"""An independent reference for the ``mavsign`` tests: MAVLink 2 frames and their
signatures built by hand from the protocol description, with ``struct`` and ``hashlib``
only (nothing from ``mavsign``, and pymavlink only where a test decodes a frame the way
the ground station does).

MAVLink 2 frame::

    0xFD len incompat compat seq sysid compid msgid(3, LE) | payload | CRC(2, LE)
    [ link_id(1) timestamp(6, LE) signature(6) ]      (when incompat & 0x01)

CRC: CRC-16/MCRF4XX ("X.25" in MAVLink) over everything after the magic byte, then the
message's CRC_EXTRA byte. Signature: the first 6 bytes of
``SHA-256(secret_key + header + payload + CRC + link_id + timestamp)``. Timestamp: 10 us
units since 2015-01-01 00:00:00 UTC.
"""

from __future__ import annotations

import hashlib
import struct
from datetime import datetime, timezone

#: 2015-01-01T00:00:00Z as a Unix time, computed rather than copied from the code under test.
EPOCH_2015 = datetime(2015, 1, 1, tzinfo=timezone.utc).timestamp()
TICKS_PER_S = 100_000  # 10 us units

#: Unix times used by the tests: multiples of 1/4 s, so the tick arithmetic is exact.
T0 = 1_750_000_000.0

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))

MAGIC_V2 = 0xFD
IFLAG_SIGNED = 0x01

# message id -> CRC_EXTRA (from the MAVLink common.xml definitions)
HEARTBEAT_ID, HEARTBEAT_EXTRA = 0, 50
STATUSTEXT_ID, STATUSTEXT_EXTRA = 253, 83


def ticks(unix_s: float) -> int:
    """Signing timestamp of a Unix time (exact for the quarter-second times used here)."""
    return int(round((unix_s - EPOCH_2015) * TICKS_PER_S))


def crc_x25(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX, bit for bit as the MAVLink spec writes it."""
    for b in data:
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def heartbeat_payload(mav_type: int = 1, autopilot: int = 3, base_mode: int = 0, custom_mode: int = 10,
                      system_status: int = 4, mavlink_version: int = 3) -> bytes:
    """HEARTBEAT's payload in wire order (uint32 first, then the uint8 fields)."""
    return struct.pack("<IBBBBB", custom_mode, mav_type, autopilot, base_mode, system_status, mavlink_version)


def statustext_payload(text: bytes, severity: int = 6) -> bytes:
    """STATUSTEXT's MAVLink 1 part: severity, text[50] (zero padded)."""
    return struct.pack("<B50s", severity, text)


def unsigned_frame(msgid: int, payload: bytes, crc_extra: int, *, seq: int = 0, sysid: int = 1, compid: int = 1,
                   incompat: int = 0) -> bytes:
    """A MAVLink 2 frame without signature block (trailing zero bytes of the payload cut,
    as MAVLink 2 senders do; at least one byte is kept)."""
    n = len(payload)
    while n > 1 and payload[n - 1] == 0:
        n -= 1
    payload = payload[:n]
    header = bytes([MAGIC_V2, len(payload), incompat, 0, seq & 0xFF, sysid, compid]) + msgid.to_bytes(3, "little")
    crc = crc_x25(bytes([crc_extra]), crc_x25(header[1:] + payload))
    return header + payload + crc.to_bytes(2, "little")


def signature(key: bytes, frame_through_timestamp: bytes) -> bytes:
    """The 48-bit signature of a frame given up to (and including) its timestamp."""
    return hashlib.sha256(key + frame_through_timestamp).digest()[:6]


def signed_frame(msgid: int, payload: bytes, crc_extra: int, *, key: bytes, link_id: int, timestamp: int,
                 seq: int = 0, sysid: int = 1, compid: int = 1) -> bytes:
    """A signed MAVLink 2 frame: the incompat flag set, then link id, timestamp, signature."""
    body = unsigned_frame(msgid, payload, crc_extra, seq=seq, sysid=sysid, compid=compid, incompat=IFLAG_SIGNED)
    body += bytes([link_id]) + timestamp.to_bytes(6, "little")
    return body + signature(key, body)


def signed_heartbeat(*, key: bytes = KEY, link_id: int = 0, timestamp: int, seq: int = 0, sysid: int = 1,
                     compid: int = 1, custom_mode: int = 10) -> bytes:
    return signed_frame(HEARTBEAT_ID, heartbeat_payload(custom_mode=custom_mode), HEARTBEAT_EXTRA, key=key,
                        link_id=link_id, timestamp=timestamp, seq=seq, sysid=sysid, compid=compid)


def frame_timestamp(frame: bytes) -> int:
    """The timestamp field of a signed frame."""
    return int.from_bytes(frame[-12:-6], "little")


def frame_link_id(frame: bytes) -> int:
    return frame[-13]
