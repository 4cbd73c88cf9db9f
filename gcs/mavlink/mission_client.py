"""The GCS side of the MAVLink mission protocol (upload, download, clear, set current).

Upload (the vehicle paces it)
    ``MISSION_COUNT`` -> the vehicle requests each item (``MISSION_REQUEST_INT``, or the
    legacy ``MISSION_REQUEST``) and gets a ``MISSION_ITEM_INT`` for every request, in
    whatever order it asks -> ``MISSION_ACK``. Items are only ever sent in answer to a
    request, never on a timer of ours (ArduPilot answers an unrequested item with
    ``INVALID_SEQUENCE``). No answer to ``MISSION_COUNT`` within ``transfer_s``, or no
    request for ``stall_factor * transfer_s`` mid-transfer: ``MISSION_COUNT`` is sent
    again (which restarts the transfer, as QGroundControl does), after a back-off, at most
    ``max_retries`` times in a row without progress (a pass that gets further than every
    earlier one resets the count). After a restart, requests for items other than 0 are stale
    (they crossed the new ``MISSION_COUNT``) and are ignored until the vehicle asks for 0.
ACK results
    ``ACCEPTED`` ends the upload (a stale one, before every item was sent, is ignored);
    ``DENIED`` (vehicle busy, e.g. another GCS uploading) and ``OPERATION_CANCELLED``
    (the vehicle gave up) are retried with back-off; every other result
    (``NO_SPACE``, ``INVALID*``, ``UNSUPPORTED*``, ``INVALID_SEQUENCE``, ``ERROR``) is
    reported with its name and never looped.
Final ACK lost
    With ``verify``, a missing final ACK is settled by the download: if the vehicle holds
    exactly the uploaded items the upload counts as done; without it, the upload restarts.
Download
    ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT`` -> one ``MISSION_REQUEST_INT`` per item
    (``download_window`` in flight, 1 by default), each re-requested after ``item_s`` at
    most ``max_retries`` times -> ``MISSION_ACK(ACCEPTED)``. An item still missing after
    that sends ``MISSION_REQUEST_LIST`` again (a list retry) and resumes with the missing
    items only, when the count is unchanged.
After an upload in flight
    ArduPilot keeps the old current index on a new list; ``set_current`` sends
    ``MISSION_SET_CURRENT`` and waits for ``MISSION_CURRENT`` to show it.

Every message carries ``mission_type``; answers of another ``mission_type`` are ignored.
"""

from __future__ import annotations

import logging
import math
from collections import deque

from ..missions.items import MissionItem
from ._pymavlink import mavlink
from .results import CommandResult, MissionTimeouts, MissionTransferError, TransferResult, mission_result_name
from .transaction import Step, Transaction, VehicleIO, log
from .wire import WireItem, from_wire, item_message, items_match, to_wire

__all__ = ["ClearMission", "ClearStep", "DownloadMission", "DownloadStep", "SetCurrent", "SetCurrentStep",
           "UploadMission", "UploadStep", "check_items"]

ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
RETRYABLE = frozenset({mavlink.MAV_MISSION_DENIED, mavlink.MAV_MISSION_OPERATION_CANCELLED})

#: Why a vehicle says what it says, for the log line of every ACK result.
MEANING = {
    mavlink.MAV_MISSION_ACCEPTED: "accepted",
    mavlink.MAV_MISSION_ERROR: "generic error",
    mavlink.MAV_MISSION_UNSUPPORTED_FRAME: "a coordinate frame is not supported",
    mavlink.MAV_MISSION_UNSUPPORTED: "a command or the mission type is not supported",
    mavlink.MAV_MISSION_NO_SPACE: "more items than the vehicle can store",
    mavlink.MAV_MISSION_INVALID: "an item is invalid",
    mavlink.MAV_MISSION_INVALID_PARAM1: "param1 out of range",
    mavlink.MAV_MISSION_INVALID_PARAM2: "param2 out of range",
    mavlink.MAV_MISSION_INVALID_PARAM3: "param3 out of range",
    mavlink.MAV_MISSION_INVALID_PARAM4: "param4 out of range",
    mavlink.MAV_MISSION_INVALID_PARAM5_X: "x (latitude) out of range",
    mavlink.MAV_MISSION_INVALID_PARAM6_Y: "y (longitude) out of range",
    mavlink.MAV_MISSION_INVALID_PARAM7: "z (altitude) out of range",
    mavlink.MAV_MISSION_INVALID_SEQUENCE: "an item arrived out of sequence",
    mavlink.MAV_MISSION_DENIED: "the vehicle is busy (another transfer in progress?)",
    mavlink.MAV_MISSION_OPERATION_CANCELLED: "the vehicle cancelled the transfer",
}


