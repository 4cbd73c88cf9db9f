"""Optional shared-key authentication of feed v1 datagrams (HMAC-SHA256).

A sensor that shares a key with the ground station appends a ``mac`` member as the last
member of the scan object::

    body     = the scan object serialised without "mac" (UTF-8, ends with "}")
    mac      = HMAC-SHA256(key, body), 64 lowercase hex digits
    datagram = body[:-1] + ',"mac":"' + mac + '"}'

so the receiver recomputes the MAC over exactly the bytes the sender signed, with no
canonical JSON form to agree on: it cuts the fixed-length tail off and puts the ``}`` back.
Replays are refused by the feed's own rule that ``seq`` increases per sensor, and ``seq``
is inside the signed bytes. Without a key the ground station ignores the member.

The key file has the format of the MAVLink signing key (32 raw bytes or 64 hex digits,
not readable by group or others); see ``docs/feed.md``.
"""

from __future__ import annotations

import hashlib
import hmac
import re

__all__ = ["MAC_TAIL_LEN", "MacError", "sign_datagram", "verify_datagram"]

_TAIL = re.compile(rb',"mac":"([0-9a-f]{64})"}\s*\Z')
#: Bytes the ``mac`` member adds to a datagram.
MAC_TAIL_LEN = len(b',"mac":""') + 64


class MacError(ValueError):
    """A datagram that fails authentication; ``reason`` is ``"unauthenticated"`` (no
    ``mac`` member where one is required) or ``"bad-mac"``."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


def sign_datagram(body: bytes, key: bytes) -> bytes:
    """``body`` (a JSON object, no ``mac``) with its ``mac`` member appended."""
    body = body.rstrip()
    if not body.endswith(b"}"):
        raise ValueError("a feed datagram is a JSON object")
    mac = hmac.new(key, body, hashlib.sha256).hexdigest().encode("ascii")
    return body[:-1] + b',"mac":"' + mac + b'"}'


def verify_datagram(data: bytes, key: bytes) -> None:
    """Check the ``mac`` member of one datagram.

    Raises
    ------
    MacError
    """
    m = _TAIL.search(data)
    if m is None:
        raise MacError("unauthenticated", "no valid \"mac\" member at the end of the scan")
    body = data[:m.start()] + b"}"
    good = hmac.new(key, body, hashlib.sha256).digest()
    if not hmac.compare_digest(good, bytes.fromhex(m.group(1).decode("ascii"))):
        raise MacError("bad-mac", "the scan's MAC does not match the shared key")
