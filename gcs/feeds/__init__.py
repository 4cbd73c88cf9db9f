"""Feed adapters: what the ground station reads scans from.

:class:`FeedAdapter` is the interface (bytes in, validated scans out, refusals counted by
reason); :class:`JsonFeedAdapter` reads feed v1 JSON (and recorded ``polar-scan`` lines),
:class:`AsterixFeedAdapter` a radar's ASTERIX CAT034/CAT048 stream (``docs/asterix.md``).
"""

from .asterix import AsterixFeedAdapter, AsterixOptions
from .base import FeedAdapter, FeedScan
from .factory import FEED_FORMATS, make_adapter, recorded_chunks
from .json_feed import JsonFeedAdapter
from .polar_record import decode_polar_record, encode_polar_record

__all__ = [
           "FEED_FORMATS",
           "AsterixFeedAdapter",
           "AsterixOptions",
           "FeedAdapter",
           "FeedScan",
           "JsonFeedAdapter",
           "decode_polar_record",
           "encode_polar_record",
           "make_adapter",
           "recorded_chunks",
]
