"""The live run's parts, each alone: the upload scheduler, the feed clock, the run-folder
writer's trimming of a line cut by a kill, and the ``events.jsonl`` records both runs share."""

from __future__ import annotations

import json
from concurrent.futures import Future
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.brain import MissionOrder, ReplanRecord
from gcs.live import FeedClock, LiveOptions, UploadScheduler
from gcs.runfolder import RunRecorder, mission_event, read_jsonl, replan_event, trim_partial_line


def _order(agent: int, plan: int) -> MissionOrder:
    return MissionOrder(agent=agent, t=float(plan), waypoints=np.array([[0.0, 0.0], [10.0 * plan, 5.0]]),
                        target_id=plan, reason=f"plan {plan}", plan_index=plan)


class _FakeHub:
    """Uploads that finish when the test says so."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, list]] = []
        self.futures: list[Future] = []

    def upload(self, sysid, items):
        fut: Future = Future()
        self.calls.append((sysid, items))
        self.futures.append(fut)
        return fut

    def finish(self, k: int, *, ok: bool = True) -> None:
        self.futures[k].set_result(SimpleNamespace(ok=ok, result="ACCEPTED" if ok else "TIMEOUT", duration_s=0.1,
                                                   retries=0, verified=None, error=None))


def _scheduler(hub, busy=()):
    sent = []
    sched = UploadScheduler(hub.upload, lambda o: (o.plan_index,), busy=lambda s: s in busy,
                            on_sent=lambda o, items: sent.append((o.agent + 1, o.plan_index)))
    return sched, sent


def test_one_upload_in_flight_per_vehicle_and_the_newest_waiting_order_replaces_older_ones():
    hub = _FakeHub()
    sched, sent = _scheduler(hub)
    assert sched.submit(_order(0, 1)) is True
    assert sched.submit(_order(0, 2)) is False           # vehicle 1 busy: waits
    assert sched.submit(_order(0, 3)) is False           # replaces plan 2
    assert sched.submit(_order(1, 1)) is True            # another vehicle is independent
    assert [c[0] for c in hub.calls] == [1, 2] and sched.in_flight() == 2 and sched.in_flight(1) == 1
    assert sched.pending[1].plan_index == 3
    assert sched.reap() == []                            # nothing finished yet
    hub.finish(0)
    (done,) = sched.reap()
    assert done.sysid == 1 and done.ok and done.order.plan_index == 1 and sched.acknowledged[1] == (1,)
    assert sched.release(1) is True                      # plan 3 goes out; plan 2 never does
    assert sent == [(1, 1), (2, 1), (1, 3)]
    assert [items for _, items in hub.calls] == [[1], [1], [3]]


def test_a_failed_upload_is_reported_and_not_acknowledged():
    hub = _FakeHub()
    sched, _ = _scheduler(hub)
    sched.submit(_order(0, 1))
    hub.finish(0, ok=False)
    (done,) = sched.reap()
    assert not done.ok and done.info["result"] == "TIMEOUT" and 1 not in sched.acknowledged
    hub2 = _FakeHub()
    sched2, _ = _scheduler(hub2)
    sched2.submit(_order(0, 1))
    hub2.futures[0].set_exception(OSError("link down"))
    (boom,) = sched2.reap()
    assert not boom.ok and boom.info["result"] == "EXCEPTION" and "link down" in boom.info["error"]


def test_a_vehicle_being_reconciled_gets_nothing_until_released():
    hub = _FakeHub()
    busy = {1}
    sched, _ = _scheduler(hub, busy=busy)
    assert sched.submit(_order(0, 4)) is False and hub.calls == []
    assert sched.release(1) is False                     # still busy
    busy.clear()
    assert sched.release(1) is True and hub.calls[0][0] == 1
    assert sched.drop_pending(1) is False                # nothing waiting any more
    sched.submit(_order(0, 5))
    assert sched.drop_pending(1) is True and sched.pending == {}


def test_feed_clock_maps_wall_time_onto_feed_time_at_the_measured_rate():
    clock = FeedClock()
    assert clock.now(100.0) == 0.0 and clock.rate == 1.0
    for k in range(5):   # 5 feed seconds per wall second
        clock.on_scan(5.0 * k, 100.0 + k)
    assert clock.rate == pytest.approx(5.0)
    assert clock.now(104.5) == pytest.approx(20.0 + 2.5)
    assert clock.now(103.5) == pytest.approx(20.0 - 2.5)   # a report heard before the last scan
    # A stalled feed: extrapolation stops 2 wall seconds past the last scan.
    assert clock.now(200.0) == pytest.approx(20.0 + 2.0 * 5.0)
    with pytest.raises(ValueError):
        FeedClock(history=1)


def test_live_options_refuse_nonsense_with_the_name_of_the_setting(tmp_path):
    for kw, name in (({"wall_timeout_s": 0.0}, "wall_timeout_s"), ({"discover_s": -1.0}, "discover_s"),
                     ({"duration_s": float("nan")}, "duration_s"), ({"feed_format": "xml"}, "feed_format")):
        with pytest.raises(ValueError, match=name):
            LiveOptions(connect=("udpin:127.0.0.1:1",), out=tmp_path, **kw)


def test_a_line_cut_by_a_kill_is_trimmed_before_anything_is_appended(tmp_path):
    (tmp_path / "events.jsonl").write_bytes(b'{"kind": "a"}\n{"kind": "b", "cut')
    (tmp_path / "feed.jsonl").write_bytes(b'{"seq": 1}\n')
    assert trim_partial_line(tmp_path / "feed.jsonl") == 0     # complete: untouched
    rec = RunRecorder(tmp_path, wall=lambda: 12.5)
    rec.event("c", x=np.float64(1.5), v=np.arange(2))
    rec.scan(b'{"seq": 2,\n "t": 2}')
    rec.close()
    raw = (tmp_path / "events.jsonl").read_bytes()
    assert raw == b'{"kind": "a"}\n{"kind": "c", "wall": 12.5, "x": 1.5, "v": [0, 1]}\n'
    assert (tmp_path / "feed.jsonl").read_bytes() == b'{"seq": 1}\n{"seq": 2,  "t": 2}\n'
    assert [e["kind"] for e in read_jsonl(tmp_path / "events.jsonl")] == ["a", "c"]
    assert trim_partial_line(tmp_path / "missing.jsonl") == 0


def test_mission_and_replan_records_are_one_format_for_both_runs():
    o = MissionOrder(agent=2, t=12.34567, waypoints=np.array([[1.004, 2.0], [3.0, 4.006]]), target_id=7,
                     reason="target 7 moved", plan_index=3)
    assert mission_event(o) == {"kind": "mission", "t": 12.346, "sysid": 3, "target": 7, "plan": 3,
                                "reason": "target 7 moved", "waypoints": [[1.0, 2.0], [3.0, 4.01]]}
    assert mission_event(o, items=5)["items"] == 5
    r = ReplanRecord(t=5.0, plan_index=1, reasons=("target 1 appeared",), assignments=((0, 1), (1, 0)),
                     kept_previous=False, compute_s=0.01234)
    e = replan_event(r)
    assert e == {"kind": "replan", "t": 5.0, "plan": 1, "reasons": ["target 1 appeared"],
                 "assignments": [[0, 1], [1, 0]], "kept": False, "compute_ms": 12.34}
    assert json.loads(json.dumps(e)) == e


def test_churn_counts_target_switches_and_uploads_per_vehicle_per_minute():
    from gcs.runfolder import order_churn

    def o(agent, target):
        return MissionOrder(agent=agent, t=0.0, waypoints=np.zeros((2, 2)), target_id=target, reason="",
                            plan_index=0)

    # Vehicle 0: T1, T1 (same target: a new path, no switch), T2, T1 -> 2 switches; vehicle 1: T0 once.
    orders = [o(0, 1), o(1, 0), o(0, 1), o(0, 2), o(0, 1)]
    c = order_churn(orders, n_vehicles=2, duration_s=120.0)
    assert c["target_switches"] == 2 and c["uploads"] == 5
    assert c["target_switches_per_agent_min"] == pytest.approx(2 / (2 * 2.0))
    assert c["uploads_per_vehicle_min"] == pytest.approx(5 / (2 * 2.0))
    assert order_churn([], n_vehicles=2, duration_s=0.0)["uploads_per_vehicle_min"] is None
