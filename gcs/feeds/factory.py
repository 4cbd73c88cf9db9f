"""Choosing a feed adapter from the command line, and reading recordings of either kind."""

from __future__ import annotations

from ..feed import FeedValidator
from .asterix import AsterixFeedAdapter, AsterixOptions
from .base import FeedAdapter
from .json_feed import JsonFeedAdapter

__all__ = ["FEED_FORMATS", "make_adapter", "recorded_chunks"]

FEED_FORMATS = ("json", "asterix")


def make_adapter(scenario, *, feed_format: str = "json", validator: FeedValidator | None = None,
                 asterix: AsterixOptions | None = None) -> FeedAdapter:
    """The adapter of ``feed_format`` for ``scenario`` (a :class:`gcs.scenario.Scenario`).

    Parameters
    ----------
    feed_format : {"json", "asterix"}
    validator : FeedValidator, optional
        The feed v1 gate of the JSON adapter (default: one on the mission frame, no key).
    asterix : AsterixOptions, optional

    Raises
    ------
    ValueError
        An unknown format, or ASTERIX for a scenario without ``[sensor] kind = "radar"``.
    """
    frame = scenario.mission.area.origin
    if feed_format == "json":
        return JsonFeedAdapter(validator if validator is not None else FeedValidator(frame=frame))
    if feed_format == "asterix":
        if scenario.radar is None:
            raise ValueError('ASTERIX plots need the radar\'s site: the scenario has no [sensor] kind = "radar"')
        return AsterixFeedAdapter(scenario.radar, frame, options=asterix)
    raise ValueError(f"feed format must be one of {FEED_FORMATS}, got {feed_format!r}")


def recorded_chunks(data: bytes) -> tuple[str, list[bytes]]:
    """Split a recording into what an adapter takes, and say which kind it is.

    A recording that starts with ``{`` (after blanks) is JSON lines (``feed.jsonl``: feed v1
    and ``polar-scan`` lines): one chunk per non-blank line. Anything else is raw ASTERIX
    (datablocks back to back, e.g. the simulator's ``feed.ast``): one chunk per datablock,
    by its LEN; from a LEN that cannot be right (under 4, or past the end) the rest is one
    last chunk, which the adapter refuses and counts.

    Returns
    -------
    ("json" or "asterix", list of bytes)
    """
    if data.lstrip()[:1] == b"{":
        return "json", [line for line in data.splitlines() if line.strip()]
    chunks: list[bytes] = []
    pos, n = 0, len(data)
    while pos < n:
        length = int.from_bytes(data[pos + 1:pos + 3], "big") if n - pos >= 3 else 0
        if length < 4 or pos + length > n:
            chunks.append(data[pos:])
            break
        chunks.append(data[pos:pos + length])
        pos += length
    return "asterix", chunks
