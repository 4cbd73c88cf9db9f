"""The ground station's parameter client against a scripted vehicle on loopback.

The fake vehicle serves a parameter table as an autopilot does (a paced list on
PARAM_REQUEST_LIST, one value per PARAM_REQUEST_READ, an echo per PARAM_SET) and can be
told to lose given answers, never answer some indices, send values it should not, or
change its count mid-list.
"""

from __future__ import annotations

import math
import struct
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.mavlink import MavlinkHub, ParamTimeouts, ParamValueError
from gcs.mavlink.param_values import INTEGER_TYPES, decode_value, encode_value

from gcsmav_fakes import FakeVehicle, m
from gcsmav_helpers import free_port_base, wait_until

FAST = ParamTimeouts(list_s=0.3, quiet_s=0.1, read_s=0.1, batch=4, max_retries=3, list_retries=2)

TABLE = [("AIRSPEED_CRUISE", 22.5, m.MAV_PARAM_TYPE_REAL32), ("BATT_CAPACITY", 3300.0, m.MAV_PARAM_TYPE_INT32),
         ("FENCE_ACTION", 1.0, m.MAV_PARAM_TYPE_INT8), ("ROLL_LIMIT_DEG", 40.0, m.MAV_PARAM_TYPE_REAL32),
         ("RTL_ALTITUDE", 100.0, m.MAV_PARAM_TYPE_REAL32), ("SYSID_THISMAV", 7.0, m.MAV_PARAM_TYPE_INT16),
         ("WP_LOITER_RAD", -90.0, m.MAV_PARAM_TYPE_INT16), ("WP_RADIUS", 60.0, m.MAV_PARAM_TYPE_INT16)]


class ParamVehicle(FakeVehicle):
    """A fake vehicle with a parameter table.

    Parameters
    ----------
    table : list of (name, value, type)
    lose_list : set of int
        Indices left out of every list transfer.
    lose_reads : dict index -> times
        Ignore that many PARAM_REQUEST_READs of the index first.
    never : set of int
        Indices never sent at all (list or read).
    raw : dict index -> (name bytes, float, type)
        Send this PARAM_VALUE for the index instead of the table's.
    list_silent : int
        Ignore the first that many PARAM_REQUEST_LISTs.
    refuse : set of str
        PARAM_SET of these echoes the unchanged value.
    grow_after : int or None
        After sending that many list values, the count grows by one (a new parameter).
    """

    def __init__(self, port, *, table=TABLE, lose_list=(), lose_reads=None, never=(), raw=None, list_silent=0,
                 refuse=(), grow_after=None, **kw) -> None:
        super().__init__(port, **kw)
        self.table = [list(r) for r in table]
        self.lose_list = set(lose_list)
        self.lose_reads = dict(lose_reads or {})
        self.never = set(never)
        self.raw = dict(raw or {})
        self.list_silent = list_silent
        self.refuse = set(refuse)
        self.grow_after = grow_after
        self.lists = 0

    def _value(self, k: int) -> None:
        if k in self.never:
            return
        count = len(self.table)
        if k in self.raw:
            name, value, ptype = self.raw[k]
        else:
            name, value, ptype = self.table[k]
            name = name.encode()
        self.send(m.MAVLink_param_value_message(name, value, ptype, count, k))

    def handle(self, msg) -> None:
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            self.lists += 1
            if self.lists <= self.list_silent:
                return
            sent = 0
            for k in range(len(self.table)):
                if k in self.lose_list:
                    continue
                self._value(k)
                sent += 1
                if self.grow_after is not None and sent == self.grow_after:
                    self.grow_after = None
                    self.table.append(["ZZ_NEW", 1.0, m.MAV_PARAM_TYPE_INT8])
                time.sleep(0.001)   # paced, as an autopilot sends its list
        elif t == "PARAM_REQUEST_READ":
            k = int(msg.param_index)
            if k < 0:
                names = [r[0] for r in self.table]
                if msg.param_id not in names:
                    return
                k = names.index(msg.param_id)
            if not 0 <= k < len(self.table):
                return
            if self.lose_reads.get(k, 0) > 0:
                self.lose_reads[k] -= 1
                return
            self._value(k)
        elif t == "PARAM_SET":
            names = [r[0] for r in self.table]
            if msg.param_id not in names:
                return
            k = names.index(msg.param_id)
            if msg.param_id not in self.refuse:
                self.table[k][1] = float(msg.param_value)
            self._value(k)
        else:
            super().handle(msg)