def _meaning(code: int) -> str:
    return MEANING.get(int(code), "unknown result")


def check_items(items) -> list[MissionItem]:
    """The items as a list, checked to be numbered 0..n-1 in order (home at 0)."""
    items = list(items)
    for k, it in enumerate(items):
        if not isinstance(it, MissionItem):
            raise TypeError(f"item {k} is {type(it).__name__}, expected gcs.missions.MissionItem")
        if it.seq != k:
            raise ValueError(f"items must be numbered 0..n-1 in order; got seq {it.seq} at position {k}")
    return items


#: The three lists of the mission protocol, by ``mission_type``, for messages.
_LIST_NAMES = {mavlink.MAV_MISSION_TYPE_MISSION: "mission", mavlink.MAV_MISSION_TYPE_FENCE: "fence",
               mavlink.MAV_MISSION_TYPE_RALLY: "rally"}


def _mtype(msg) -> int:
    return int(getattr(msg, "mission_type", 0) or 0)


# ---------------------------------------------------------------------------------------
# steps
# ---------------------------------------------------------------------------------------
class UploadStep(Step):
    """Upload ``items`` (wire form); see the module docstring for the rules.

    After it finishes: ``ok``, ``result`` (a ``MAV_MISSION_RESULT`` name, ``TIMEOUT``,
    or ``NO_FINAL_ACK`` when ``settle_by_download`` and only the final ACK is missing),
    ``error``, ``retries``, ``rerequests``.
    """

    def __init__(self, items: list[WireItem], *, mission_type: int, timeouts: MissionTimeouts,
                 settle_by_download: bool = False) -> None:
        super().__init__()
        self.items = items
        self.count = len(items)
        self.mission_type = int(mission_type)
        self.t = timeouts
        self.settle_by_download = settle_by_download
        self.retries = 0
        self.rerequests = 0
        self._streak = 0
        self._best = 0
        self._count_tries = 0
        self._count_wait = timeouts.transfer_s
        self.phase = "count"
        self.restarted = False
        self.sent: set[int] = set()
        self.ok = False
        self.result = ""
        self.error: str | None = None

    def _send_count(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_mission_count_message(io.sysid, io.compid, self.count, self.mission_type))
        self.phase = "count"
        self.sent = set()
        self._count_wait = self.t.first_answer_s(self._count_tries)
        self.deadline = now + self._count_wait

    def _finish(self, ok: bool, result: str, error: str | None = None) -> None:
        self.ok, self.result, self.error = ok, result, error
        self.finished = True
        self.deadline = math.inf

    def _retry(self, io: VehicleIO, now: float, result: str, why: str, *, backoff: bool = True) -> None:
        # The budget is max_retries restarts in a row *without progress*: a pass that got
        # further than every earlier one (on a very lossy link) earns a fresh budget, so a
        # long transfer is not lost to a few rare stalls; the total stays bounded (at most
        # ``count`` such records).
        if len(self.sent) > self._best:
            self._best = len(self.sent)
            self._streak = 0
        if self._streak >= self.t.max_retries:
            log.error("vehicle %d: mission upload failed: %s; giving up after %d retries", io.sysid, why, self.retries)
            self._finish(False, result, f"{why}; gave up after {self.retries} retries")
            return
        self._streak += 1
        self.retries += 1
        # A lost answer is re-sent at once (the wait itself grew); DENIED, a cancel or a
        # stall wait a back-off first.
        delay = self.t.backoff(self._streak) if backoff else 0.0
        log.warning("vehicle %d: mission upload: %s; retry %d/%d in %.2f s", io.sysid, why, self._streak,
                    self.t.max_retries, delay)
        self.phase = "backoff"
        self.deadline = now + delay

    def start(self, io: VehicleIO, now: float) -> None:
        self._send_count(io, now)

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        t = msg.get_type()
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if _mtype(msg) != self.mission_type or self.phase == "backoff":
                return
            seq = int(msg.seq)
            if not 0 <= seq < self.count:
                log.warning("vehicle %d: requested item %d of a %d-item mission; ignored", io.sysid, seq, self.count)
                return
            if self.phase == "count" and self.restarted and seq != 0:
                return  # a request of the abandoned pass, crossing our new MISSION_COUNT
            if seq in self.sent:
                self.rerequests += 1
            self.phase = "items"
            self._count_tries = 0
            # Legacy MISSION_REQUEST is answered with MISSION_ITEM_INT too (ArduPilot, PX4 accept it).
            io.send(item_message(self.items[seq], io.sysid, io.compid, self.mission_type))
            self.sent.add(seq)
            if self.settle_by_download and len(self.sent) == self.count:
                self.deadline = now + self.t.final_ack_s
            else:
                self.deadline = now + self.t.transfer_s * self.t.stall_factor
        elif t == "MISSION_ACK":
            if _mtype(msg) != self.mission_type or self.phase == "backoff":
                return
            code = int(msg.type)
            name = mission_result_name(code)
            if code == ACCEPTED:
                if self.count and len(self.sent) < self.count:
                    log.debug("vehicle %d: ACCEPTED before all items were sent (stale); ignored", io.sysid)
                    return
                self._finish(True, name)
            elif code in RETRYABLE:
                self._retry(io, now, name, f"{name} ({_meaning(code)})")
            else:
                # NO_SPACE is the caller's to handle (a fence is cut to fit): a warning, not an error.
                level = logging.WARNING if code == mavlink.MAV_MISSION_NO_SPACE else logging.ERROR
                log.log(level, "vehicle %d: %s upload rejected: %s (%s); not retried", io.sysid,
                        _LIST_NAMES.get(self.mission_type, "mission"), name, _meaning(code))
                self._finish(False, name, _meaning(code))

    def on_timer(self, io: VehicleIO, now: float) -> None:
        if now < self.deadline:
            return
        if self.phase == "backoff":
            self.restarted = True
            self._send_count(io, now)
            return
        if self.phase == "count":
            self._count_tries += 1
            self._retry(io, now, "TIMEOUT", f"no answer to MISSION_COUNT within {self._count_wait:g} s",
                        backoff=False)
            return
        if len(self.sent) == self.count and self.settle_by_download:
            log.warning("vehicle %d: no final MISSION_ACK; checking the mission by download", io.sysid)
            self._finish(False, "NO_FINAL_ACK", "no final MISSION_ACK")
            return
        missing = sorted(set(range(self.count)) - self.sent)
        why = ("no final MISSION_ACK" if not missing else
               f"vehicle stopped requesting items ({len(missing)} of {self.count} not requested yet)")
        self._retry(io, now, "TIMEOUT", why)


