"""Pop-up obstacles in the brain: a rectangle reported during the mission blocks its cells,
the agents whose missions cross it are planned again at the next check (within one replan
period) on paths that keep out of it, the others keep theirs, and an agent already inside
it is reported. The journal rebuilds the same brain.

Three agents fly east in the open to three static targets; the obstacle lands across the
middle agent's path only.
"""

import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ObstacleReport, ScanInput, VehicleState
from gcs.runfolder.journal import JournalWriter, replay_journal
from gcs.scenario import load_scenario
from planner.waypoints import segment_clear

TARGETS = np.array([[1700.0, 300.0], [1700.0, 600.0], [1700.0, 900.0]])
#: Across agent 1's line (y = 600) ahead of it, clear of the others (y = 300, 900).
RECT = np.array([900.0, 500.0, 1000.0, 700.0])


def make_brain(write_scenario, seed=0):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 600.0), (300.0, 900.0)),
                          targets=tuple((x, y, 0.0, 0.0) for x, y in TARGETS), density=0.0, clutter=1.0)
    return Brain(load_scenario(path), rng=np.random.default_rng(seed), config=BrainConfig())


def agents_at(t):
    return np.array([[300.0 + 25.0 * t, y] for y in (300.0, 600.0, 900.0)])


def step(brain, t, journal=None):
    xy = agents_at(t)
    for i in range(3):
        s = VehicleState(i, t, float(xy[i][0]), float(xy[i][1]), math.pi / 2)
        brain.on_vehicle_state(s)
        if journal is not None:
            journal.telemetry(s)
    if journal is not None:
        journal.scan()
    return brain.on_scan(ScanInput(t, int(t), np.vstack([xy, TARGETS])))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_only_the_agents_whose_path_it_crosses_are_replanned_around_it(write_scenario, seed):
    brain = make_brain(write_scenario, seed)
    first = {o.agent: o for o in brain.start(0.0)}
    assert {a: o.target_id for a, o in first.items()} == {0: 0, 1: 1, 2: 2}
    for k in range(1, 4):
        step(brain, float(k))
    t_report = 3.5
    out = brain.add_obstacle(ObstacleReport(t_report, RECT, source="operator", name="c7"))
    assert out["cells"] == 2 * 4          # 100 m x 200 m of 50 m cells
    assert out["touched"] == [1] and out["inside"] == []
    assert brain.grid.is_blocked(brain.grid.geometry.world_to_cell(np.array([950.0, 600.0])))
    period = brain.scenario.planner.replan_period_s
    orders = []
    for k in range(4, 4 + int(period) + 2):
        orders += [(float(k), o) for o in step(brain, float(k))]
    new = [(t, o) for t, o in orders if o.agent == 1]
    assert new and new[0][0] <= t_report + period + 1.0, "not replanned within one replan period"
    t, o = new[0]
    assert "new obstacle" in o.reason or any("new obstacle" in r for r in brain.replans[-1].reasons)
    wps = np.asarray(o.waypoints)
    assert all(segment_clear(brain.grid, wps[k], wps[k + 1]) for k in range(len(wps) - 1)), wps
    assert o.target_id == 1
    # The others fly on with what they have: nothing new was sent to them.
    assert not [o for _, o in orders if o.agent in (0, 2)]


def test_an_agent_inside_a_new_obstacle_is_reported(write_scenario):
    brain = make_brain(write_scenario)
    brain.start(0.0)
    for k in range(1, 4):
        step(brain, float(k))
    xy = agents_at(3.0)[0]
    out = brain.add_obstacle(ObstacleReport(3.5, [xy[0] - 60, xy[1] - 60, xy[0] + 60, xy[1] + 60], name="here"))
    assert out["inside"] == [0]
    assert 0 in out["touched"]


