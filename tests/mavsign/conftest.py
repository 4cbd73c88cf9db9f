"""Fixtures of the ``mavsign`` tests: key files, a keyless decoder, receivers on a fixed clock."""

from __future__ import annotations

import os

import pytest
from pymavlink.dialects.v20 import common as mav2

from mavsign import LinkSigner, SigningState

from mavsign_ref import KEY, T0


@pytest.fixture
def write_key(tmp_path):
    """Write ``data`` to a key file with ``mode``; returns its path."""
    def _write(data: bytes, mode: int = 0o600, name: str = "key"):
        p = tmp_path / name
        p.write_bytes(data)
        os.chmod(p, mode)
        return p
    return _write


@pytest.fixture
def decode():
    """Decode one frame as the ground station does before ``LinkSigner.check``: a pymavlink
    MAVLink 2 parser *without* a key (so it checks the CRC but not the signature)."""
    def _decode(frame: bytes):
        parser = mav2.MAVLink(None)
        parser.robust_parsing = True
        msgs = parser.parse_buffer(frame) or []
        assert len(msgs) == 1 and msgs[0].get_type() != "BAD_DATA", (frame.hex(), msgs)
        return msgs[0]
    return _decode


@pytest.fixture
def receiver():
    """A checking ``LinkSigner`` whose wall clock stands at ``t`` (default T0), in-memory state
    unless one is given."""
    def _make(*, key: bytes = KEY, t: float = T0, state: SigningState | None = None, channel: str = "rx"):
        return LinkSigner(key, state if state is not None else SigningState(None), channel=channel, link_id=0,
                          clock=lambda: t)
    return _make
