"""Mission uploads of a live run: at most one in flight per vehicle, the newest order waiting.

A radio link carries one mission transfer per vehicle at a time; stacking a second would
interleave two MISSION_COUNT handshakes. So an order for a vehicle whose upload is still in
flight (or whose mission is being checked after its link came back) waits, and a newer
order replaces an older waiting one: the vehicle only ever needs the latest plan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..brain import MissionOrder

__all__ = ["UploadOutcome", "UploadScheduler"]


@dataclass(frozen=True)
class UploadOutcome:
    """A finished upload.

    Attributes
    ----------
    sysid : int
    order : MissionOrder
    items : tuple of gcs.missions.MissionItem
    info : dict
        JSON-ready: ``ok``, ``result``, ``duration_s``, ``retries``, ``verified``, ``error``.
    """

    sysid: int
    order: MissionOrder
    items: tuple
    info: dict

    @property
    def ok(self) -> bool:
        return bool(self.info.get("ok"))


class UploadScheduler:
    """Sends orders as missions, one transfer per vehicle at a time.

    Parameters
    ----------
    upload : callable
        ``upload(sysid, items) -> concurrent.futures.Future`` of a
        :class:`gcs.mavlink.TransferResult` (the hub's, with its options bound).
    items_of : callable
        ``items_of(order) -> tuple of MissionItem``.
    busy : callable, optional
        ``busy(sysid) -> bool``: the vehicle may not be sent anything now (its mission is
        being downloaded and compared after a link came back); orders wait as for an upload.
    on_sent : callable, optional
        ``on_sent(order, items)`` just before an upload starts (never for an order that
        waits).
    """

    def __init__(self, upload: Callable, items_of: Callable, *, busy: Callable[[int], bool] = lambda sysid: False,
                 on_sent: Callable | None = None) -> None:
        self._upload = upload
        self._items_of = items_of
        self._busy = busy
        self._on_sent = on_sent
        self._in_flight: dict[int, tuple] = {}   # sysid -> (future, order, items)
        self.pending: dict[int, MissionOrder] = {}
        #: sysid -> the items of the last upload the vehicle acknowledged.
        self.acknowledged: dict[int, tuple] = {}
        self.outcomes = 0

    def in_flight(self, sysid: int | None = None) -> int:
        """Uploads in flight (for one vehicle: 0 or 1)."""
        return len(self._in_flight) if sysid is None else int(sysid in self._in_flight)

    def submit(self, order: MissionOrder) -> bool:
        """Upload ``order`` now, or keep it as the vehicle's waiting order; True if sent now."""
        sysid = order.agent + 1
        if sysid in self._in_flight or self._busy(sysid):
            self.pending[sysid] = order
            return False
        items = tuple(self._items_of(order))
        # Said before the upload starts: on loopback the vehicle can take the mission and
        # report its new current item before this thread gets back from starting it, and
        # the run folder must not show the effect ahead of its cause.
        if self._on_sent is not None:
            self._on_sent(order, items)
        self._in_flight[sysid] = (self._upload(sysid, list(items)), order, items)
        return True

    def drop_pending(self, sysid: int) -> bool:
        """Forget the vehicle's waiting order (its link was lost); True if there was one."""
        return self.pending.pop(sysid, None) is not None

    def release(self, sysid: int) -> bool:
        """Send the vehicle's waiting order if nothing holds it back any more; True if sent."""
        if sysid in self.pending and sysid not in self._in_flight and not self._busy(sysid):
            return self.submit(self.pending.pop(sysid))
        return False

    def reap(self) -> list[UploadOutcome]:
        """The uploads that finished since the last call (their vehicles are free again,
        but their waiting orders are left to :meth:`release`, after the caller has seen
        the outcome)."""
        done = []
        for sysid, (fut, order, items) in list(self._in_flight.items()):
            if not fut.done():
                continue
            del self._in_flight[sysid]
            try:
                res = fut.result()
                info = {"ok": bool(res.ok), "result": res.result, "duration_s": round(res.duration_s, 3),
                        "retries": res.retries, "verified": res.verified, "error": res.error}
            except Exception as exc:   # one vehicle's failure never stops the run
                info = {"ok": False, "result": "EXCEPTION", "error": f"{type(exc).__name__}: {exc}"}
            if info["ok"]:
                self.acknowledged[sysid] = items
            self.outcomes += 1
            done.append(UploadOutcome(sysid, order, items, info))
        return done