def _run(fake_kw=None, timeouts=FAST, sysid=7):
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], param_timeouts=timeouts) as hub, \
            ParamVehicle(port, sysid=sysid, **(fake_kw or {})) as fake:
        assert sysid in hub.wait_for_vehicles([sysid], timeout_s=3.0)
        r = hub.fetch_parameters(sysid).result(timeout=20.0)
        return r, fake, hub.parameters(sysid)


def test_fetch_gets_every_parameter_with_its_type_and_fills_the_cache():
    r, fake, cache = _run()
    assert r.ok and r.result == "OK" and r.count == len(TABLE) and r.missing == () and r.rejected == ()
    assert r.as_floats() == {n: v for n, v, _ in TABLE}
    assert {n: p.param_type for n, p in r.values.items()} == {n: t for n, _, t in TABLE}
    assert sorted(p.index for p in r.values.values()) == list(range(len(TABLE)))
    assert r.requests == 1 and fake.lists == 1
    assert {n: p.value for n, p in cache.items()} == r.as_floats()


def test_indices_lost_from_the_list_are_requested_one_by_one():
    r, fake, _ = _run(dict(lose_list={1, 4, 5, 6}, lose_reads={4: 2}))
    assert r.ok and r.as_floats() == {n: v for n, v, _ in TABLE}
    reads = [x for _, x in fake.of_type("PARAM_REQUEST_READ")]
    asked = sorted(x.param_index for x in reads)
    # 1, 5, 6 once; 4 three times (two answers lost); nothing already in asked again.
    assert asked == [1, 4, 4, 4, 5, 6]
    assert r.requests == 1 + len(asked)


def test_a_lost_list_request_is_sent_again():
    r, fake, _ = _run(dict(list_silent=2))
    assert r.ok and fake.lists == 3 and r.requests == 3


def test_a_vehicle_that_never_answers_times_out_after_the_retries():
    t0 = time.monotonic()
    r, fake, _ = _run(dict(list_silent=99))
    took = time.monotonic() - t0
    assert not r.ok and r.result == "TIMEOUT" and r.count == 0
    assert fake.lists == FAST.list_retries + 1 and "PARAM_REQUEST_LIST" in r.error
    assert took < 10.0


def test_indices_never_answered_end_in_a_partial_fetch_with_what_arrived():
    r, fake, _ = _run(dict(never={2, 3}))
    assert not r.ok and r.result == "PARTIAL" and r.missing == (2, 3) and "2-3" in r.error
    assert r.as_floats() == {n: v for k, (n, v, _) in enumerate(TABLE) if k not in (2, 3)}
    reads = sorted(x.param_index for _, x in fake.of_type("PARAM_REQUEST_READ"))
    assert reads == [2] * FAST.max_retries + [3] * FAST.max_retries    # bounded, not forever


@pytest.mark.parametrize("raw,why", [
    ((b"WP_RADIUS", 60.5, m.MAV_PARAM_TYPE_INT16), "not a MAV_PARAM_TYPE_INT16"),
    ((b"WP_RADIUS", 60.0, m.MAV_PARAM_TYPE_REAL64), "cannot be carried"),
    ((b"WP_RADIUS", 60.0, 42), "not a MAV_PARAM_TYPE"),
    ((b"WP_RADIUS", 70000.0, m.MAV_PARAM_TYPE_INT16), "not a MAV_PARAM_TYPE_INT16"),
    ((b"\xff\xfeRADIUS", 60.0, m.MAV_PARAM_TYPE_INT16), "not ASCII"),
])
def test_a_value_of_a_type_it_should_not_have_is_dropped_with_the_reason(raw, why):
    k = 7
    r, fake, cache = _run(dict(raw={k: raw}))
    assert not r.ok and r.result == "PARTIAL" and r.missing == (k,)
    assert any(why in text for text in r.rejected), r.rejected
    assert "WP_RADIUS" not in r.values and "WP_RADIUS" not in cache
    assert len(r.values) == len(TABLE) - 1          # the rest of the list is kept


def test_a_count_that_changes_mid_list_restarts_the_fetch():
    r, fake, _ = _run(dict(grow_after=3))
    assert r.ok and r.restarts == 1 and r.count == len(TABLE) + 1 and r.values["ZZ_NEW"].value == 1.0


