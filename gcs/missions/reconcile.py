"""Reconcile what a vehicle flies with what the ground station believes it sent.

Whenever the ground station may have lost track of a vehicle's mission (its link came back
after an outage; the ground station itself restarted; the autopilot rebooted), it
downloads the mission and reads the current item before deciding anything: a vehicle that
still flies the plan is left alone (no upload storm after a link outage), one whose
mission differs is planned again.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass

from ..mavlink.wire import items_match, to_wire
from .items import MissionItem

__all__ = ["MissionCheck", "Reconciler", "compare_missions"]


def compare_missions(sent: Sequence[MissionItem] | None, onboard: Sequence[MissionItem]) -> str | None:
    """``None`` when the vehicle's mission equals the one sent, else what differs.

    Home (item 0) is not compared: ArduPilot replaces it with its own home position.
    ``sent=None`` (nothing sent yet by this ground station) matches nothing.
    """
    if sent is None:
        return f"no mission was sent to it; it has {len(onboard)} items"
    return items_match([to_wire(i) for i in sent], [to_wire(i) for i in onboard], skip_home=True)


@dataclass(frozen=True)
class MissionCheck:
    """Outcome of one reconciliation.

    Parameters
    ----------
    sysid : int
    intact : bool
        The downloaded mission equals the last one sent.
    detail : str
        What differs, or why the download failed ("" when intact).
    onboard : tuple of MissionItem
        The mission on the vehicle (empty when the download failed).
    current_seq : int or None
        ``MISSION_CURRENT`` of the vehicle when the download finished.
    """

    sysid: int
    intact: bool
    detail: str
    onboard: tuple[MissionItem, ...]
    current_seq: int | None


class Reconciler:
    """Downloads in flight, one per vehicle, and the checks they give.

    Parameters
    ----------
    download : callable
        ``download(sysid) -> Future[list[MissionItem]]`` (``MavlinkHub.download_mission``).
    current_seq : callable
        ``current_seq(sysid) -> int | None`` (the hub's last ``MISSION_CURRENT``).
    """

    def __init__(self, download: Callable[[int], Future], current_seq: Callable[[int], int | None]) -> None:
        self._download = download
        self._current_seq = current_seq
        self._in_flight: dict[int, tuple[Future, tuple[MissionItem, ...] | None]] = {}

    def __contains__(self, sysid: int) -> bool:
        return sysid in self._in_flight

    def start(self, sysid: int, sent: Sequence[MissionItem] | None) -> None:
        """Download ``sysid``'s mission to compare it with ``sent`` (a check already
        running for it is replaced: the newer outage is the one that matters)."""
        self._in_flight[sysid] = (self._download(sysid), None if sent is None else tuple(sent))

    def cancel(self, sysid: int) -> None:
        self._in_flight.pop(sysid, None)

    def done(self) -> list[MissionCheck]:
        """The checks whose download finished (successfully or not) since the last call."""
        out = []
        for sysid, (fut, sent) in list(self._in_flight.items()):
            if not fut.done():
                continue
            del self._in_flight[sysid]
            try:
                onboard = tuple(fut.result())
            except Exception as exc:  # a failed download is a result too: the mission is unknown
                out.append(MissionCheck(sysid, False, f"download failed: {type(exc).__name__}: {exc}", (),
                                        self._current_seq(sysid)))
                continue
            diff = compare_missions(sent, onboard)
            out.append(MissionCheck(sysid, diff is None, diff or "", onboard, self._current_seq(sysid)))
        return out
