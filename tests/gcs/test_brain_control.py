"""A vehicle that leaves its mission by itself (a failsafe, a fence breach, its pilot) is
released at once: its target goes to another agent at the next check, it is sent nothing
while away, and it is planned again when it is back on its mission.

Three agents fly east; two static targets; agent 2 is spare (``spare_agents = "loiter"``)
until agent 0 leaves.
"""

import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.runfolder.journal import replay_journal
from gcs.scenario import load_scenario

TARGETS = np.array([[1700.0, 300.0], [1700.0, 900.0]])


def make_brain(write_scenario, seed=0, spare="loiter"):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0), (300.0, 600.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.0, clutter=1.0,
                          spare=spare)
    return Brain(load_scenario(path), rng=np.random.default_rng(seed), config=BrainConfig())


def agents_at(t):
    return np.array([[300.0 + 25.0 * t, 300.0], [300.0 + 25.0 * t, 900.0], [300.0 + 25.0 * t, 600.0]])


def step(brain, t):
    xy = agents_at(t)
    for i in range(3):
        brain.on_vehicle_state(VehicleState(i, t, float(xy[i][0]), float(xy[i][1]), math.pi / 2))
    return brain.on_scan(ScanInput(t, int(t), np.vstack([xy, TARGETS])))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_released_agent_gives_up_its_target_at_the_next_check_and_gets_nothing(write_scenario, seed):
    brain = make_brain(write_scenario, seed)
    first = brain.start(0.0)
    assert {o.agent: o.target_id for o in first} == {0: 0, 1: 1}, "agent 2 starts spare"
    period = brain.scenario.planner.replan_period_s
    orders = []
    t_release = 3.5
    for k in range(1, 4 * int(period) + 6):
        t = float(k)
        if k == 4:
            brain.on_control(0, commandable=False, t=t_release, why="left its mission for RTL")
            assert 0 not in brain.planning_agents()
        orders += [(t, o) for o in step(brain, t)]
    assert all(o.agent != 0 for _, o in orders), "a mission was issued to a released vehicle"
    to_2 = [(t, o) for t, o in orders if o.agent == 2 and o.target_id == 0]
    assert to_2, "target 0 was not given to the spare agent"
    assert to_2[0][0] <= t_release + period + 1.0, "not within one replan period"
    assert 0 not in brain.assignment and brain.assignment[2] == 0
    assert brain.released == {0: (t_release, "left its mission for RTL")}


def test_an_agent_back_on_its_mission_is_planned_again(write_scenario):
    # Spare agents go to their closest target: the returning one has somewhere to go.
    brain = make_brain(write_scenario, spare="closest")
    brain.start(0.0)
    for k in range(1, 12):
        if k == 2:
            brain.on_control(0, commandable=False, t=2.0, why="pilot")
        step(brain, float(k))
    # Back in AUTO: a free agent again, sent a new mission at the next check (the one on
    # board is from before it left).
    brain.on_control(0, commandable=True, t=11.5, why="back in AUTO")
    assert not brain.released and 0 in brain.planning_agents()
    later = []
    for k in range(12, 24):
        later += step(brain, float(k))
    mine = [o for o in later if o.agent == 0]
    assert mine, "the returning agent was not planned again"
    assert any("back on its mission" in " ".join(r.reasons) for r in brain.replans if r.t >= 11.5)


def test_released_twice_and_failed_uploads_ask_nothing(write_scenario):
    brain = make_brain(write_scenario)
    brain.start(0.0)
    brain.on_control(0, commandable=False, t=1.0, why="a")
    brain.on_control(0, commandable=False, t=2.0, why="b")
    brain.on_upload_failed(0, "TIMEOUT")
    assert brain.released == {0: (1.0, "a")}
    orders = []
    for k in range(1, 15):
        orders += step(brain, float(k))
    assert all(o.agent != 0 for o in orders)
    brain.on_control(7, commandable=False)        # not an agent of the mission: ignored
    assert set(brain.released) == {0}


def test_the_journal_replays_a_release(write_scenario, tmp_path):
    """A resumed run rebuilds the same brain: the release is a journal record."""
    from gcs.runfolder.journal import JournalWriter
    from gcs.runfolder import read_jsonl

    brain = make_brain(write_scenario)
    w = JournalWriter(tmp_path / "brain.jsonl")
    w.start(0.0, brain.config)
    brain.start(0.0)
    lines = []
    for k in range(1, 10):
        t = float(k)
        xy = agents_at(t)
        line = {"t": t, "scan": k, "dets": np.vstack([xy, TARGETS]).tolist()}
        lines.append(line)
        for i in range(3):
            s = VehicleState(i, t, float(xy[i][0]), float(xy[i][1]), math.pi / 2)
            brain.on_vehicle_state(s)
            w.telemetry(s)
        if k == 3:
            brain.on_control(0, commandable=False, t=t, why="RTL")
            w.control(0, commandable=False, t=t, why="RTL")
        brain.on_scan(ScanInput(t, k, np.array(line["dets"])))
        w.scan()
    w.close()
    import json
    feed = [json.dumps(x).encode() for x in lines]

    def decode(b):
        d = json.loads(b)
        return ScanInput(d["t"], d["scan"], np.array(d["dets"]))

    rep = replay_journal(brain.scenario, read_jsonl(tmp_path / "brain.jsonl"), feed, decode=decode,
                         rng_factory=lambda: np.random.default_rng(0))
    assert rep.brain.released == brain.released == {0: (3.0, "RTL")}
    assert rep.brain.assignment == brain.assignment