def test_set_is_echoed_and_the_cache_follows():
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], param_timeouts=FAST) as hub, ParamVehicle(port) as fake:
        hub.wait_for_vehicles([7], timeout_s=3.0)
        before = hub.set_parameter(7, "WP_RADIUS", 75).result(timeout=5.0)
        assert not before.ok and before.result == "UNKNOWN_TYPE"      # not fetched: nothing sent
        assert not fake.of_type("PARAM_SET")
        assert hub.fetch_parameters(7).result(timeout=10.0).ok
        r = hub.set_parameter(7, "WP_RADIUS", 75).result(timeout=5.0)
        assert r.ok and r.result == "ACCEPTED" and r.value.value == 75.0
        sets = [x for _, x in fake.of_type("PARAM_SET")]
        assert len(sets) == 1 and sets[0].param_type == m.MAV_PARAM_TYPE_INT16 and sets[0].param_value == 75.0
        assert hub.parameters(7)["WP_RADIUS"].value == 75.0
        bad = hub.set_parameter(7, "WP_RADIUS", 75.5).result(timeout=5.0)
        assert not bad.ok and bad.result == "BAD_VALUE" and "INT16" in bad.error and len(fake.of_type("PARAM_SET")) == 1
        read = hub.read_parameter(7, "ROLL_LIMIT_DEG").result(timeout=5.0)
        assert read.ok and read.value.value == 40.0 and read.value.index == 3


def test_a_refused_set_reports_the_value_the_vehicle_kept():
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], param_timeouts=FAST) as hub, \
            ParamVehicle(port, refuse={"ROLL_LIMIT_DEG"}):
        hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.set_parameter(7, "ROLL_LIMIT_DEG", 80.0, param_type=m.MAV_PARAM_TYPE_REAL32).result(timeout=5.0)
        assert not r.ok and r.result == "REFUSED" and r.value.value == 40.0 and "40" in r.error


def test_a_set_never_echoed_times_out_after_the_retries():
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], param_timeouts=FAST) as hub, ParamVehicle(port) as fake:
        hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.set_parameter(7, "NO_SUCH_PARAM", 1.0, param_type=m.MAV_PARAM_TYPE_INT8).result(timeout=5.0)
        assert not r.ok and r.result == "TIMEOUT" and r.retries == FAST.max_retries
        assert wait_until(lambda: len(fake.of_type("PARAM_SET")) == FAST.max_retries + 1, timeout_s=2.0)


def test_px4_integers_are_read_and_written_bytewise():
    # PX4 sends an INT32's four bytes in the float field: 60 arrives as the float 8.4e-44.
    wire = struct.unpack("<f", struct.pack("<i", 60))[0]
    table = [("NAV_ACC_RAD", 60.0, m.MAV_PARAM_TYPE_REAL32), ("SYS_AUTOSTART", wire, m.MAV_PARAM_TYPE_INT32)]
    r, _, _ = _run(dict(table=table, autopilot=m.MAV_AUTOPILOT_PX4))
    assert r.ok and r.as_floats() == {"NAV_ACC_RAD": 60.0, "SYS_AUTOSTART": 60.0}


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(INTEGER_TYPES)), st.data())
def test_integer_values_survive_both_encodings(ptype, data):
    _, lo, hi = INTEGER_TYPES[ptype]
    if ptype in (m.MAV_PARAM_TYPE_INT32, m.MAV_PARAM_TYPE_UINT32):
        hi_c = min(hi, 2 ** 24)          # a C cast to float32 is exact only up to 2^24
        lo_c = max(lo, -2 ** 24)
    else:
        lo_c, hi_c = lo, hi
    v = data.draw(st.integers(lo_c, hi_c))
    assert decode_value(encode_value(v, ptype, bytewise=False), ptype, bytewise=False) == v
    w = data.draw(st.integers(lo, hi))
    wire = encode_value(w, ptype, bytewise=True)
    # Through float32 as on the wire (pymavlink packs "<f").
    wire32 = struct.unpack("<f", struct.pack("<f", wire))[0] if math.isfinite(wire) else wire
    if math.isfinite(wire):
        assert decode_value(wire32, ptype, bytewise=True) == w


def test_values_that_cannot_be_sent_are_refused_before_sending():
    with pytest.raises(ParamValueError, match="not a MAV_PARAM_TYPE_INT8"):
        encode_value(200, m.MAV_PARAM_TYPE_INT8, bytewise=False)
    with pytest.raises(ParamValueError, match="not finite"):
        encode_value(math.nan, m.MAV_PARAM_TYPE_REAL32, bytewise=False)
    with pytest.raises(ParamValueError, match="cannot send"):
        encode_value(1, m.MAV_PARAM_TYPE_REAL64, bytewise=False)
