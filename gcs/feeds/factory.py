"""Choosing a feed adapter from the command line, and reading recordings of either kind."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .base import FeedAdapter
from .json_feed import JsonFeedAdapter
from .validator import FeedValidator

if TYPE_CHECKING:
    from .asterix import AsterixOptions

__all__ = ["FEED_FORMATS", "make_adapter", "recorded_chunks", "recording_kind"]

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
        from .asterix import AsterixFeedAdapter  # libasterix only when a radar feed is read

        return AsterixFeedAdapter(scenario.radar, frame, options=asterix)
    raise ValueError(f"feed format must be one of {FEED_FORMATS}, got {feed_format!r}")


#: ASTERIX categories a radar recording carries (CAT034 service messages, CAT048 plots).
_CATEGORIES = (34, 48)
#: Lines looked at when telling JSON lines from raw ASTERIX.
_SNIFF_LINES = 1000


def recording_kind(data: bytes) -> str:
    """``"json"`` if any of the recording's first lines is a JSON object, else ``"asterix"``.

    One damaged line (a truncated first line, a stray byte) does not make a ``feed.jsonl``
    look binary: every line has to fail. Raw ASTERIX is binary; a run of its bytes between
    two newlines that parses as a JSON object does not happen in practice.
    """
    import json

    seen = 0
    for line in data.splitlines():
        line = line.strip()
        if not line:
            continue
        if line[:1] == b"{":
            try:
                if isinstance(json.loads(line), dict):
                    return "json"
            except (ValueError, RecursionError):
                pass
        seen += 1
        if seen >= _SNIFF_LINES:
            break
    return "json" if not data.strip() else "asterix"


def _datablock_at(data: bytes, pos: int) -> int:
    """The length of a plausible ASTERIX datablock at ``pos`` (0 if there is none)."""
    if len(data) - pos < 3 or data[pos] not in _CATEGORIES:
        return 0
    length = int.from_bytes(data[pos + 1:pos + 3], "big")
    return length if 3 < length and pos + length <= len(data) else 0


def _asterix_chunks(data: bytes) -> list[bytes]:
    """Datablocks back to back, by their LEN. Bytes that are not a datablock (a damaged
    one) become one chunk, which the adapter refuses and counts, and reading goes on at
    the next place where two datablocks follow each other (or one ends the file): the
    good datablocks after a damaged one are kept."""
    chunks: list[bytes] = []
    pos, n = 0, len(data)
    while pos < n:
        length = _datablock_at(data, pos)
        if length:
            chunks.append(data[pos:pos + length])
            pos += length
            continue
        nxt = pos + 1
        while nxt < n:
            k = _datablock_at(data, nxt)
            if k and (nxt + k == n or _datablock_at(data, nxt + k)):
                break
            nxt += 1
        chunks.append(data[pos:nxt])
        pos = nxt
    return chunks


def recorded_chunks(data: bytes, *, kind: str = "auto") -> tuple[str, list[bytes]]:
    """Split a recording into what an adapter takes, and say which kind it is.

    Parameters
    ----------
    data : bytes
        The whole recording.
    kind : {"auto", "json", "asterix"}
        ``auto``: :func:`recording_kind`. JSON lines (``feed.jsonl``: feed v1 and
        ``polar-scan`` lines) give one chunk per non-blank line; raw ASTERIX (datablocks
        back to back, e.g. the simulator's ``feed.ast``) one chunk per datablock.

    Returns
    -------
    ("json" or "asterix", list of bytes)
    """
    if kind not in ("auto",) + FEED_FORMATS:
        raise ValueError(f"recording kind must be auto or one of {FEED_FORMATS}, got {kind!r}")
    if kind == "auto":
        kind = recording_kind(data)
    if kind == "json":
        return "json", [line for line in data.splitlines() if line.strip()]
    return "asterix", _asterix_chunks(data)
