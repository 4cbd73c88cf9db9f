"""The offline runner: missions complete, kills are survived, paths avoid obstacles, runs repeat."""

import json

import numpy as np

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


def test_small_mission_completes_and_every_planned_leg_avoids_obstacles(write_scenario, tmp_path):
    path = write_scenario(agents=AGENTS, targets=TARGETS)
    run = run_offline(path, seed=11)
    m = run.metrics
    assert m["completed"], m
    # Both targets were reached, each by its agent, before the time limit.
    assert all(t is not None and t < 200 for t in m["capture_t_s"])
    assert m["t_complete_s"] == max(m["capture_t_s"])
    assert m["targets"]["cardinality_error_mean"] < 0.5
    assert m["targets"]["ospa_mean_m"] < 40.0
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
