"""The offline runner: missions complete, kills are survived, paths avoid obstacles, runs repeat."""

import json

import numpy as np
import pytest

from gcs.report import write_report
from lab.offline import run_offline


def cells_touching(grid, p):
    g = grid.geometry
    u, v = (p[0] - g.xmin) / g.cell_m, (p[1] - g.ymin) / g.cell_m
    cols = {int(u) - 1, int(u)} if float(u).is_integer() else {int(np.floor(u))}
    rows = {int(v) - 1, int(v)} if float(v).is_integer() else {int(np.floor(v))}
    return {(r, c) for r in rows for c in cols}


def blocked_cells_touched(grid, p0, p1):
    """Blocked cells whose closed square meets the segment (exact Liang-Barsky clipping)."""
    g = grid.geometry
    out = set()
    lo = np.floor((np.minimum(p0, p1) - [g.xmin, g.ymin]) / g.cell_m).astype(int) - 1
    hi = np.floor((np.maximum(p0, p1) - [g.xmin, g.ymin]) / g.cell_m).astype(int) + 1
    for r in range(max(lo[1], 0), min(hi[1], g.n_rows - 1) + 1):
        for c in range(max(lo[0], 0), min(hi[0], g.n_cols - 1) + 1):
            if not grid.blocked[r, c]:
                continue
            x0, y0 = g.xmin + c * g.cell_m, g.ymin + r * g.cell_m
            t0, t1, d = 0.0, 1.0, p1 - p0
            hit = True
            for pp, q in ((-d[0], p0[0] - x0), (d[0], x0 + g.cell_m - p0[0]), (-d[1], p0[1] - y0),
                          (d[1], y0 + g.cell_m - p0[1])):
                if pp == 0.0:
                    hit &= q >= 0.0
                else:
                    t = q / pp
                    t0, t1 = (max(t0, t), t1) if pp < 0 else (t0, min(t1, t))
            if hit and t0 <= t1:
                out.add((r, c))
    return out

AGENTS = ((100.0, 300.0), (100.0, 900.0))
TARGETS = ((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0))

# Measured on this scenario (default brain, seeds 1-20; runs are deterministic per seed,
# whatever the machine): all complete; capture times 62.5-102.5 s; time to complete
# 72.5-102.5 s (mean 80.2, sd 9.3); target OSPA 7.7-11.3 m (mean 9.9, sd 1.0); target
# cardinality error 0.010-0.081 (mean 0.031, sd 0.022). Per-run bounds are the worst seed
# plus about three standard deviations, so they hold for seeds not measured; means over
# the seeds of the slow test have half the spread (4 seeds) and tighter bounds.
MAX_CAPTURE_S = 130.0        # 102.5 + 3 x 9.3
MAX_OSPA_M = 14.0            # 11.3 + 3 x 1.0
MAX_CARD_ERROR = 0.15        # 0.081 + 3 x 0.022


def earliest_capture_s(radius_m, speed=25.0):
    """No agent can reach a target sooner than flying straight at it, the target coming
    straight back: (distance - acceptance radius) / (agent speed + target speed)."""
    return [min((np.hypot(tx - ax, ty - ay) - radius_m) / (speed + np.hypot(vx, vy)) for ax, ay in AGENTS)
            for tx, ty, vx, vy in TARGETS]


def assert_within_measured_spread(m):
    assert m["completed"], m
    # Both targets were reached, each by its agent, not sooner than physics allows (a
    # judge counting captures too early fails here) and not later than measured allows.
    for t, soonest in zip(m["capture_t_s"], earliest_capture_s(50.0)):   # the default radius
        assert t is not None and soonest <= t < MAX_CAPTURE_S, (m["capture_t_s"], soonest)
    assert m["t_complete_s"] == max(m["capture_t_s"])
    assert m["targets"]["cardinality_error_mean"] < MAX_CARD_ERROR
    assert m["targets"]["ospa_mean_m"] < MAX_OSPA_M