def test_an_obstacle_outside_the_grid_or_already_blocked_changes_nothing(write_scenario):
    brain = make_brain(write_scenario)
    brain.start(0.0)
    grid = brain.grid
    out = brain.add_obstacle(ObstacleReport(1.0, [5000.0, 5000.0, 5100.0, 5100.0]))
    assert out == {"cells": 0, "touched": [], "inside": []} and brain.grid is grid
    with pytest.raises(ValueError, match="x0 < x1"):
        ObstacleReport(1.0, [10.0, 0.0, 5.0, 20.0])


def test_the_journal_rebuilds_the_brain_with_its_obstacles(write_scenario, tmp_path):
    brain = make_brain(write_scenario)
    path = tmp_path / "brain.jsonl"
    journal = JournalWriter(path)
    journal.start(0.0, brain.config)
    brain.start(0.0)
    lines = []
    for k in range(1, 12):
        t = float(k)
        lines.append(f'{{"t": {t}}}'.encode())
        if k == 4:
            rep = ObstacleReport(3.5, RECT, source="operator", name="c7")
            brain.add_obstacle(rep)
            journal.obstacle(rep)
        step(brain, t, journal)
    journal.close()
    from gcs.runfolder import read_jsonl

    scans = {float(k): ScanInput(float(k), k, np.vstack([agents_at(float(k)), TARGETS])) for k in range(1, 12)}
    rep = replay_journal(brain.scenario, read_jsonl(path), lines,
                         decode=lambda line: scans[float(line.decode().split(":")[1].strip(" }"))],
                         rng_factory=lambda: np.random.default_rng(0))
    assert np.array_equal(rep.brain.grid.blocked, brain.grid.blocked)
    assert [(o.rect_m.tolist(), o.source, o.name) for o in rep.brain.obstacles] == [(RECT.tolist(), "operator", "c7")]
    assert {a: o.waypoints.tolist() for a, o in rep.last_orders.items()} == \
        {o.agent: o.waypoints.tolist() for o in _last(brain.orders)}


def _last(orders):
    out = {}
    for o in orders:
        out[o.agent] = o
    return list(out.values())


def test_resume_rebuilds_a_run_whose_feed_carried_an_obstacle(write_scenario, tmp_path):
    """feed.jsonl holds an obstacle line among the scans; the live run skipped it in the
    journal and journalled the obstacle: --resume rebuilds the same grid and orders."""
    import feedwire
    from gcs.feeds import FeedValidator, JsonFeedAdapter
    from gcs.live.resume import rebuild_brain

    brain = make_brain(write_scenario)
    out = tmp_path / "run"
    out.mkdir()
    journal = JournalWriter(out / "brain.jsonl")
    journal.start(0.0, brain.config)
    brain.start(0.0)
    lines, seq = [], 0
    for k in range(1, 10):
        t = float(k)
        if k == 4:
            line = feedwire.encode_obstacle(sensor="s", seq=seq, t=3.5, rect=RECT.tolist(), id="o1")
            seq += 1
            lines.append(line)
            journal.skip_line()
            rep = ObstacleReport(3.5, RECT, source="feed", name="o1")
            brain.add_obstacle(rep)
            journal.obstacle(rep)
        xy = np.vstack([agents_at(t), TARGETS])
        lines.append(feedwire.encode_scan(sensor="s", seq=seq, t=t, detections=xy)[0])
        seq += 1
        step(brain, t, journal)
    journal.close()
    (out / "feed.jsonl").write_bytes(b"\n".join(lines) + b"\n")
    adapter = JsonFeedAdapter(FeedValidator(frame=brain.scenario.mission.area.origin))
    rebuilt = rebuild_brain(brain.scenario, out, adapter)
    assert rebuilt.scans == 9
    assert np.array_equal(rebuilt.brain.grid.blocked, brain.grid.blocked)
    assert [o.name for o in rebuilt.brain.obstacles] == ["o1"]
    assert {a: o.waypoints.tolist() for a, o in rebuilt.last_orders.items()} == \
        {o.agent: o.waypoints.tolist() for o in _last(brain.orders)}
