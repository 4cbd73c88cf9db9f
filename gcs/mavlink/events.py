"""Events the hub queues for the application (drained with ``MavlinkHub.events()``).

Every event is a frozen dataclass; ``t`` is the ``time.monotonic()`` at which the hub saw
it and is left out of equality, so ``VehicleDiscovered(1, url) in events`` works.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["DuplicateSysid", "Event", "ItemReached", "LinkLost", "LinkRestored", "Mavlink1Peer",
           "StatusText", "VehicleDiscovered"]


def _now() -> float:
    return time.monotonic()


@dataclass(frozen=True)
class VehicleDiscovered:
    """First autopilot HEARTBEAT of ``sysid`` on ``link`` (its URL)."""

    sysid: int
    link: str
    t: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class LinkLost:
    """No HEARTBEAT from ``sysid`` for ``link_timeout_s``."""

    sysid: int
    t: float = field(default_factory=_now, compare=False)
    silent_s: float = field(default=0.0, compare=False)


@dataclass(frozen=True)
class LinkRestored:
    """A HEARTBEAT from ``sysid`` after a :class:`LinkLost`."""

    sysid: int
    t: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class ItemReached:
    """``MISSION_ITEM_REACHED`` from ``sysid``."""

    sysid: int
    seq: int
    t: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class DuplicateSysid:
    """Autopilot heartbeats with one ``sysid`` from several endpoints at once.

    ``links`` names each endpoint: the URL, plus ``from HOST:PORT`` on a server link.
    """

    sysid: int
    links: tuple[str, ...]
    t: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class Mavlink1Peer:
    """A peer on ``link`` still speaks only MAVLink 1 after the grace period.

    The ground station needs MAVLink 2 (``mission_type``, extensions); missions to such a
    vehicle fail at once with a message saying so.
    """

    link: str
    sysid: int | None = None
    t: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class StatusText:
    """``STATUSTEXT`` from ``sysid`` (``severity`` is ``MAV_SEVERITY``, 0 = emergency)."""

    sysid: int
    text: str
    severity: int = 6
    t: float = field(default_factory=_now, compare=False)


Event = (VehicleDiscovered | LinkLost | LinkRestored | ItemReached | DuplicateSysid | Mavlink1Peer | StatusText)