def test_small_mission_completes_and_every_planned_leg_avoids_obstacles(write_scenario, tmp_path):
    path = write_scenario(agents=AGENTS, targets=TARGETS)
    run = run_offline(path, seed=11)
    m = run.metrics
    assert_within_measured_spread(m)
    assert run.orders, "no mission was issued"
    for o in run.orders:
        wps = o.waypoints
        # Only the cells that hold the aircraft's position and the target may be obstacles
        # (a point on a cell edge or corner is in each cell that touches it).
        allowed = cells_touching(run.grid, wps[0]) | cells_touching(run.grid, wps[-1])
        for a, b in zip(wps[:-1], wps[1:]):
            assert blocked_cells_touched(run.grid, a, b) <= allowed, (o.agent, o.t, a, b)
    report = write_report(run.record(), tmp_path / "run")
    assert report.exists()
    for name in ("truth", "estimates", "ospa", "plans"):
        assert (tmp_path / "run" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["run"]["completed"] is True


@pytest.mark.slow
def test_mission_figures_over_seeds_stay_in_the_measured_spread(write_scenario):
    path = write_scenario(agents=AGENTS, targets=TARGETS)
    runs = [run_offline(path, seed=s, keep_history=False).metrics for s in (1, 2, 3, 4)]
    for m in runs:
        assert_within_measured_spread(m)
    # Means over 4 seeds: the 20-seed mean plus about four standard errors (sd / 2).
    # Measured on these seeds: 86.1 s, 9.5 m, 0.023.
    assert np.mean([m["t_complete_s"] for m in runs]) < 100.0                        # 80.2 + 4 x 4.7
    assert np.mean([m["targets"]["ospa_mean_m"] for m in runs]) < 12.0              # 9.9 + 4 x 0.5
    assert np.mean([m["targets"]["cardinality_error_mean"] for m in runs]) < 0.075  # 0.031 + 4 x 0.011


def test_killed_agent_target_is_reassigned_and_mission_completes(write_scenario):
    # Three agents, two targets: one spare. The agent flying to target 0 dies at t = 20 s.
    agents = ((100.0, 250.0), (100.0, 600.0), (100.0, 950.0))
    targets = ((1800.0, 300.0, 0.0, 0.0), (1800.0, 900.0, 0.0, 0.0))
    probe = run_offline(write_scenario(name="probe.toml", agents=agents, targets=targets), seed=2, duration_s=10.0)
    first = {o.agent: o.target_id for o in probe.orders if o.plan_index == 0}
    victim = next(a for a, t in first.items() if t == 0 and list(first.values()).count(0) == 1)
    faults = f'[faults]\nevents = [ {{ t = 20.0, kind = "kill", agent = {victim} }} ]\n\n'
    run = run_offline(write_scenario(name="kill.toml", agents=agents, targets=targets, faults=faults), seed=2)
    m = run.metrics
    assert m["killed_agents"] == {str(victim): 20.0}
    assert victim in m["lost_agents"]
    # Someone else was sent to target 0 after the kill, within timeout + one replan period.
    takeover = [o for o in run.orders if o.t > 20.0 and o.target_id == 0 and o.agent != victim]
    assert takeover, "target 0 was not reassigned"
    assert takeover[0].t <= 20.0 + 10.0 + 5.0 + 1.0
    assert "agent %d lost" % victim in takeover[0].reason
    assert m["completed"], m


def test_runs_are_deterministic(write_scenario):
    path = write_scenario(agents=AGENTS, targets=TARGETS, clutter=10.0)
    a = run_offline(path, seed=7, duration_s=60.0)
    b = run_offline(path, seed=7, duration_s=60.0)
    timing = {"brain_s_per_scan_median", "brain_s_per_scan_max", "wall_s", "real_time_factor", "brain_real_time_factor"}
    strip = lambda m: {k: v for k, v in m.items() if k not in timing}  # noqa: E731
    assert strip(a.metrics) == strip(b.metrics)
    assert a.feed_lines == b.feed_lines
    assert a.estimates == b.estimates
    assert [(o.agent, o.t, o.target_id, o.waypoints.tolist()) for o in a.orders] == \
           [(o.agent, o.t, o.target_id, o.waypoints.tolist()) for o in b.orders]
    c = run_offline(path, seed=8, duration_s=60.0)
    assert c.feed_lines != a.feed_lines