class DownloadStep(Step):
    """Download the list of ``mission_type``; ``wire`` and ``items`` after success."""

    def __init__(self, *, mission_type: int, timeouts: MissionTimeouts) -> None:
        super().__init__()
        self.mission_type = int(mission_type)
        self.t = timeouts
        self.retries = 0
        self.phase = "list"
        self.count = 0
        self.wire: list[WireItem | None] = []
        self.items: list[MissionItem | None] = []
        self.pending: dict[int, float] = {}
        self.tries: dict[int, int] = {}
        self._next = 0
        self._list_retries = 0
        self._list_total = 0
        self._list_timeouts = 0
        self._list_wait = timeouts.transfer_s
        self.window = timeouts.download_window or 1
        self.ok = False
        self.result = ""
        self.error: str | None = None

    def _finish(self, ok: bool, result: str, error: str | None = None) -> None:
        self.ok, self.result, self.error = ok, result, error
        self.finished = True
        self.deadline = math.inf

    def _send_list(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_mission_request_list_message(io.sysid, io.compid, self.mission_type))
        self.phase = "list"
        self._list_wait = self.t.first_answer_s(self._list_timeouts)
        self.deadline = now + self._list_wait

    def _request(self, io: VehicleIO, seq: int, now: float) -> None:
        io.send(mavlink.MAVLink_mission_request_int_message(io.sysid, io.compid, seq, self.mission_type))
        self.pending[seq] = now + self.t.item_s

    def _fill(self, io: VehicleIO, now: float) -> None:
        while len(self.pending) < self.window and self._next < self.count:
            if self.wire[self._next] is None:
                self._request(io, self._next, now)
            self._next += 1
        self.deadline = min(self.pending.values(), default=now + self.t.transfer_s)

    def _retry_list(self, io: VehicleIO, now: float, result: str, why: str, *, backoff: bool = True) -> None:
        # In a row (reset when the vehicle answers), and at most 4x that in total, so a
        # vehicle that never serves one item cannot keep the download going forever.
        if self._list_retries >= self.t.max_retries or self._list_total >= 4 * self.t.max_retries:
            log.error("vehicle %d: mission download failed: %s", io.sysid, why)
            self._finish(False, result, why)
            return
        self._list_retries += 1
        self._list_total += 1
        self.retries += 1
        log.warning("vehicle %d: mission download: %s; retry %d/%d", io.sysid, why, self._list_retries,
                    self.t.max_retries)
        self.phase = "backoff"
        self.deadline = now + (self.t.backoff(self._list_retries) if backoff else 0.0)

    def _done(self, io: VehicleIO) -> None:
        io.send(mavlink.MAVLink_mission_ack_message(io.sysid, io.compid, ACCEPTED, self.mission_type))
        self._finish(True, mission_result_name(ACCEPTED))

    def start(self, io: VehicleIO, now: float) -> None:
        self.window = self.t.window_for(io.autopilot)
        self._send_list(io, now)

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        t = msg.get_type()
        if _mtype(msg) != self.mission_type:
            return
        if t == "MISSION_COUNT":
            if self.phase != "list":
                return  # the answer to a repeated MISSION_REQUEST_LIST
            n = int(msg.count)
            # The vehicle answered: the list budget counts failures in a row, not in total.
            self._list_retries = 0
            self._list_timeouts = 0
            if not (n == self.count and self.wire):  # a resumed download keeps what it has
                self.wire = [None] * n
                self.items = [None] * n
            self.count = n
            self._next = 0
            self.pending.clear()
            self.tries.clear()
            if self.count == 0:
                self._done(io)
                return
            self.phase = "items"
            self._fill(io, now)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self.phase != "items":
                return
            seq = int(msg.seq)
            if not 0 <= seq < self.count or self.wire[seq] is not None:
                return
            try:
                w, item = from_wire(msg)
            except ValueError as exc:
                log.error("vehicle %d: item %d cannot be read: %s", io.sysid, seq, exc)
                self._finish(False, "INVALID_ITEM", f"item {seq}: {exc}")
                return
            self.wire[seq], self.items[seq] = w, item
            self.pending.pop(seq, None)
            if all(x is not None for x in self.wire):
                self._done(io)
                return
            self._fill(io, now)
        elif t == "MISSION_ACK":
            code = int(msg.type)
            if code == ACCEPTED or self.phase == "backoff":
                return
            name = mission_result_name(code)
            if code in RETRYABLE:
                self.pending.clear()
                self._next = 0
                self._retry_list(io, now, name, f"{name} ({_meaning(code)})")
            else:
                log.error("vehicle %d: mission download refused: %s (%s)", io.sysid, name, _meaning(code))
                self._finish(False, name, _meaning(code))

    def on_timer(self, io: VehicleIO, now: float) -> None:
        if now < self.deadline:
            return
        if self.phase == "backoff":
            self._send_list(io, now)
            return
        if self.phase == "list":
            self._list_timeouts += 1
            self._retry_list(io, now, "TIMEOUT", f"no MISSION_COUNT within {self._list_wait:g} s", backoff=False)
            return
        for seq, due in sorted(self.pending.items()):
            if now < due:
                continue
            n = self.tries.get(seq, 0)
            if n >= self.t.max_retries:
                # Resume rather than fail while the list retries last: ask for the count again
                # and request only the items still missing (the vehicle's list may have changed,
                # in which case a different count starts over).
                self.pending.clear()
                self._retry_list(io, now, "TIMEOUT", f"item {seq} not received after {n} retries")
                return
            self.tries[seq] = n + 1
            self.retries += 1
            self._request(io, seq, now)
        self.deadline = min(self.pending.values(), default=now + self.t.transfer_s)


