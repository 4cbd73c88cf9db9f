"""The simulated radar on the wire: ASTERIX CAT034 service messages and CAT048 plots.

One scan of the simulated radar (a rotation ending at the scan's time ``t``) goes out as::

    [CAT048 plots of sector 0] [CAT034 sector crossing 1] [CAT048 plots of sector 1] ...
    [CAT034 sector crossing N-1] [CAT048 plots of sector N-1] [CAT034 north marker]

in datagrams of at most :data:`MAX_DATAGRAM` octets (one or more datablocks each), so the
north marker closes the rotation the moment its last plot is out. The simulated radar
is a snapshot sensor (the truth of one instant, like the JSON feed): every message of a
scan has the scan's time of day, ``(tod_start_s + t) mod 86400`` in 1/128 s.

Items, as a primary radar fills them (EUROCONTROL CAT048 edition 1.32, CAT034 1.29):

* CAT048: I010 (SAC/SIC), I140 (time of day, 1/128 s), I020 (TYP = 1 single PSR
  detection, SIM = 1: simulated), I040 (RHO slant range in 1/256 NM, THETA azimuth in
  360/2^16 degrees). No Mode 3/A, Mode C, track number or quality items: a primary plot
  has none.
* CAT034: I010, I000 (1 north marker, 2 sector crossing), I030 (time of day), I020
  (sector azimuth, 360/2^8 degrees) on sector crossings, I041 (antenna rotation period,
  1/128 s) on north markers.

Encoding is done by ``libasterix``; raw integer values are computed here so rounding and
wrapping (a THETA of 359.999 degrees is 0, not 65536) are explicit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import asterix.generated as gen
import numpy as np

from planner.radar import RadarConfig

from .feed import UdpSender
from .sensor import Scan

__all__ = ["MAX_DATAGRAM", "NM_M", "AsterixEncoder", "AsterixWriter", "tod_of"]

Cat048 = gen.Cat_048_1_32
Cat034 = gen.Cat_034_1_29

#: Datagram size limit (octets): under a 1500-octet Ethernet MTU with IP and UDP headers,
#: as radar distribution networks keep them.
MAX_DATAGRAM = 1400
NM_M = 1852.0
DAY_S = 86400.0
_RHO_MAX = 0xFFFF          # 1/256 NM
_TOD_TURN = int(DAY_S * 128)


@dataclass(frozen=True)
class AsterixEncoder:
    """CAT034/CAT048 datagrams of the simulated radar's scans.

    Parameters
    ----------
    radar : RadarConfig
        SAC/SIC, sectors, rotation period.
    tod_start_s : float
        Time of day (s, UTC) at simulated time 0.
    """

    radar: RadarConfig
    tod_start_s: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.tod_start_s < DAY_S:
            raise ValueError("tod_start_s must be in [0, 86400)")

    def _i010(self):
        return (("SAC", self.radar.sac), ("SIC", self.radar.sic))

    def tod_raw(self, t: float) -> int:
        """I140 / I030 raw value (1/128 s) of simulated time ``t`` (s)."""
        return int(round((self.tod_start_s + t) * 128.0)) % _TOD_TURN

    def plot_record(self, tod_raw: int, rho_m: float, theta_deg: float):
        """One CAT048 record (a primary plot); ``rho_m`` must be under 256 NM."""
        rho = int(round(rho_m / NM_M * 256.0))
        if not 0 <= rho <= _RHO_MAX:
            raise ValueError(f"slant range {rho_m:.0f} m does not fit I040 (at most 256 NM)")
        theta = int(round((theta_deg % 360.0) / 360.0 * 65536.0)) % 65536
        return Cat048.cv_record.create({
            "010": self._i010(),
            "140": tod_raw,
            # TYP = 1 single PSR detection, SIM = 1 simulated, RDP = 0, SPI = 0, RAB = 0.
            "020": ((1, 1, 0, 0, 0, None),),
            "040": (("RHO", rho), ("THETA", theta)),
        })

    def service_record(self, tod_raw: int, *, sector: int | None):
        """A CAT034 sector crossing (``sector`` in 1..N-1) or, with ``sector=None``, north marker."""
        items = {"010": self._i010(), "030": tod_raw}
        if sector is None:
            items["000"] = 1
            items["041"] = int(round(self.radar.rotation_period_s * 128.0))
        else:
            items["000"] = 2
            items["020"] = sector * (256 // self.radar.sectors)
        return Cat034.cv_record.create(items)

    def encode_scan(self, scan: Scan) -> list[bytes]:
        """The datagrams of one scan, in sending order (see the module docstring).

        Plots beyond I040's range (256 NM) are left out; ``scan.plots`` must be set (a
        radar scan of :func:`vehicle_sim.sensor.radar_scan`).
        """
        if scan.plots is None:
            raise ValueError("not a radar scan (no plots)")
        tod = self.tod_raw(scan.t)
        n = self.radar.sectors
        rho, theta = scan.plots[:, 0], scan.plots[:, 1] % 360.0
        fits = rho / NM_M * 256.0 < _RHO_MAX + 0.5
        sector_of = np.minimum((theta / (360.0 / n)).astype(int), n - 1)
        blocks: list[bytes] = []
        for s in range(n):
            if s:
                blocks.append(Cat034.create([self.service_record(tod, sector=s)]).unparse().to_bytes())
            idx = np.flatnonzero((sector_of == s) & fits)
            idx = idx[np.argsort(theta[idx], kind="stable")]
            recs = [self.plot_record(tod, float(rho[i]), float(theta[i])) for i in idx]
            blocks.extend(_datablocks(Cat048, recs))
        blocks.append(Cat034.create([self.service_record(tod, sector=None)]).unparse().to_bytes())
        return _pack(blocks)


def _datablocks(cat, records) -> list[bytes]:
    """CAT datablocks holding ``records`` in order, each small enough for one datagram."""
    out: list[bytes] = []
    chunk: list = []
    size = 3
    for r in records:
        n = len(r.unparse().to_bytes())
        if chunk and size + n > MAX_DATAGRAM:
            out.append(cat.create(chunk).unparse().to_bytes())
            chunk, size = [], 3
        chunk.append(r)
        size += n
    if chunk:
        out.append(cat.create(chunk).unparse().to_bytes())
    return out


def _pack(blocks: list[bytes]) -> list[bytes]:
    """Consecutive datablocks into datagrams of at most :data:`MAX_DATAGRAM` octets, in order."""
    out: list[bytes] = []
    cur = b""
    for b in blocks:
        if cur and len(cur) + len(b) > MAX_DATAGRAM:
            out.append(cur)
            cur = b""
        cur += b
    if cur:
        out.append(cur)
    return out


class AsterixWriter:
    """Sends the radar's datagrams to a UDP destination (unicast or multicast) and/or
    appends them to a raw ASTERIX file (datablocks back to back, the common ``.ast`` form).

    Parameters
    ----------
    encoder : AsterixEncoder
    udp : (host, port), optional
        Destination; a multicast group (224.0.0.0/4) is sent to with TTL ``multicast_ttl``.
    interface : str, optional
        IPv4 address of the interface multicast leaves by (e.g. ``127.0.0.1``).
    raw_path : path, optional
    multicast_ttl : int
    """

    def __init__(self, encoder: AsterixEncoder, *, udp: tuple[str, int] | None = None, interface: str | None = None,
                 raw_path: str | Path | None = None, multicast_ttl: int = 1) -> None:
        self.encoder = encoder
        self.dropped_plots = 0
        self._udp = (UdpSender(udp, interface=interface, multicast_ttl=multicast_ttl) if udp is not None
                     else None)
        self._file = open(raw_path, "ab") if raw_path is not None else None

    def write(self, scan: Scan) -> list[bytes]:
        """Emit one scan; returns its datagrams."""
        grams = self.encoder.encode_scan(scan)
        fits = scan.plots[:, 0] / NM_M * 256.0 < _RHO_MAX + 0.5
        self.dropped_plots += int(np.sum(~fits))
        for g in grams:
            if self._udp is not None:
                self._udp.send(g)
            if self._file is not None:
                self._file.write(g)
        if self._file is not None:
            self._file.flush()
        return grams

    @property
    def sent(self) -> int:
        return self._udp.sent if self._udp is not None else 0

    @property
    def send_errors(self) -> int:
        return self._udp.send_errors if self._udp is not None else 0

    def close(self) -> None:
        if self._udp is not None:
            self._udp.close()
            self._udp = None
        if self._file is not None:
            self._file.close()
            self._file = None


def tod_of(encoder: AsterixEncoder, t: float) -> float:
    """Time of day (s) the encoder stamps on simulated time ``t``, after rounding."""
    return encoder.tod_raw(t) / 128.0

