"""The MAVLink parameter protocol, ground-station side: fetch all, read one, set one.

Fetch (:class:`FetchParameters`)
    ``PARAM_REQUEST_LIST``, then every ``PARAM_VALUE`` the vehicle streams, kept by its
    ``param_index`` out of ``param_count``. When the stream has been quiet for ``quiet_s``
    the indices still missing are asked for one by one (``PARAM_REQUEST_READ`` by index),
    ``batch`` at a time, each at most ``max_retries`` times, as QGroundControl's parameter
    manager does after its initial load; a lost ``PARAM_REQUEST_LIST`` (nothing heard
    within ``list_s``) is re-sent up to ``list_retries`` times. The fetch ends when every
    index is in (``OK``), when the only ones left have used their retries (``PARTIAL``,
    with what arrived and the missing indices), or with ``TIMEOUT`` when the vehicle never
    answered. Nothing is retried forever: the worst case is bounded by the retry counts.
Read (:class:`ReadParameter`) and set (:class:`SetParameter`)
    One ``PARAM_REQUEST_READ`` by name, or one ``PARAM_SET``, answered by the vehicle's
    ``PARAM_VALUE`` of that name; re-sent after ``read_s`` up to ``max_retries`` times. A
    set whose echo carries another value than the one sent is ``REFUSED`` (the autopilot
    kept its value, or clamped it), with the value it has.
Bad answers
    A ``PARAM_VALUE`` with a name, type or value the ground station cannot use
    (:mod:`gcs.mavlink.param_values`), an index outside the count, or a count that changes
    during a fetch, is dropped and listed in the result's ``rejected`` with the reason; the
    rest of the fetch goes on. A count change restarts the fetch once per retry.

All run on the vehicle's ``param`` lane: one parameter operation at a time per vehicle,
beside its mission and command lanes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from ._pymavlink import mavlink
from .param_values import ParamValue, ParamValueError, bytewise_for, decode_value, encode_value, param_name
from .transaction import Transaction, VehicleIO, log

__all__ = ["FetchParameters", "ParamFetch", "ParamSetResult", "ParamTimeouts", "ReadParameter", "SetParameter",
           "parse_param_value"]

NO_INDEX = 65535   # param_index of a value sent outside a list (-1 as uint16)


@dataclass(frozen=True)
class ParamTimeouts:
    """Parameter protocol timing (wall clock).

    Parameters
    ----------
    list_s : float
        Wait for the first ``PARAM_VALUE`` after ``PARAM_REQUEST_LIST``.
    quiet_s : float
        A streaming list counts as finished after this long without a new value; then the
        missing indices are requested one by one.
    read_s : float
        Wait for the answer to a ``PARAM_REQUEST_READ`` or ``PARAM_SET``.
    batch : int
        ``PARAM_REQUEST_READ`` in flight at once while filling gaps.
    max_retries : int
        Requests of one index, and re-sends of one read or set, before giving up. At 20 %
        loss each way a round trip fails with 0.36, ten in a row with 4e-5: a fetch of 50
        vehicles, about 300 lost indices in all, completes (with 5, two of 50 vehicles
        each ended one index short at 20 % loss; measured, ``swarm-gcs bench mission``).
    list_retries : int
        Re-sends of ``PARAM_REQUEST_LIST`` before a vehicle that never answers is given up
        (6 s with the defaults; the first plan waits for the fetch). At 20 % loss all of
        4 requests were lost for one of 50 vehicles in one run; all of 6 has odds 6e-5.
    """

    list_s: float = 1.0
    quiet_s: float = 0.3
    read_s: float = 0.5
    batch: int = 10
    max_retries: int = 10
    list_retries: int = 5

    def __post_init__(self) -> None:
        if not (self.list_s > 0 and self.quiet_s > 0 and self.read_s > 0):
            raise ValueError("parameter timeouts must be > 0")
        if self.batch < 1 or self.max_retries < 0 or self.list_retries < 0:
            raise ValueError("batch must be >= 1, max_retries and list_retries >= 0")


@dataclass(frozen=True)
class ParamFetch:
    """Outcome of a full parameter fetch.

    Parameters
    ----------
    ok : bool
        Every index of the vehicle's list arrived.
    result : str
        ``OK``, ``PARTIAL`` (some indices never arrived), ``TIMEOUT`` (no answer at all),
        or ``NOT_CONNECTED`` / ``MAVLINK1_PEER`` / ``CLOSED``.
    values : Mapping[str, ParamValue]
        What arrived, by name (read-only).
    count : int
        ``param_count`` the vehicle reported (0 when it never answered).
    missing : tuple of int
        Indices that never arrived.
    rejected : tuple of str
        Values dropped, each with the reason.
    duration_s : float
    requests : int
        Messages sent: list requests plus single-index requests.
    restarts : int
        Fetches begun again because the count changed.
    error : str or None
    sysid : int
    """

    ok: bool
    result: str
    values: Mapping[str, ParamValue] = field(default_factory=lambda: MappingProxyType({}))
    count: int = 0
    missing: tuple[int, ...] = ()
    rejected: tuple[str, ...] = ()
    duration_s: float = 0.0
    requests: int = 0
    restarts: int = 0
    error: str | None = None
    sysid: int = 0

    def as_floats(self) -> dict[str, float]:
        """Name -> value."""
        return {k: v.value for k, v in self.values.items()}


@dataclass(frozen=True)
class ParamSetResult:
    """Outcome of one read or set.

    Parameters
    ----------
    ok : bool
    name : str
    result : str
        ``ACCEPTED`` (set echoed with the value sent), ``READ`` (read answered),
        ``REFUSED`` (echoed with another value), ``TIMEOUT``, ``BAD_VALUE`` (the value
        cannot be sent as that type), ``BAD_ANSWER`` (the echo could not be decoded), or
        ``NOT_CONNECTED`` / ``MAVLINK1_PEER`` / ``CLOSED``.
    value : ParamValue or None
        What the vehicle reported.
    requested : float or None
    duration_s : float
    retries : int
    error : str or None
    sysid : int
    """

    ok: bool
    name: str
    result: str
    value: ParamValue | None = None
    requested: float | None = None
    duration_s: float = 0.0
    retries: int = 0
    error: str | None = None
    sysid: int = 0


def parse_param_value(msg, *, bytewise: bool) -> ParamValue:
    """A ``PARAM_VALUE`` message as a :class:`ParamValue` (raises :class:`ParamValueError`)."""
    name = param_name(msg.param_id)
    try:
        value = decode_value(msg.param_value, msg.param_type, bytewise=bytewise)
    except ParamValueError as exc:
        raise ParamValueError(f"{name}: {exc}") from None
    index = int(msg.param_index)
    return ParamValue(name=name, value=value, param_type=int(msg.param_type),
                      index=None if index == NO_INDEX else index)


def _encode_name(name: str) -> bytes:
    return name.encode("ascii")


class _ParamTransaction(Transaction):
    lane = "param"

    def __init__(self, sysid: int, timeouts: ParamTimeouts) -> None:
        super().__init__(sysid)
        self.t = timeouts
        self.t0 = 0.0


class FetchParameters(_ParamTransaction):
    """Fetch every parameter; resolves to a :class:`ParamFetch`."""

    def __init__(self, sysid: int, *, timeouts: ParamTimeouts = ParamTimeouts()) -> None:
        super().__init__(sysid, timeouts)
        self._bytewise = False
        self._reset()
        self.requests = 0
        self.restarts = 0
        self.rejected: list[str] = []
        self._list_tries = 0

    def _reset(self) -> None:
        self.count = 0
        self.by_index: dict[int, ParamValue] = {}
        self.extra: dict[str, ParamValue] = {}        # values sent outside the list (index 65535)
        self.tries: dict[int, int] = {}               # index -> PARAM_REQUEST_READ sent
        self.outstanding: set[int] = set()
        self.filling = False

    def abandon(self, result: str, error: str) -> None:
        self.resolve(ParamFetch(ok=False, result=result, error=error, sysid=self.sysid))

    def start(self, io: VehicleIO, now: float) -> None:
        self.t0 = now
        self._bytewise = bytewise_for(io.autopilot)
        self._request_list(io, now)

    def _request_list(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_param_request_list_message(io.sysid, io.compid))
        self.requests += 1
        self._list_tries += 1
        self.deadline = now + self.t.list_s

    def _finish(self, now: float, *, error: str | None = None) -> None:
        values = {v.name: v for v in self.extra.values()}
        values.update({v.name: v for v in self.by_index.values()})
        missing = tuple(k for k in range(self.count) if k not in self.by_index)
        if self.count == 0:
            result = "TIMEOUT"
            error = error or f"no PARAM_VALUE after {self._list_tries} PARAM_REQUEST_LIST"
        elif missing:
            result = "PARTIAL"
            error = error or (f"{len(missing)} of {self.count} parameters never arrived "
                              f"(indices {_ranges(missing)}) after {self.t.max_retries} requests each")
        else:
            result = "OK"
        ok = result == "OK"
        fn = log.info if ok else log.warning
        fn("vehicle %d: parameter fetch %s: %d of %d in %.2f s (%d requests)%s", self.sysid, result,
           len(self.by_index), self.count, now - self.t0, self.requests, f": {error}" if error else "")
        self.resolve(ParamFetch(ok=ok, result=result, values=MappingProxyType(values), count=self.count,
                                missing=missing, rejected=tuple(self.rejected), duration_s=now - self.t0,
                                requests=self.requests, restarts=self.restarts, error=error, sysid=self.sysid))

    def _reject(self, why: str) -> None:
        if len(self.rejected) < 100:
            self.rejected.append(why)
        log.warning("vehicle %d: PARAM_VALUE dropped: %s", self.sysid, why)

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        try:
            pv = parse_param_value(msg, bytewise=self._bytewise)
        except ParamValueError as exc:
            self._reject(str(exc))
            return
        count = int(msg.param_count)
        if pv.index is None:
            self.extra[pv.name] = pv
            return
        if count < 1:
            self._reject(f"{pv.name}: param_count {count}")
            return
        if self.count and count != self.count:
            # The vehicle's list changed under us (a parameter enabled a feature): begin again.
            if self.restarts >= self.t.max_retries:
                self._reject(f"{pv.name}: param_count {count} after {self.count}, {self.restarts} restarts")
                return
            log.warning("vehicle %d: parameter count changed %d -> %d; fetching again", self.sysid, self.count, count)
            self.restarts += 1
            self._reset()
        if pv.index >= count:
            self._reject(f"{pv.name}: param_index {pv.index} >= param_count {count}")
            return
        self.count = count
        self.by_index[pv.index] = pv
        self.outstanding.discard(pv.index)
        if len(self.by_index) == self.count:
            self._finish(now)
            return
        if not self.filling:
            self.deadline = now + self.t.quiet_s      # the list is still streaming
        elif not self.outstanding:
            self._fill(io, now)

    def on_timer(self, io: VehicleIO, now: float) -> None:
        if now < self.deadline:
            return
        if self.count == 0:
            if self._list_tries > self.t.list_retries:
                self._finish(now)
                return
            log.warning("vehicle %d: no PARAM_VALUE; PARAM_REQUEST_LIST again (%d/%d)", self.sysid, self._list_tries,
                        self.t.list_retries)
            self._request_list(io, now)
            return
        self.filling = True
        self._fill(io, now)

    def _fill(self, io: VehicleIO, now: float) -> None:
        """Request the next batch of missing indices, or finish when none may be asked again."""
        self.outstanding.clear()
        for k in range(self.count):
            if len(self.outstanding) >= self.t.batch:
                break
            if k in self.by_index or self.tries.get(k, 0) >= self.t.max_retries:
                continue
            io.send(mavlink.MAVLink_param_request_read_message(io.sysid, io.compid, b"", k))
            self.tries[k] = self.tries.get(k, 0) + 1
            self.requests += 1
            self.outstanding.add(k)
        if not self.outstanding:
            self._finish(now)
            return
        self.deadline = now + self.t.read_s


class _OneParameter(_ParamTransaction):
    """Send one request and wait for the PARAM_VALUE of ``name``."""

    op = "read"

    def __init__(self, sysid: int, name: str, *, timeouts: ParamTimeouts) -> None:
        super().__init__(sysid, timeouts)
        self.name = param_name(name)
        self.retries = 0
        self._bytewise = False

    def _result(self, ok: bool, result: str, now: float, **kw) -> None:
        self.resolve(ParamSetResult(ok=ok, name=self.name, result=result, duration_s=now - self.t0,
                                    retries=self.retries, sysid=self.sysid, **kw))

    def abandon(self, result: str, error: str) -> None:
        self.resolve(ParamSetResult(ok=False, name=self.name, result=result, error=error, sysid=self.sysid))

    def start(self, io: VehicleIO, now: float) -> None:
        self.t0 = now
        self._bytewise = bytewise_for(io.autopilot)
        self._send(io, now)

    def _send(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_param_request_read_message(io.sysid, io.compid, _encode_name(self.name), -1))
        self.deadline = now + self.t.read_s

    def _answer(self, pv: ParamValue, now: float) -> None:
        self._result(True, "READ", now, value=pv)

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        try:
            if param_name(msg.param_id) != self.name:
                return
            pv = parse_param_value(msg, bytewise=self._bytewise)
        except ParamValueError as exc:
            self._result(False, "BAD_ANSWER", now, error=str(exc))
            return
        self._answer(pv, now)

    def on_timer(self, io: VehicleIO, now: float) -> None:
        if now < self.deadline:
            return
        if self.retries >= self.t.max_retries:
            self._result(False, "TIMEOUT", now, error=f"no PARAM_VALUE {self.name} after {self.retries + 1} "
                                                      f"{'PARAM_SET' if self.op == 'set' else 'PARAM_REQUEST_READ'}")
            return
        self.retries += 1
        self._send(io, now)


class ReadParameter(_OneParameter):
    """Read one parameter by name; resolves to a :class:`ParamSetResult` (``READ``)."""

    def __init__(self, sysid: int, name: str, *, timeouts: ParamTimeouts = ParamTimeouts()) -> None:
        super().__init__(sysid, name, timeouts=timeouts)


class SetParameter(_OneParameter):
    """Set one parameter; resolves to a :class:`ParamSetResult` (``ACCEPTED`` / ``REFUSED``).

    Parameters
    ----------
    name : str
    value : float
    param_type : int
        ``MAV_PARAM_TYPE`` the vehicle reported for it (a fetch gives it): PX4 reads an
        integer's bytes by it.
    """

    op = "set"

    def __init__(self, sysid: int, name: str, value: float, param_type: int, *,
                 timeouts: ParamTimeouts = ParamTimeouts()) -> None:
        super().__init__(sysid, name, timeouts=timeouts)
        self.value = float(value)
        self.param_type = int(param_type)
        self._wire: float | None = None

    def start(self, io: VehicleIO, now: float) -> None:
        self.t0 = now
        self._bytewise = bytewise_for(io.autopilot)
        try:
            self._wire = encode_value(self.value, self.param_type, bytewise=self._bytewise)
        except ParamValueError as exc:
            self._result(False, "BAD_VALUE", now, requested=self.value, error=f"{self.name}: {exc}")
            return
        self._send(io, now)

    def _send(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_param_set_message(io.sysid, io.compid, _encode_name(self.name), self._wire,
                                                  self.param_type))
        self.deadline = now + self.t.read_s

    def _answer(self, pv: ParamValue, now: float) -> None:
        # The echo is a float32: compare as one (0.1 sent comes back as 0.10000000149).
        same = math.isclose(pv.value, self.value, rel_tol=1e-6, abs_tol=1e-6)
        if same:
            log.info("vehicle %d: %s = %g", self.sysid, self.name, pv.value)
            self._result(True, "ACCEPTED", now, value=pv, requested=self.value)
        else:
            log.warning("vehicle %d: %s = %g refused; it stays %g", self.sysid, self.name, self.value, pv.value)
            self._result(False, "REFUSED", now, value=pv, requested=self.value,
                         error=f"the vehicle kept {self.name} = {pv.value:g}")


def _ranges(indices: tuple[int, ...]) -> str:
    """``(1, 2, 3, 7)`` -> ``'1-3, 7'`` (at most the first 10 runs)."""
    runs: list[list[int]] = []
    for k in indices:
        if runs and k == runs[-1][1] + 1:
            runs[-1][1] = k
        else:
            runs.append([k, k])
    text = ", ".join(f"{a}-{b}" if b > a else f"{a}" for a, b in runs[:10])
    return text + (", ..." if len(runs) > 10 else "")