class ClearStep(Step):
    """``MISSION_CLEAR_ALL`` until ``MISSION_ACK``."""

    def __init__(self, *, mission_type: int, timeouts: MissionTimeouts) -> None:
        super().__init__()
        self.mission_type = int(mission_type)
        self.t = timeouts
        self.retries = 0
        self.phase = "wait"
        self.ok = False
        self.result = ""
        self.error: str | None = None

    def _send(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_mission_clear_all_message(io.sysid, io.compid, self.mission_type))
        self.phase = "wait"
        self.deadline = now + self.t.transfer_s

    def _finish(self, ok, result, error=None) -> None:
        self.ok, self.result, self.error = ok, result, error
        self.finished = True
        self.deadline = math.inf

    def _retry(self, io, now, result, why) -> None:
        if self.retries >= self.t.max_retries:
            log.error("vehicle %d: mission clear failed: %s", io.sysid, why)
            self._finish(False, result, why)
            return
        self.retries += 1
        log.warning("vehicle %d: mission clear: %s; retry %d/%d", io.sysid, why, self.retries, self.t.max_retries)
        self.phase = "backoff"
        self.deadline = now + self.t.backoff(self.retries)

    def start(self, io, now) -> None:
        self._send(io, now)

    def on_message(self, io, msg, now) -> None:
        if msg.get_type() != "MISSION_ACK" or self.phase != "wait":
            return
        mt = _mtype(msg)
        if mt != self.mission_type and not (self.mission_type == mavlink.MAV_MISSION_TYPE_ALL):
            return
        code = int(msg.type)
        name = mission_result_name(code)
        if code == ACCEPTED:
            self._finish(True, name)
        elif code in RETRYABLE:
            self._retry(io, now, name, f"{name} ({_meaning(code)})")
        else:
            log.error("vehicle %d: mission clear refused: %s (%s)", io.sysid, name, _meaning(code))
            self._finish(False, name, _meaning(code))

    def on_timer(self, io, now) -> None:
        if now < self.deadline:
            return
        if self.phase == "backoff":
            self._send(io, now)
        else:
            self._retry(io, now, "TIMEOUT", f"no MISSION_ACK within {self.t.transfer_s:g} s")


