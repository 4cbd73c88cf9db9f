"""The hub against real simulated vehicles (vehicle_sim's SimRuntime on loopback)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from gcs.mavlink import ItemReached, LinkLost, LinkRestored, MavlinkHub, VehicleDiscovered, tlog_name
from gcs.mavlink._pymavlink import mavutil

from gcsmav_helpers import SimThread, free_port_base, mission, scenario_file, wait_until, wire_keys


def _enu(frame, snap):
    return frame.latlon_to_xy(np.array([snap.lat, snap.lon]))


def _home_only(sim, index):
    return len(sim.rt.vehicles[index].missions.items(0)) == 1


def test_discovery_and_state_of_three_vehicles_on_separate_ports(tmp_path):
    base = free_port_base(3)
    urls = [f"udpin:127.0.0.1:{base + 10 * i}" for i in range(3)]
    sim = None
    path = scenario_file(tmp_path, 3)
    from vehicle_sim.scenario import load_sim_scenario
    origin = load_sim_scenario(path).mission.area.origin
    with MavlinkHub(urls, origin=origin) as hub:
        try:
            sim = SimThread(path, speedup=2.0, port_base=base).__enter__()
            seen = hub.wait_for_vehicles([1, 2, 3], timeout_s=5.0)
            assert sorted(seen) == [1, 2, 3]
            # wait for a position of each vehicle
            assert wait_until(lambda: all(v.lat is not None for v in hub.vehicles().values()), timeout_s=3.0)
            t_sim = sim.world.t
            for sysid, v in hub.vehicles().items():
                assert v.link == urls[sysid - 1]
                assert (v.mode, v.armed, v.mavlink_version, v.link_ok, v.compid) == ("AUTO", True, 2, True, 1)
                assert v.heading_deg == pytest.approx(90.0, abs=3.0)
                assert v.alt_rel_m == pytest.approx(120.0)
                x, y = _enu(sim.frame, v)
                assert (v.x_m, v.y_m) == pytest.approx((x, y), abs=1e-6)  # the hub's own ENU
                # flying east at 25 m/s from (100, 200 + 300 i) (the loiter of an empty mission bends it)
                assert abs(y - (200.0 + 300.0 * (sysid - 1))) < 150.0
                assert -1.0 < x - 100.0 < 25.0 * t_sim + 30.0
            ev = [e for e in hub.events() if isinstance(e, VehicleDiscovered)]
            assert sorted((e.sysid, e.link) for e in ev) == [(i + 1, urls[i]) for i in range(3)]
        finally:
            if sim is not None:
                sim.stop()


def test_one_shared_port_routes_by_sysid_to_three_addresses(tmp_path):
    """Three simulators, each with one vehicle aimed at the hub's single port: sysid 1 of A,
    sysid 2 of B, sysid 3 of C come from three addresses. A reply routed to the wrong
    address would reach a *different* simulated vehicle with the same sysid."""
    q = free_port_base(5)
    port = q + 20
    path = scenario_file(tmp_path, 3)
    sims = []
    with MavlinkHub([f"udpin:127.0.0.1:{port}"]) as hub:
        try:
            for k in range(3):  # sim k's vehicle k+1 sends to port - 10k + 10k = port
                sims.append(SimThread(path, speedup=2.0, port_base=port - 10 * k).__enter__())
            seen = hub.wait_for_vehicles([1, 2, 3], timeout_s=5.0)
            assert sorted(seen) == [1, 2, 3]
            peers = {v.peer for v in seen.values()}
            assert len(peers) == 3 and all(v.link == f"udpin:127.0.0.1:{port}" for v in seen.values())
            frame = sims[0].frame
            missions = {s: mission(frame, (100.0, 200.0 + 300.0 * (s - 1)),
                                   [(600.0 + 100 * s, 300.0 * s), (900.0, 900.0 + 50 * s), (1500.0, 1000.0)])
                        for s in (1, 2, 3)}
            futs = {s: hub.upload_mission(s, items, verify=True) for s, items in missions.items()}
            for s, f in futs.items():
                r = f.result(timeout=15.0)
                assert r.ok and r.verified and r.result == "MAV_MISSION_ACCEPTED", r
            for s in (1, 2, 3):
                got = hub.download_mission(s).result(timeout=10.0)
                assert wire_keys(got) == wire_keys(missions[s])
            # each mission reached exactly the vehicle it was for
            for k, sim in enumerate(sims):
                for i in range(3):
                    assert _home_only(sim, i) == (i != k), (k, i)
            assert hub.bad_packets == 0
        finally:
            for sim in sims:
                sim.stop()


def test_simulator_single_port_mode_each_vehicle_gets_its_mission(tmp_path):
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"]) as hub:
        with SimThread(scenario_file(tmp_path, 3), speedup=2.0, single_port=("127.0.0.1", port)) as sim:
            seen = hub.wait_for_vehicles([1, 2, 3], timeout_s=5.0)
            assert sorted(seen) == [1, 2, 3] and len({v.peer for v in seen.values()}) == 1
            missions = {s: mission(sim.frame, (100.0, 200.0 + 300.0 * (s - 1)),
                                   [(700.0, 100.0 * s)] * 1 + [(1000.0 + 10 * s, 1200.0)]) for s in (1, 2, 3)}
            futs = {s: hub.upload_mission(s, items, verify=True) for s, items in missions.items()}
            assert all(f.result(timeout=15.0).verified for f in futs.values())
            for s in (1, 2, 3):
                stored = sim.rt.vehicles[s - 1].missions.items(0)
                assert [(it.x, it.y) for it in stored] == [(i.lat_e7, i.lon_e7) for i in missions[s]]


def test_upload_verify_set_current_commands_and_items_reached_in_order(tmp_path):
    port = free_port_base(1)
    tlogs = tmp_path / "tlogs"
    t_start = time.time()
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], tlog_dir=tlogs) as hub:
        with SimThread(scenario_file(tmp_path, 1), speedup=25.0, port_base=port) as sim:
            assert 1 in hub.wait_for_vehicles([1], timeout_s=5.0)
            v0 = hub.vehicle(1)
            x0, _ = _enu(sim.frame, v0) if v0.lat is not None else (100.0, 0.0)
            legs = [(x0 + 400.0, 200.0), (x0 + 800.0, 300.0), (x0 + 1200.0, 200.0), (x0 + 1600.0, 400.0)]
            items = mission(sim.frame, (100.0, 200.0), legs)
            r = hub.upload_mission(1, items, verify=True).result(timeout=10.0)
            assert r.ok and r.verified is True and r.retries == 0 and r.count == 5
            assert wire_keys(hub.download_mission(1).result(timeout=5.0)) == wire_keys(items)
            for fut in (hub.arm(1), hub.set_mode(1, "AUTO"), hub.mission_start(1)):
                c = fut.result(timeout=5.0)
                assert c.ok and c.result == "MAV_RESULT_ACCEPTED", c
            reached = []

            def collect():
                reached.extend(e for e in hub.events() if isinstance(e, ItemReached) and e.sysid == 1)
                return [e.seq for e in reached][:2] == [1, 2]
            assert wait_until(collect, timeout_s=10.0), [e.seq for e in reached]
            seqs = [e.seq for e in reached]
            assert seqs == sorted(seqs) and seqs[:2] == [1, 2]
            assert all(b.t > a.t for a, b in zip(reached, reached[1:]))
            assert wait_until(lambda: (hub.vehicle(1).mission_seq or 0) >= 3, timeout_s=3.0)
            # A new list in flight keeps the old index (ArduPilot); set_current moves it.
            items2 = mission(sim.frame, (100.0, 200.0), [(x0 + 2000.0, 800.0), (x0 + 2400.0, 900.0),
                                                         (x0 + 2800.0, 800.0), (x0 + 3200.0, 700.0)])
            r2 = hub.upload_mission(1, items2, set_current=1, verify=True).result(timeout=10.0)
            assert r2.ok and r2.verified
            assert hub.vehicle(1).mission_seq == 1
            assert sim.rt.vehicles[0].current == 1
            c = hub.set_current(1, 2).result(timeout=5.0)
            assert c.ok and c.command == "MISSION_SET_CURRENT"
            assert sim.rt.vehicles[0].current == 2
            bad = hub.set_mode(1, "NO_SUCH_MODE").result(timeout=1.0)
            assert not bad.ok and bad.result == "UNKNOWN_MODE" and "LOITER" in bad.error
            assert hub.set_mode(1, "LOITER").result(timeout=5.0).ok
            assert wait_until(lambda: hub.vehicle(1).mode == "LOITER", timeout_s=3.0)
            assert hub.clear_mission(1).result(timeout=5.0).ok
            assert len(hub.download_mission(1).result(timeout=5.0)) == 1  # home only (ArduPilot)
    t_end = time.time()
    # The tlog reads back with mavutil: vehicle heartbeats, our heartbeats and items, in time order.
    path = tlogs / tlog_name(1)
    conn = mavutil.mavlink_connection(str(path))
    msgs = []
    for _ in range(200000):
        msg = conn.recv_msg()
        if msg is None:
            break
        msgs.append(msg)
    conn.close()
    assert msgs, "empty tlog"
    stamps = [x._timestamp for x in msgs]
    assert stamps == sorted(stamps) and t_start - 1 <= stamps[0] and stamps[-1] <= t_end + 1
    src = {(x.get_srcSystem(), x.get_type()) for x in msgs}
    assert {(1, "HEARTBEAT"), (255, "HEARTBEAT"), (1, "GLOBAL_POSITION_INT"), (1, "MISSION_ACK"),
            (255, "MISSION_COUNT"), (1, "MISSION_ITEM_REACHED"), (255, "COMMAND_LONG")} <= src
    sent_items = [x for x in msgs if x.get_type() == "MISSION_ITEM_INT" and x.get_srcSystem() == 255]
    assert [(x.seq, x.x, x.y) for x in sent_items[:5]] == [(i.seq, i.lat_e7, i.lon_e7) for i in items]
    assert all(x.get_srcSystem() in (1, 255) for x in msgs)


def test_link_loss_detected_and_restored(tmp_path):
    base = free_port_base(2)
    # agent 0's link is down from simulated 4 s to 14 s (wall 2 s .. 7 s at speedup 2)
    path = scenario_file(tmp_path, 2, extra="""
        [faults]
        events = [ { t = 4.0, kind = "link_loss", t_end = 14.0, agent = 0 } ]
        """)
    with MavlinkHub([f"udpin:127.0.0.1:{base}", f"udpin:127.0.0.1:{base + 10}"]) as hub:
        with SimThread(path, speedup=2.0, port_base=base) as sim:
            assert sorted(hub.wait_for_vehicles([1, 2], timeout_s=5.0)) == [1, 2]
            evs = []

            def lost():
                evs.extend(hub.events())
                return [e for e in evs if isinstance(e, LinkLost)]
            got = wait_until(lost, timeout_s=10.0)
            assert [e.sysid for e in got] == [1]
            snap = hub.vehicle(1)
            assert not snap.link_ok and hub.vehicle(2).link_ok
            delay = got[0].t - snap.last_heartbeat
            assert 3.5 <= delay <= 3.5 + 0.3, delay  # timers run at least every 50 ms
            # Silent from simulated t = 4 (1 Hz heartbeats, the last one at t = 3): found lost
            # 3.5 wall s (7 simulated s) after it, i.e. 2.5-3.5 wall s after the link went down.
            assert 3.0 + 2 * 3.5 - 0.2 <= sim.world.t <= 4.0 + 2 * 3.5 + 0.5, sim.world.t

            def restored():
                evs.extend(hub.events())
                return [e for e in evs if isinstance(e, LinkRestored)]
            back = wait_until(restored, timeout_s=10.0)
            assert [e.sysid for e in back] == [1]
            assert 14.0 <= sim.world.t <= 14.0 + 2 * 2.0
            assert hub.vehicle(1).link_ok
            # and the vehicle answers again
            assert hub.download_mission(1).result(timeout=5.0)
