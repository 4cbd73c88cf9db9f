"""The lockstep World (determinism, missions set directly, truth, safety) and the faults."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World

from sim_mavpeer import SimThread, command, free_port_base, gcs, mavlink, wait_msg, wait_vehicle


def _run(sc, seed=None, t=60.0):
    w = World(sc, seed=seed)
    w.set_mission(0, [[600.0, 400.0], [1200.0, 800.0]])
    w.run_until(t)
    return w, w.drain_scans()


def test_lockstep_is_deterministic_for_a_seed(write_scenario):
    sc = load_sim_scenario(write_scenario("[targets.x]\n" if False else ""))
    a, sa = _run(sc)
    b, sb = _run(sc)
    np.testing.assert_array_equal(a.agent_xy, b.agent_xy)
    assert len(sa) == len(sb) == 61
    for x, y in zip(sa, sb):
        np.testing.assert_array_equal(x.detections, y.detections)
    c, sc_ = _run(sc, seed=sc.run.seed + 1)
    np.testing.assert_array_equal(a.agent_xy, c.agent_xy)  # dynamics have no randomness
    assert not all(np.array_equal(x.detections, y.detections) for x, y in zip(sa, sc_) if len(x.detections) == len(y.detections))


def test_step_and_run_until_agree_and_time_is_exact(write_scenario):
    sc = load_sim_scenario(write_scenario())
    a = World(sc)
    b = World(sc)
    for _ in range(100):
        a.step(0.25)
    b.run_until(25.0)
    assert a.t == b.t == 25.0 and a.n_steps == 2500
    np.testing.assert_array_equal(a.agent_xy, b.agent_xy)


def test_world_mission_truth_and_safety(write_scenario):
    sc = load_sim_scenario(write_scenario(base=write_scenario.base.replace(
        "random_density = 0.0", "random_density = 0.0\nrects_m = [[900.0, 300.0, 1000.0, 500.0]]")))
    w = World(sc)
    # straight east at 25 m/s from (100, 400): the obstacle rect spans x 900..1000
    w.set_mission(0, [[2990.0, 400.0]])
    w.run_until(40.0)
    entries = [e for e in w.safety.entries if e.agent == 0]
    assert entries and entries[0].col == 18
    # entered at x = 900, i.e. after (900 - 100) / 25 = 32 s
    assert entries[0].t == pytest.approx(32.0, abs=0.05)
    # the target at (2800 - 6 t, 500): agent x = 100 + 25 t, closest along x at t = 2700/31
    w.run_until(100.0)
    s = w.safety_summary()
    assert s["assigned"][0]["target"] == 0
    t_cross = 2700.0 / 31.0
    assert s["t_min_dist_s"][0][0] == pytest.approx(t_cross, abs=1.0)
    assert s["min_dist_m"][0][0] == pytest.approx(100.0, abs=3.0)
    assert s["t_arrival_s"][0][0] is None  # never within 50 m
    rec = w.truth_record()
    assert rec["t"] == 100.0 and rec["agents"][0]["sysid"] == 1
    assert rec["targets"][0]["x"] == pytest.approx(2800.0 - 600.0)


def test_kill_removes_agent_from_sensor_and_freezes_it(write_scenario):
    sc = load_sim_scenario(write_scenario(
        "[sensor]\np_detect = 1.0\nclutter_rate = 0.0\nsigma_m = 0.0\n"
        "[faults]\nevents = [ { t = 5.0, kind = \"kill\", agent = 1 } ]\n"))
    w = World(sc)
    w.run_until(10.0)
    scans = w.drain_scans()
    before = [s for s in scans if s.t < 5.0]
    after = [s for s in scans if s.t >= 5.0]
    assert all(len(s.detections) == 3 for s in before)
    assert all(len(s.detections) == 2 for s in after)
    assert not w.agent_alive[1] and w.killed_at == {1: 5.0}
    xy = w.agent_xy[1].copy()
    w.run_until(20.0)
    np.testing.assert_array_equal(w.agent_xy[1], xy)
    assert not any(np.allclose(d, xy) for s in w.drain_scans() for d in s.detections)


def test_killed_vehicle_goes_silent_others_keep_talking(write_scenario):
    sc = load_sim_scenario(write_scenario("[faults]\nevents = [ { t = 2.0, kind = \"kill\", agent = 0 } ]\n"))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    try:
        with SimThread(sc, speedup=2.0, port_base=base) as sim:
            wait_vehicle(g0, 1)
            wait_vehicle(g1, 2)  # udpin learns the vehicle's address from its first packet
            deadline = time.monotonic() + 5
            while sim.world.t < 2.5 and time.monotonic() < deadline:
                time.sleep(0.05)
            while g0.recv_match(blocking=False) is not None:
                pass
            assert command(g0, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=1.0) is None
            assert wait_msg(g0, "HEARTBEAT", sysid=1, timeout=1.5) is None
            assert command(g1, 2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        g0.close()
        g1.close()


def test_link_loss_window_and_packet_loss(write_scenario):
    sc = load_sim_scenario(write_scenario(
        "[faults]\npacket_loss = 0.3\nevents = [ { t = 0.0, kind = \"link_loss\", t_end = 3.0, agent = 0 } ]\n"))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    try:
        with SimThread(sc, speedup=1.0, port_base=base) as sim:
            # vehicle 1's link is down for the first 3 s of simulated time
            assert wait_msg(g0, "HEARTBEAT", sysid=1, timeout=1.5) is None
            assert sim.world.t < 3.0
            wait_vehicle(g1, 2)
            assert wait_msg(g0, "HEARTBEAT", sysid=1, timeout=5.0) is not None
            assert sim.world.t >= 3.0
            # then about 30 % of packets are lost on each link
            while g1.recv_match(blocking=False) is not None:
                pass
            stamps = []
            deadline = time.monotonic() + 4.0
            while time.monotonic() < deadline:
                m = g1.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.2)
                if m is not None:
                    stamps.append(m.time_boot_ms)
            sent, dropped = sim.rt.sent[1], sim.rt.dropped[1]
            frac = dropped / (sent + dropped)
            assert abs(frac - 0.3) < 0.1
            # on the wire: positions are 250 ms apart in simulated time, some never arrive
            expected = (stamps[-1] - stamps[0]) / 250 + 1
            assert all(d % 250 == 0 for d in np.diff(stamps))
            assert 0.3 * expected <= len(stamps) <= expected - 1
    finally:
        g0.close()
        g1.close()


def test_packet_loss_draws_are_seeded(write_scenario):
    sc = load_sim_scenario(write_scenario("[faults]\npacket_loss = 0.5\n"))
    a = World(sc).rng_links.random(50)
    b = World(sc).rng_links.random(50)
    np.testing.assert_array_equal(a, b)
    c = World(sc, seed=99).rng_links.random(50)
    assert not np.array_equal(a, c)
    assert math.isclose(float((a < 0.5).mean()), 0.5, abs_tol=0.25)


def test_without_mission_each_agent_circles_its_start_point(write_scenario):
    sc = load_sim_scenario(write_scenario())
    w = World(sc)
    w.run_until(120.0)
    d = []
    for _ in range(200):
        w.step(0.1)
        d.append(np.hypot(*(w.agent_xy - w.start_xy).T))
    d = np.array(d)
    # default loiter radius 80 m for both agents (25 and 20 m/s), after settling
    np.testing.assert_allclose(d.mean(axis=0), 80.0, atol=2.0)
    assert d.max() < 84.0 and d.min() > 76.0


def test_set_mission_then_loiter_at_last_point(write_scenario):
    sc = load_sim_scenario(write_scenario())
    w = World(sc)
    w.set_mission(0, [[600.0, 400.0], [600.0, 1000.0]], acceptance_m=30.0)
    events = w.run_until(200.0)
    assert [(e.agent, e.seq) for e in events] == [(0, 1), (0, 2)]
    assert events[0].t == pytest.approx((600.0 - 30.0 - 100.0) / 25.0, abs=0.05)  # straight east first
    assert w.navigator.complete[0]
    r = []
    for _ in range(100):
        w.step(0.2)
        r.append(math.dist(w.agent_xy[0], (600.0, 1000.0)))
    assert 75.0 < min(r) and max(r) < 85.0


@pytest.mark.parametrize("speedup", [1.0, 10.0])
def test_speedup_scales_simulated_time(write_scenario, speedup):
    sc = load_sim_scenario(write_scenario())
    base = free_port_base(2)
    sim = SimThread(sc, speedup=speedup, port_base=base)
    t0 = time.monotonic()
    with sim:
        time.sleep(1.5)
        t_sim = sim.world.t
        wall = time.monotonic() - t0
    assert t_sim == pytest.approx(speedup * wall, rel=0.2, abs=0.1)


def test_drained_truth_is_taken_at_each_scan_instant(write_scenario):
    sc = load_sim_scenario(write_scenario("[sensor]\nrate_hz = 3.0\n"))
    w = World(sc)
    w.set_mission(0, [[900.0, 400.0]])
    snaps = []
    for _ in range(12):
        w.step(0.25)
        snaps.append((w.t, w.agent_xy[0].copy()))
    truth = w.drain_truth()
    scans = w.drain_scans()
    assert [r["t"] for r in truth] == [s.t for s in scans]
    # scans at k/3 s, rounded to the 100 Hz step at or after it
    assert [r["t"] for r in truth][:4] == pytest.approx([0.0, 0.34, 0.67, 1.0])
    # straight east at 25 m/s from x = 100: the truth is the state at the scan, not at drain time
    for r in truth:
        assert r["agents"][0]["x"] == pytest.approx(100.0 + 25.0 * r["t"], abs=1e-6)
    assert w.truth_record()["t"] == 3.0