class SetCurrentStep(Step):
    """``MISSION_SET_CURRENT`` until ``MISSION_CURRENT`` reports ``seq``."""

    def __init__(self, seq: int, *, timeouts: MissionTimeouts) -> None:
        super().__init__()
        self.seq = int(seq)
        self.t = timeouts
        self.retries = 0
        self.ok = False
        self.result = ""
        self.error: str | None = None
        self.last_seen: int | None = None

    def _send(self, io, now) -> None:
        io.send(mavlink.MAVLink_mission_set_current_message(io.sysid, io.compid, self.seq))
        self.deadline = now + self.t.transfer_s

    def start(self, io, now) -> None:
        self._send(io, now)

    def on_message(self, io, msg, now) -> None:
        if msg.get_type() != "MISSION_CURRENT":
            return
        self.last_seen = int(msg.seq)
        if self.last_seen == self.seq:
            self.ok, self.result = True, "MISSION_CURRENT"
            self.finished = True
            self.deadline = math.inf

    def on_timer(self, io, now) -> None:
        if now < self.deadline:
            return
        if self.retries >= self.t.max_retries:
            why = (f"vehicle still reports item {self.last_seen}" if self.last_seen is not None
                   else "no MISSION_CURRENT")
            log.error("vehicle %d: set current item %d failed: %s", io.sysid, self.seq, why)
            self.ok, self.result, self.error = False, "TIMEOUT", why
            self.finished = True
            self.deadline = math.inf
            return
        self.retries += 1
        self._send(io, now)


