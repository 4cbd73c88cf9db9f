"""MAVLink 2 message signing on the ground station's links.

The rules (key file, timestamps, replay protection) are :mod:`mavsign.signing`, shared with
the simulated vehicles; this module adds :class:`SigningConfig`, what a hub is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mavsign.signing import (
    CRASH_MARGIN_TICKS,
    KEY_LEN,
    LinkSigner,
    SigningKeyError,
    SigningState,
    SigningStateError,
    load_key,
    signing_timestamp,
)

__all__ = ["CRASH_MARGIN_TICKS", "KEY_LEN", "LinkSigner", "SigningConfig", "SigningKeyError", "SigningState",
           "SigningStateError", "load_key", "signing_timestamp"]


@dataclass(frozen=True)
class SigningConfig:
    """What a hub needs to sign: the key and where its timestamp state lives.

    Parameters
    ----------
    key : bytes
        32 bytes (left out of ``repr``).
    state_path : path, optional
        The state file (see the module docstring); ``None`` keeps the state in memory only
        (tests), so a restart is protected only by the wall clock.
    """

    key: bytes = field(repr=False)
    state_path: Path | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.key, bytes) or len(self.key) != KEY_LEN:
            raise ValueError(f"signing key must be {KEY_LEN} bytes")
        if self.key == bytes(KEY_LEN):
            raise ValueError("an all-zero signing key means 'signing off'")
        if self.state_path is not None and not isinstance(self.state_path, Path):
            object.__setattr__(self, "state_path", Path(self.state_path))
