"""The offline judge of targets the ground station was not told of (``[[targets]] known =
false``): found, reached, completion over the listed targets; and flights in which one born
mid-mission is found and reached."""

import math
from pathlib import Path

import numpy as np
import pytest

from lab.bench.intent_unknown import scenario_with_unknown
from lab.bench.safety import toml_dumps
from lab.evaluation import MissionJudge, UnknownTargetJudge
from lab.offline import _Lockstep, run_offline, summarise_runs
from planner.schema import load_toml

BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")


def write(tmp_path, doc) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(toml_dumps(doc))
    return path


def test_completion_counts_the_listed_targets_only():
    # Two agents; true target 1 is not listed. Agent 1 on it does not make the mission complete.
    judge = MissionJudge(2, 2, radius_m=50.0, listed=[True, False])
    alive = np.array([True, True])
    judge.update(1.0, np.array([0, 1]), np.array([[0.0, 0.0], [100.0, 0.0]]), alive,
                 np.array([[10.0, 0.0], [110.0, 0.0]]), alive)
    assert judge.capture_t.tolist() == [1.0, 1.0]         # both captured ...
    assert judge.complete                                  # ... and one listed target is all there is to complete
    judge = MissionJudge(2, 2, radius_m=50.0, listed=[True, False])
    judge.update(1.0, np.array([-1, 1]), np.array([[0.0, 0.0], [100.0, 0.0]]), alive,
                 np.array([[10.0, 0.0], [110.0, 0.0]]), alive)
    assert not judge.complete
    with pytest.raises(ValueError, match="listed must have shape"):
        MissionJudge(2, 3, radius_m=50.0, listed=[True])


def test_an_unknown_target_is_reached_only_by_an_agent_sent_to_a_found_target():
    judge = UnknownTargetJudge([2], n_listed=2, radius_m=50.0)
    alive = np.array([True, True])
    targets = np.array([[0.0, 0.0], [500.0, 0.0], [1000.0, 0.0]])
    near = np.array([[1010.0, 0.0], [0.0, 500.0]])
    # Agent 0 sent to listed target 1, whose track stands on the unknown one: not reached.
    judge.update(5.0, [1, -1], [2, -1], near, alive, targets, np.ones(3, bool))
    assert math.isnan(judge.t_reached[2])
    judge.on_found(2, 6.0, 2)
    judge.on_found(3, 6.5, 2)                 # a second found track on it changes nothing
    judge.on_found(4, 6.5, -1)                # a false target is not an unknown one
    assert not judge.settled(6.0, [1e9, 1e9, 1e9])
    judge.update(7.0, [2, -1], [2, -1], near, alive, targets, np.ones(3, bool))
    assert judge.settled(7.0, [1e9, 1e9, 1e9])
    (row,) = judge.metrics([0.0, 0.0, 3.0])
    assert row == {"true_target": 2, "t_birth_s": 3.0, "found": True, "t_found_s": 6.0, "found_id": 2,
                   "reached": True, "t_reached_s": 7.0, "agent": 0, "found_reached": True}
    # Gone before anyone reached it: settled, neither found nor reached.
    gone = UnknownTargetJudge([0], n_listed=1, radius_m=50.0)
    assert not gone.settled(9.0, [10.0]) and gone.settled(10.0, [10.0])
    assert gone.metrics([1.0])[0]["found_reached"] is False


def test_planning_on_truth_sees_the_listed_targets_only(tmp_path):
    doc = scenario_with_unknown(BASE, known=False, t_birth=0.0)
    lockstep = _Lockstep(write(tmp_path, doc), seed=1, truth_planning=True, brain_config=None, keep_history=False)
    assert lockstep.world.target_alive.tolist() == [True] * 4
    ids, xy, *_ = lockstep._oracle(0.0)
    assert ids == (0, 1, 2) and xy.shape == (3, 2)
    assert lockstep.brain.live_targets(0.0)[0] == (0, 1, 2)


def test_without_unknown_targets_the_metrics_have_no_unknown_keys(tmp_path):
    m = run_offline(write(tmp_path, BASE), seed=1, duration_s=3.0, keep_history=False).metrics
    assert "unknown_targets" not in m and "unknown_targets" not in summarise_runs([m])


@pytest.mark.parametrize("seed", [4, 9, 17])
def test_a_target_born_unlisted_mid_mission_is_found_and_reached(tmp_path, seed):
    # paper-horizontal's targets 0-2 listed, its northern one born at 35 s and not listed.
    doc = scenario_with_unknown(BASE, known=False)
    m = run_offline(write(tmp_path, doc), seed=seed, duration_s=200.0, keep_history=False).metrics
    (u,) = m["unknown_targets"]
    assert u["true_target"] == 3 and u["t_birth_s"] == 35.0
    assert u["found"] and 35.0 < u["t_found_s"] < 45.0
    assert u["found_id"] >= 3                    # a found target: the listed ones are 0-2
    assert u["reached"] and u["found_reached"] and u["t_reached_s"] > u["t_found_s"]
    assert m["unknown_found_reached"] == 1
    assert any(f["id"] == u["found_id"] and f["true_target"] == 3 and f["assigned"] for f in m["found_targets"])
    # Completion over the three listed targets; the truth names all four.
    assert m["completed"] and len(m["capture_t_s"]) == 4
    # The run went on after completion until the unknown target was reached, not longer.
    assert m["sim_time_s"] == pytest.approx(max(m["t_complete_s"], u["t_reached_s"]))
    summary = summarise_runs([m])
    assert summary["unknown_targets"] == 1 and summary["unknown_found_reached_share"] == 1.0


def test_the_summary_line_gives_the_unknown_targets_shares():
    from lab.seeds import unknown_targets_line

    summary = {"n_runs": 4, "unknown_targets": 4, "unknown_found_share": 0.75, "unknown_found_reached_share": 0.5,
               "found_false_assigned": {"mean": 0.25}}
    assert unknown_targets_line(summary) == ("targets not in the scenario: 4 over 4 seeds; found 75%, found and "
                                             "reached 50%; false targets assigned 0.25 per mission")
    assert unknown_targets_line({"n_runs": 3, "found_false_assigned": {"mean": 0.0}}) is None


def test_swarm_gcs_offline_prints_the_unknown_targets_shares(tmp_path, capsys):
    # The CLI's summary over two seeds of a mission with one unlisted target born at 35 s:
    # found and reached on both (as the flights above), so 100 % each.
    from lab.cli import main

    path = write(tmp_path, scenario_with_unknown(BASE, known=False))
    rc = main(["offline", str(path), "--seeds", "2", "--seed", "4", "--duration", "200", "--out", str(tmp_path / "run")])
    out = capsys.readouterr().out
    assert rc == 0, out
    (line,) = [x for x in out.splitlines() if x.startswith("targets not in the scenario")]
    assert line.startswith("targets not in the scenario: 2 over 2 seeds; found 100%, found and reached 100%"), line