# ---------------------------------------------------------------------------------------
# transactions (one future each)
# ---------------------------------------------------------------------------------------
class UploadMission(Transaction):
    """Upload, then optionally set the current item and verify by download.

    Resolves to a :class:`TransferResult`.
    """

    def __init__(self, sysid: int, items, *, set_current: int | None = None, verify: bool = False,
                 mission_type: int = 0, timeouts: MissionTimeouts = MissionTimeouts()) -> None:
        super().__init__(sysid)
        self.items = check_items(items)
        if set_current is not None and not 0 <= int(set_current) < max(1, len(self.items)):
            raise ValueError(f"set_current={set_current} outside the {len(self.items)}-item mission")
        self.wire = [to_wire(i) for i in self.items]
        self.set_current = None if set_current is None else int(set_current)
        self.verify = bool(verify)
        self.mission_type = int(mission_type)
        self.t = timeouts
        self.step: Step | None = None
        self.t0 = 0.0
        self.retries = 0
        self.rerequests = 0
        self.verified: bool | None = None
        self.upload_result = ""
        self.verify_tries = 0
        self.upload_end: float | None = None
        self.plan: deque[str] = deque()

    def next_deadline(self) -> float:
        return self.step.deadline if self.step is not None and not self.finished else math.inf

    def _result(self, ok: bool, result: str, now: float, error: str | None = None) -> TransferResult:
        return TransferResult(ok=ok, result=result, duration_s=now - self.t0, retries=self.retries,
                              verified=self.verified, error=error, sysid=self.sysid, operation="upload",
                              count=len(self.items), rerequests=self.rerequests,
                              upload_s=None if self.upload_end is None else self.upload_end - self.t0)

    def abandon(self, result: str, error: str) -> None:
        self.resolve(TransferResult(ok=False, result=result, duration_s=0.0, retries=self.retries, error=error,
                                    sysid=self.sysid, operation="upload", count=len(self.items)))

    def start(self, io: VehicleIO, now: float) -> None:
        self.t0 = now
        self.step = UploadStep(self.wire, mission_type=self.mission_type, timeouts=self.t,
                               settle_by_download=self.verify)
        self.step.start(io, now)

    def on_message(self, io, msg, now) -> None:
        self.step.on_message(io, msg, now)
        self._advance(io, now)

    def on_timer(self, io, now) -> None:
        self.step.on_timer(io, now)
        self._advance(io, now)

    def _begin(self, io, now, name: str) -> None:
        if name == "set_current":
            self.step = SetCurrentStep(self.set_current, timeouts=self.t)
        else:
            self.step = DownloadStep(mission_type=self.mission_type, timeouts=self.t)
        self.step.start(io, now)

    def _advance(self, io: VehicleIO, now: float) -> None:
        while self.step.finished and not self.finished:
            s = self.step
            self.retries += s.retries
            if isinstance(s, UploadStep):
                self.rerequests += s.rerequests
                self.upload_result = s.result
                self.upload_end = now
                if s.ok:
                    log.info("vehicle %d: mission of %d items accepted in %.2f s (%d retries, %d re-requests)",
                             self.sysid, len(self.items), now - self.t0, s.retries, s.rerequests)
                    self.plan = deque(x for x, on in (("set_current", self.set_current is not None),
                                                      ("verify", self.verify)) if on)
                elif s.result == "NO_FINAL_ACK":
                    self.plan = deque(x for x, on in (("verify", True),
                                                      ("set_current", self.set_current is not None)) if on)
                else:
                    self.resolve(self._result(False, s.result, now, s.error))
                    return
            elif isinstance(s, SetCurrentStep):
                if not s.ok:
                    self.resolve(self._result(False, "SET_CURRENT_FAILED", now,
                                              f"set current item {self.set_current}: {s.error}"))
                    return
                log.info("vehicle %d: current mission item set to %d", self.sysid, self.set_current)
            elif isinstance(s, DownloadStep):
                self.verify_tries += 1
                if not s.ok:
                    if s.result == "TIMEOUT" and self.verify_tries < self.t.verify_attempts:
                        log.warning("vehicle %d: verify download timed out; downloading again", self.sysid)
                        self._begin(io, now, "verify")
                        continue
                    self.verified = False
                    self.resolve(self._result(False, "VERIFY_FAILED", now, f"verify download: {s.error}"))
                    return
                # ArduPilot rewrites a mission's item 0 (home); a fence or rally list has no home.
                diff = items_match(self.wire, s.wire,
                                   skip_home=io.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
                                   and self.mission_type == mavlink.MAV_MISSION_TYPE_MISSION)
                if diff is not None and self.upload_result == "NO_FINAL_ACK" and self.retries < self.t.max_retries:
                    # The upload did not complete on the vehicle after all: upload again.
                    log.warning("vehicle %d: no final ACK and the vehicle lacks the mission (%s); uploading again",
                                self.sysid, diff)
                    self.retries += 1
                    self.verify_tries = 0
                    self.step = UploadStep(self.wire, mission_type=self.mission_type, timeouts=self.t,
                                           settle_by_download=True)
                    self.step.start(io, now)
                    continue
                self.verified = diff is None
                if diff is not None:
                    log.error("vehicle %d: mission verify failed: %s", self.sysid, diff)
                    self.resolve(self._result(False, "VERIFY_MISMATCH", now, diff))
                    return
                log.info("vehicle %d: mission verified by download (%d items)", self.sysid, len(self.items))
            if not self.plan:
                self.resolve(self._result(True, self.upload_result, now))
                return
            self._begin(io, now, self.plan.popleft())


