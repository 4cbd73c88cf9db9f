"""ASTERIX datagrams to radar messages: CAT048 target reports (plots), CAT034 service messages.

Decoding is done by ``libasterix`` (the EUROCONTROL specifications as code) with strict
parsing, against pinned category editions: a datablock does not carry its edition, so the
ground station reads every datablock with the edition it was configured for, from
:data:`SUPPORTED_EDITIONS` (those whose items used here, CAT048 I010/I140/I020/I040/I090
and CAT034 I010/I000/I030/I020/I041, are laid out as in the default edition; the tests
decode the same hand-built datablocks with each). A datablock that does not parse under
the pinned edition is refused and counted, never half used.

Layout (EUROCONTROL ASTERIX Part 1 and the CAT034/CAT048 specifications): a datagram holds
datablocks ``CAT (1 octet) | LEN (2 octets, the whole datablock) | records``; a record is
an FSPEC (one bit per UAP item in FRN order, the lowest bit of each octet an FX bit saying
another FSPEC octet follows) followed by the items present, in FRN order.

What is counted (:class:`Decoded`'s ``rejected``, one per datablock or record):

``empty``, ``oversize``
    the datagram is empty or over :data:`MAX_DATAGRAM` octets;
``datablock-header``, ``datablock-length``
    fewer than three octets left, or a LEN under 4 or past the end of the datagram (the
    rest of the datagram cannot be delimited and is dropped);
``category``
    a category other than 034 and 048 (CAT062 system tracks, CAT001/002, ...);
``cat048-fspec``, ``cat034-fspec``
    an FSPEC cut short (its last octet has FX set) or longer than the edition allows;
``cat048-record``, ``cat034-record``
    an item cut short, or a bit set for an item the edition does not define;
``cat048-no-source`` / ``-no-time`` / ``-no-position``, ``cat034-no-source`` / ``-no-time`` / ``-no-type``
    a record without I010, I140 (I030) or I040 (I000).

Ignored, counted apart (``ignored``): CAT034 messages other than north marker and sector
crossing, and test target reports (I020 TST).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from functools import cache

import asterix.generated as gen
from asterix.base import Bits

__all__ = [
    "DEFAULT_EDITIONS",
    "MAX_DATAGRAM",
    "NM_M",
    "SUPPORTED_EDITIONS",
    "Decoded",
    "Plot",
    "ServiceMessage",
    "decode_datagram",
    "edition_class",
]

#: Metres per nautical mile (exact).
NM_M = 1852.0
#: Largest datagram considered (octets); a UDP datagram cannot be larger.
MAX_DATAGRAM = 65536

#: Editions the ground station reads, per category; the first is the default.
SUPPORTED_EDITIONS: dict[int, tuple[str, ...]] = {
    48: ("1.32", "1.31", "1.30", "1.29", "1.28", "1.27"),
    34: ("1.29", "1.28", "1.27"),
}
DEFAULT_EDITIONS: dict[int, str] = {cat: eds[0] for cat, eds in SUPPORTED_EDITIONS.items()}

#: CAT034 I000 message types.
NORTH_MARKER, SECTOR_CROSSING = 1, 2


@cache
def edition_class(category: int, edition: str):
    """The libasterix class of a supported ``category`` / ``edition`` (e.g. ``48, "1.32"``).

    Raises
    ------
    ValueError
        For a category or edition not in :data:`SUPPORTED_EDITIONS`.
    """
    if category not in SUPPORTED_EDITIONS:
        raise ValueError(f"category {category:03d} is not supported (supported: 034, 048)")
    if edition not in SUPPORTED_EDITIONS[category]:
        raise ValueError(f"CAT{category:03d} edition {edition!r} is not supported "
                         f"(supported: {', '.join(SUPPORTED_EDITIONS[category])})")
    major, minor = edition.split(".")
    return getattr(gen, f"Cat_{category:03d}_{int(major)}_{int(minor)}")


@dataclass(frozen=True)
class Plot:
    """One CAT048 target report, as measured.

    Attributes
    ----------
    sac, sic : int
        Data source (I010).
    tod : float
        Time of day of the detection (s since midnight UTC, I140).
    rho_m : float
        Slant range (m, I040 RHO).
    theta_deg : float
        Azimuth (degrees clockwise from the radar's north, I040 THETA).
    flight_level : float or None
        Mode C flight level (I090) when present and valid, else None (primary plots).
    typ : int
        I020 TYP (1: single PSR detection, 2: SSR, 3: SSR + PSR, ...).
    """

    sac: int
    sic: int
    tod: float
    rho_m: float
    theta_deg: float
    flight_level: float | None
    typ: int


@dataclass(frozen=True)
class ServiceMessage:
    """One CAT034 north marker or sector crossing.

    Attributes
    ----------
    sac, sic : int
    tod : float
        Time of day (s, I030).
    kind : {"north", "sector"}
    azimuth_deg : float or None
        Sector azimuth (I020), None when absent.
    period_s : float or None
        Antenna rotation period (I041), None when absent.
    """

    sac: int
    sic: int
    tod: float
    kind: str
    azimuth_deg: float | None
    period_s: float | None


@dataclass
class Decoded:
    """What one datagram held: messages in order, and what was refused or ignored."""

    messages: list = field(default_factory=list)
    rejected: Counter = field(default_factory=Counter)
    ignored: Counter = field(default_factory=Counter)
    errors: list = field(default_factory=list)   # (reason, detail), in order

    def reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        self.errors.append((reason, detail))


def _uint(group, name: str) -> int:
    return group.get_item(name).variation.as_uint()


def _fspec_error(err: ValueError) -> bool:
    return "fspec" in str(err.args[0] if err.args else err)


def _source(rec):
    i010 = rec.get_item("010")
    if i010 is None:
        return None
    v = i010.variation
    return _uint(v, "SAC"), _uint(v, "SIC")


def _plot(rec, out: Decoded) -> Plot | None:
    src = _source(rec)
    if src is None:
        out.reject("cat048-no-source", "target report without I010 (data source)")
        return None
    i140 = rec.get_item("140")
    if i140 is None:
        out.reject("cat048-no-time", "target report without I140 (time of day)")
        return None
    i040 = rec.get_item("040")
    if i040 is None:
        out.reject("cat048-no-position", "target report without I040 (polar position)")
        return None
    typ = 0
    i020 = rec.get_item("020")
    if i020 is not None:
        v = i020.variation
        typ = v.get_item("TYP").variation.as_uint()
        tst = v.get_item("TST")
        if tst is not None and tst.variation.as_uint():
            out.ignored["cat048-test-target"] += 1
            return None
    fl = None
    i090 = rec.get_item("090")
    if i090 is not None:
        v = i090.variation
        # V = 0: code validated; G = 0: not garbled. Anything else is not an altitude.
        if _uint(v, "V") == 0 and _uint(v, "G") == 0:
            fl = float(v.get_item("FL").variation.content.as_quantity("FL"))
    pos = i040.variation
    rho = float(pos.get_item("RHO").variation.content.as_quantity("NM")) * NM_M
    theta = float(pos.get_item("THETA").variation.content.as_quantity("°"))
    tod = float(i140.variation.content.as_quantity("s"))
    return Plot(src[0], src[1], tod, rho, theta, fl, typ)


def _service(rec, out: Decoded) -> ServiceMessage | None:
    src = _source(rec)
    if src is None:
        out.reject("cat034-no-source", "service message without I010 (data source)")
        return None
    i000 = rec.get_item("000")
    if i000 is None:
        out.reject("cat034-no-type", "service message without I000 (message type)")
        return None
    mtype = i000.as_uint()
    if mtype not in (NORTH_MARKER, SECTOR_CROSSING):
        out.ignored[f"cat034-type-{mtype}"] += 1
        return None
    i030 = rec.get_item("030")
    if i030 is None:
        out.reject("cat034-no-time", "service message without I030 (time of day)")
        return None
    i020 = rec.get_item("020")
    i041 = rec.get_item("041")
    return ServiceMessage(
        src[0], src[1], float(i030.variation.content.as_quantity("s")),
        "north" if mtype == NORTH_MARKER else "sector",
        None if i020 is None else float(i020.variation.content.as_quantity("°")),
        None if i041 is None else float(i041.variation.content.as_quantity("s")),
    )


def decode_datagram(data: bytes, *, editions: dict[int, str] | None = None) -> Decoded:
    """Decode one datagram (one or more datablocks). Never raises on bad input.

    Parameters
    ----------
    data : bytes
    editions : dict, optional
        ``{48: "1.32", 34: "1.29"}`` (the defaults); see :data:`SUPPORTED_EDITIONS`.

    Returns
    -------
    Decoded
    """
    eds = dict(DEFAULT_EDITIONS)
    if editions:
        eds.update(editions)
    specs = {cat: edition_class(cat, ed) for cat, ed in eds.items()}
    out = Decoded()
    if not data:
        out.reject("empty", "empty datagram")
        return out
    if len(data) > MAX_DATAGRAM:
        out.reject("oversize", f"{len(data)} octets > {MAX_DATAGRAM}")
        return out
    pos = 0
    n = len(data)
    while pos < n:
        if n - pos < 3:
            out.reject("datablock-header", f"{n - pos} octet(s) left at offset {pos}, a datablock header has 3")
            break
        cat = data[pos]
        length = int.from_bytes(data[pos + 1:pos + 3], "big")
        if length < 4 or pos + length > n:
            out.reject("datablock-length", f"CAT{cat:03d} LEN {length} at offset {pos} in a {n}-octet datagram")
            break
        block = data[pos + 3:pos + length]
        pos += length
        spec = specs.get(cat)
        if spec is None:
            out.reject("category", f"CAT{cat:03d} is not read here (034, 048)")
            continue
        name = f"cat{cat:03d}"
        try:
            records = spec.cv_uap.parse(Bits.from_bytes(block))
        except Exception as exc:  # noqa: BLE001 - the library's own checks are ValueErrors; be safe anyway
            records = ValueError(f"{type(exc).__name__}: {exc}")
        if isinstance(records, ValueError):
            reason = f"{name}-fspec" if _fspec_error(records) else f"{name}-record"
            out.reject(reason, f"CAT{cat:03d} edition {eds[cat]}: {records.args[0] if records.args else records}")
            continue
        for rec in records:
            try:
                msg = _plot(rec, out) if cat == 48 else _service(rec, out)
            except (ValueError, TypeError, AttributeError, KeyError) as exc:
                out.reject(f"{name}-record", f"CAT{cat:03d} edition {eds[cat]}: {type(exc).__name__}: {exc}")
                continue
            if msg is not None:
                out.messages.append(msg)
    return out
