"""The feed adapter interface: datagrams (or recorded lines) in, validated scans out.

Every feed format the ground station reads sits behind :class:`FeedAdapter`: the live loop
(:func:`gcs.live.run_live`), ``swarm-gcs track`` and replay only see scans, the counts of
what was refused (by a short reason) and one line per scan to record in ``feed.jsonl``.
An adapter never raises on bad input: a refused datagram is counted and the caller goes on.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import Counter
from dataclasses import dataclass

from ..brain.records import ObstacleReport, ScanInput

__all__ = ["FeedAdapter", "FeedObstacle", "FeedScan"]


@dataclass(frozen=True, eq=False)
class FeedScan:
    """One accepted scan and the line that records it.

    Attributes
    ----------
    scan : ScanInput
    record : bytes
        One ``feed.jsonl`` line (no newline) that :class:`gcs.feeds.JsonFeedAdapter`
        turns back into the same scan: the datagram itself for feed v1, a ``polar-scan``
        object for radar plots (``docs/asterix.md``).
    """

    scan: ScanInput
    record: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.scan, ScanInput):
            raise TypeError("scan must be a ScanInput")
        if not isinstance(self.record, bytes) or b"\n" in self.record:
            raise ValueError("record must be bytes without a newline")


@dataclass(frozen=True, eq=False)
class FeedObstacle:
    """One accepted obstacle report (feed v1 ``obstacle`` message) and its ``feed.jsonl`` line.

    An adapter's :meth:`FeedAdapter.accept` hands these out among the scans, in arrival
    order; they do not count as scans (``accepted``).

    Attributes
    ----------
    obstacle : ObstacleReport
    record : bytes
        The datagram itself, one line without a newline.
    """

    obstacle: ObstacleReport
    record: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.obstacle, ObstacleReport):
            raise TypeError("obstacle must be an ObstacleReport")
        if not isinstance(self.record, bytes) or b"\n" in self.record:
            raise ValueError("record must be bytes without a newline")


class FeedAdapter(ABC):
    """Bytes in, zero or more scans out, refusals counted.

    Attributes (of every implementation)
    ------------------------------------
    accepted : int
        Scans handed out so far.
    rejected : Counter
        Refused datagrams, datablocks or records, by reason.
    last_error : str or None
        The latest refusal, ``"reason: detail"``.
    """

    accepted: int
    last_error: str | None

    @property
    @abstractmethod
    def rejected(self) -> Counter:
        """Refusals by reason."""

    @abstractmethod
    def accept(self, data: bytes | str) -> list[FeedScan | FeedObstacle]:
        """The scans ``data`` completes (often none or one); never raises on bad input."""

    def flush(self) -> list[FeedScan]:
        """Scans still being assembled when the feed ends (default: none)."""
        return []

    def status(self) -> dict:
        """JSON-ready counters for the run's metrics (default: accepted and rejected)."""
        return {"scans_accepted": self.accepted, "scans_rejected": dict(self.rejected)}