class DownloadMission(Transaction):
    """Resolves to ``list[MissionItem]``; a failure raises :class:`MissionTransferError`."""

    def __init__(self, sysid: int, *, mission_type: int = 0, timeouts: MissionTimeouts = MissionTimeouts()) -> None:
        super().__init__(sysid)
        self.step = DownloadStep(mission_type=mission_type, timeouts=timeouts)
        self.t0 = 0.0

    def next_deadline(self) -> float:
        return self.step.deadline

    def _fail(self, result: str, error: str | None, duration: float) -> None:
        self.reject(MissionTransferError(TransferResult(ok=False, result=result, duration_s=duration,
                                                        retries=self.step.retries, error=error, sysid=self.sysid,
                                                        operation="download", count=self.step.count)))

    def abandon(self, result: str, error: str) -> None:
        self._fail(result, error, 0.0)

    def start(self, io, now) -> None:
        self.t0 = now
        self.step.start(io, now)

    def _check(self, now) -> None:
        s = self.step
        if not s.finished:
            return
        if s.ok:
            self.resolve(list(s.items))
        else:
            self._fail(s.result, s.error, now - self.t0)

    def on_message(self, io, msg, now) -> None:
        self.step.on_message(io, msg, now)
        self._check(now)

    def on_timer(self, io, now) -> None:
        self.step.on_timer(io, now)
        self._check(now)


class ClearMission(Transaction):
    """Resolves to a :class:`TransferResult` (``operation="clear"``)."""

    def __init__(self, sysid: int, *, mission_type: int = 0, timeouts: MissionTimeouts = MissionTimeouts()) -> None:
        super().__init__(sysid)
        self.step = ClearStep(mission_type=mission_type, timeouts=timeouts)
        self.t0 = 0.0

    def next_deadline(self) -> float:
        return self.step.deadline

    def abandon(self, result: str, error: str) -> None:
        self.resolve(TransferResult(ok=False, result=result, duration_s=0.0, retries=0, error=error,
                                    sysid=self.sysid, operation="clear"))

    def start(self, io, now) -> None:
        self.t0 = now
        self.step.start(io, now)

    def _check(self, now) -> None:
        s = self.step
        if s.finished:
            if s.ok:
                log.info("vehicle %d: mission cleared", self.sysid)
            self.resolve(TransferResult(ok=s.ok, result=s.result, duration_s=now - self.t0, retries=s.retries,
                                        error=s.error, sysid=self.sysid, operation="clear"))

    def on_message(self, io, msg, now) -> None:
        self.step.on_message(io, msg, now)
        self._check(now)

    def on_timer(self, io, now) -> None:
        self.step.on_timer(io, now)
        self._check(now)


class SetCurrent(Transaction):
    """Resolves to a :class:`CommandResult` (``command="MISSION_SET_CURRENT"``)."""

    def __init__(self, sysid: int, seq: int, *, timeouts: MissionTimeouts = MissionTimeouts()) -> None:
        super().__init__(sysid)
        if int(seq) < 0:
            raise ValueError("seq must be >= 0")
        self.step = SetCurrentStep(seq, timeouts=timeouts)
        self.t0 = 0.0

    def next_deadline(self) -> float:
        return self.step.deadline

    def abandon(self, result: str, error: str) -> None:
        self.resolve(CommandResult(ok=False, command="MISSION_SET_CURRENT", result=result, duration_s=0.0,
                                   retries=0, error=error, sysid=self.sysid))

    def start(self, io, now) -> None:
        self.t0 = now
        self.step.start(io, now)

    def _check(self, now) -> None:
        s = self.step
        if s.finished:
            self.resolve(CommandResult(ok=s.ok, command="MISSION_SET_CURRENT", result=s.result,
                                       duration_s=now - self.t0, retries=s.retries, error=s.error, sysid=self.sysid))

    def on_message(self, io, msg, now) -> None:
        self.step.on_message(io, msg, now)
        self._check(now)

    def on_timer(self, io, now) -> None:
        self.step.on_timer(io, now)
        self._check(now)
