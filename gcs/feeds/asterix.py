"""ASTERIX radar plots to scans: CAT048 target reports grouped by CAT034 markers or by time.

:class:`AsterixFeedAdapter` takes datagrams as a radar (or its distribution network) sends
them over UDP, decodes them (:mod:`gcs.feeds.asterix_codec`, pinned editions), keeps the
configured radar's messages (SAC/SIC), and assembles plots into scans:

``grouping = "north-marker"``
    the plots between two CAT034 north markers are one scan (one antenna rotation),
    handed out when the closing marker arrives. A rotation without plots is an empty scan
    (the trackers learn that nothing was seen). A lost north marker is noticed when the
    sector crossings wrap past north (CAT034 I020 decreasing) or a plot comes more than
    half a turn behind the last sector crossing, and the scan is closed there.
    Plots before the first north marker form a first (partial) scan.
``grouping = "window"``
    for a radar that sends no CAT034: fixed windows of ``window_s`` (default the rotation
    period) on the plots' time of day, anchored half a window before the first plot; a
    window is handed out when a plot of a later window arrives (or at :meth:`flush`).
    Windows without plots are not scans (an idle radar and a dead link look alike).
``grouping = "auto"`` (default)
    windows until the radar's first north marker, north markers from then on.

A scan's time is the mean time of day of its plots (the closing marker's for an empty
rotation), on the feed's clock: seconds since ``time_origin_tod`` (default: the time of
day of the first message kept), carried across midnight. Each plot's slant range becomes a
position in the mission frame (:class:`planner.radar.RadarGeometry`) at its Mode C
altitude when it has one, else at the radar's ``target_alt_m``; the scan carries both the
ENU positions and the plots as ground range and azimuth about the radar in the mission
frame, with the radar's noise (:class:`gcs.brain.records.PolarPlots`), for the trackers'
range-bearing model.

Counts: ``rejected`` holds the decoder's reasons plus ``time-order`` (a scan older than the
previous one), ``late-plot`` (a plot of a window already handed out) and
``too-many-plots``; ``ignored`` holds what is well-formed but not used (other sources,
other CAT034 messages, test targets); :meth:`status` reports both with plot and marker counts.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from planner.geodesy import LocalFrame
from planner.radar import RadarConfig, RadarGeometry

from ..brain.records import PolarPlots, ScanInput
from .asterix_codec import (
    DEFAULT_EDITIONS,
    Plot,
    ServiceMessage,
    decode_datagram,
    edition_class,
)
from .base import FeedAdapter, FeedScan
from .polar_record import encode_polar_record

__all__ = ["GROUPINGS", "AsterixFeedAdapter", "AsterixOptions"]

GROUPINGS = ("auto", "north-marker", "window")
DAY_S = 86400.0
#: Feet per flight level (Mode C: 100 ft) and metres per foot.
_FL_M = 100.0 * 0.3048


@dataclass(frozen=True)
class AsterixOptions:
    """How the adapter reads a radar's stream.

    Parameters
    ----------
    grouping : {"auto", "north-marker", "window"}
    window_s : float, optional
        Window length (s) of the ``window`` grouping; default the radar's rotation period.
    cat048_edition, cat034_edition : str
        Pinned editions (:data:`gcs.feeds.asterix_codec.SUPPORTED_EDITIONS`).
    time_origin_tod : float, optional
        Time of day (s) that is feed time 0; default the first message's.
    max_plots : int
        Plots kept per scan; more are refused (``too-many-plots``).
    """

    grouping: str = "auto"
    window_s: float | None = None
    cat048_edition: str = DEFAULT_EDITIONS[48]
    cat034_edition: str = DEFAULT_EDITIONS[34]
    time_origin_tod: float | None = None
    max_plots: int = 5000

    def __post_init__(self) -> None:
        if self.grouping not in GROUPINGS:
            raise ValueError(f"grouping must be one of {GROUPINGS}, got {self.grouping!r}")
        if self.window_s is not None and not (math.isfinite(self.window_s) and 0.01 <= self.window_s <= 600.0):
            raise ValueError("window_s must be in [0.01, 600] s")
        edition_class(48, self.cat048_edition)
        edition_class(34, self.cat034_edition)
        if self.time_origin_tod is not None and not 0.0 <= self.time_origin_tod < DAY_S:
            raise ValueError("time_origin_tod must be in [0, 86400) s")
        if not 1 <= self.max_plots <= 100_000:
            raise ValueError("max_plots must be in [1, 100000]")


class AsterixFeedAdapter(FeedAdapter):
    """Datagrams of CAT034/CAT048 to scans of one radar.

    Parameters
    ----------
    radar : RadarConfig
        The radar's site, noise, SAC/SIC and rotation period (from the scenario).
    frame : LocalFrame
        The mission frame.
    options : AsterixOptions, optional
    """

    def __init__(self, radar: RadarConfig, frame: LocalFrame, *, options: AsterixOptions | None = None) -> None:
        self.radar = radar
        self.options = options if options is not None else AsterixOptions()
        self.geometry = RadarGeometry(radar, frame)
        self.window_s = self.options.window_s if self.options.window_s is not None else radar.rotation_period_s
        self._editions = {48: self.options.cat048_edition, 34: self.options.cat034_edition}
        self.accepted = 0
        self.last_error: str | None = None
        self._rejected: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        self.datagrams = 0
        self.plots = 0
        self.north_markers = 0
        self.implied_north = 0
        self.rotation_period_s: float | None = None   # the radar's own figure (CAT034 I041)
        self._origin = self.options.time_origin_tod
        self._last_abs: float | None = None           # last time of day, unwrapped (s)
        self._markers = self.options.grouping == "north-marker"
        self._pending: list[tuple[float, Plot]] = []  # (feed t, plot)
        self._window: int | None = None                # index of the pending window
        self._anchor: float | None = None              # feed t of window 0's start
        self._last_sector: float | None = None
        self._seq = 0
        self._last_t: float | None = None

    # -- the adapter interface ------------------------------------------------------------
    @property
    def rejected(self) -> Counter:
        return self._rejected

    def accept(self, data: bytes | str) -> list[FeedScan]:
        if isinstance(data, str):
            data = data.encode("utf-8", errors="surrogatepass")
        self.datagrams += 1
        dec = decode_datagram(bytes(data), editions=self._editions)
        self._rejected.update(dec.rejected)
        self.ignored.update(dec.ignored)
        if dec.errors:
            reason, detail = dec.errors[-1]
            self.last_error = f"{reason}: {detail}"
        out: list[FeedScan] = []
        for msg in dec.messages:
            if (msg.sac, msg.sic) != (self.radar.sac, self.radar.sic):
                self.ignored["other-source"] += 1
                continue
            t = self._feed_time(msg.tod)
            if isinstance(msg, ServiceMessage):
                out.extend(self._service(msg, t))
            else:
                out.extend(self._plot(msg, t))
        return out

    def continue_after(self, record: bytes | str) -> None:
        """Carry on the numbering and the clock of a recorded run (``swarm-gcs run --resume``):
        the next scan follows the ``polar-scan`` line ``record`` (the run's last), in ``seq``
        and on the same feed clock (its ``tod`` and ``t`` fix the time origin).

        Raises
        ------
        ValueError
            ``record`` is not a polar-scan line of this radar with a ``tod``.
        """
        import json

        obj = json.loads(record)
        if not isinstance(obj, dict) or obj.get("type") != "polar-scan" or obj.get("sensor") != self.radar.source:
            raise ValueError(f"not a polar-scan record of {self.radar.source}")
        t, tod, seq = obj.get("t"), obj.get("tod"), obj.get("seq")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (t, tod, seq)):
            raise ValueError("the record needs finite t, tod and seq")
        self._origin = float(tod) - float(t)
        self._last_abs = float(tod)
        self._last_t = float(t)
        self._seq = int(seq) + 1

    def flush(self) -> list[FeedScan]:
        """The scan being assembled, if it has plots (end of a recording or of a run)."""
        if not self._pending:
            return []
        return self._close(None)

    def status(self) -> dict:
        return {"scans_accepted": self.accepted, "scans_rejected": dict(self._rejected),
                "asterix": {"datagrams": self.datagrams, "plots": self.plots, "north_markers": self.north_markers,
                            "north_markers_implied": self.implied_north, "ignored": dict(self.ignored),
                            "rotation_period_s": self.rotation_period_s,
                            "grouping": "north-marker" if self._markers else "window",
                            "editions": {"048": self._editions[48], "034": self._editions[34]}}}

    # -- time -----------------------------------------------------------------------------
    def _feed_time(self, tod: float) -> float:
        """Time of day to feed time, unwrapped across midnight (nearest turn to the last)."""
        if self._last_abs is None:
            abs_t = tod
            if self._origin is None:
                self._origin = tod
        else:
            turns = round((self._last_abs - tod) / DAY_S)
            abs_t = tod + turns * DAY_S
        self._last_abs = abs_t if self._last_abs is None else max(self._last_abs, abs_t)
        return abs_t - self._origin

    def _tod_of(self, t: float) -> float:
        return (t + self._origin) % DAY_S

    # -- grouping -------------------------------------------------------------------------
    def _service(self, msg: ServiceMessage, t: float) -> list[FeedScan]:
        if msg.period_s:
            self.rotation_period_s = msg.period_s
        if msg.kind == "north":
            self.north_markers += 1
            self._last_sector = 0.0
            if self.options.grouping == "window":
                return []
            self._markers = True
            return self._close(t)
        # Sector crossing: a decrease of the sector azimuth went past north unannounced.
        out: list[FeedScan] = []
        az = msg.azimuth_deg
        if az is None:
            return out
        if self._markers and self._last_sector is not None and az < self._last_sector - 1e-9:
            self.implied_north += 1
            out = self._close(t)
        self._last_sector = az
        return out

    def _plot(self, msg: Plot, t: float) -> list[FeedScan]:
        self.plots += 1
        out: list[FeedScan] = []
        if self._markers and self._last_sector is not None and self._last_sector - msg.theta_deg > 180.0:
            # More than half a turn behind the last sector crossing: the antenna went past
            # north (a plot is reported within a sector of its detection, never half a turn late).
            self.implied_north += 1
            self._last_sector = 0.0
            out = self._close(t)
        if not self._markers:
            if self._anchor is None:
                self._anchor = t - 0.5 * self.window_s
            j = int(math.floor((t - self._anchor) / self.window_s))
            if self._window is None:
                self._window = j
            elif j < self._window:
                self._reject("late-plot", f"plot at t={t:.3f} s belongs to a window already handed out")
                return out
            elif j > self._window:
                out = self._close(None)
                self._window = j
        if len(self._pending) >= self.options.max_plots:
            self._reject("too-many-plots", f"more than {self.options.max_plots} plots in one scan")
            return out
        self._pending.append((t, msg))
        return out

    def _reject(self, reason: str, detail: str) -> None:
        self._rejected[reason] += 1
        self.last_error = f"{reason}: {detail}"

    def _close(self, t_marker: float | None) -> list[FeedScan]:
        """Hand out the pending plots as one scan (an empty one at a marker)."""
        pending, self._pending = self._pending, []
        if not pending and t_marker is None:
            return []
        if pending:
            t = float(np.mean([p[0] for p in pending]))
        else:
            t = float(t_marker)
        if self._last_t is not None and t < self._last_t:
            self._reject("time-order", f"scan at t={t:.3f} s before the previous one ({self._last_t:.3f} s)")
            return []
        rho = np.array([p[1].rho_m for p in pending], dtype=float)
        theta = np.array([p[1].theta_deg for p in pending], dtype=float)
        alt = np.array([self.radar.target_alt_m if p[1].flight_level is None else p[1].flight_level * _FL_M
                        - self.geometry.frame.alt0 for p in pending], dtype=float)
        xy = self.geometry.to_mission(rho, theta, alt)
        ground, azimuth = self.geometry.mission_polar(xy)
        polar = PolarPlots(self.geometry.xy, ground, azimuth, self.radar.sigma_range_m, self.radar.sigma_azimuth_rad)
        scan = ScanInput(t, self._seq, polar.cartesian(), polar=polar)
        record = encode_polar_record(scan, sensor=self.radar.source, tod=self._tod_of(t))
        self._seq += 1
        self._last_t = t
        self.accepted += 1
        return [FeedScan(scan, record)]
