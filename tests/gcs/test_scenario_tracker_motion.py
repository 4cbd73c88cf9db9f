"""The trackers' motion model in the scenario (``[tracker.agents]`` / ``[tracker.targets]``
``motion`` and its keys): read into the filters' configuration, refused with the key named,
and flown: the brain's agent filter runs the jump-Markov mixture on a paper scenario."""

from pathlib import Path

import numpy as np
import pytest

from gcs.scenario import parse_scenario
from planner.schema import ScenarioError, load_toml

ROOT = Path(__file__).parents[2]


def _doc(**agents):
    doc = load_toml(ROOT / "scenarios" / "paper-horizontal.toml")
    doc.setdefault("tracker", {}).setdefault("agents", {}).update(agents)
    return doc


def test_the_motion_keys_reach_the_agent_filter_and_the_target_filter_keeps_its_default():
    sc = parse_scenario(_doc(motion="imm", sigma_accel=1.0, sigma_turn_rate=0.05, birth_sigma_turn_rate=0.2,
                             imm_transition=[[0.95, 0.05], [0.2, 0.8]], imm_birth_probabilities=[0.7, 0.3]))
    a = sc.tracker_agents
    assert (a.motion, a.sigma_accel, a.sigma_turn_rate, a.birth_sigma_turn_rate) == ("imm", 1.0, 0.05, 0.2)
    assert a.imm_transition == ((0.95, 0.05), (0.2, 0.8)) and a.imm_birth_probabilities == (0.7, 0.3)
    assert sc.tracker_targets.motion == "cv"


@pytest.mark.parametrize("bad, key, words", [
    ({"motion": "jerk"}, "tracker.agents.motion", "must be one of"),
    ({"sigma_turn_rate": 0.0}, "tracker.agents.sigma_turn_rate", ""),
    ({"imm_transition": [[0.9, 0.1]]}, "tracker.agents.imm_transition", "2 rows"),
    ({"imm_transition": [[0.9, 0.2], [0.1, 0.9]]}, "tracker.agents", "sum to 1"),
    ({"imm_transition": [[0.9, "a"], [0.1, 0.9]]}, "tracker.agents.imm_transition[0][1]", "number"),
    ({"imm_birth_probabilities": [1.0]}, "tracker.agents.imm_birth_probabilities", "2 numbers"),
])
def test_bad_motion_keys_are_refused_naming_the_key(bad, key, words):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_doc(**bad))
    assert str(err.value).startswith(key + ":") and words in str(err.value)


def test_an_offline_mission_flies_with_the_agent_filter_on_the_turn_models(tmp_path):
    from lab.offline import run_offline
    from lab.tomlout import dumps

    path = tmp_path / "imm.toml"
    path.write_text(dumps(_doc(motion="imm", sigma_accel=1.0)))
    run = run_offline(path, seed=2, duration_s=40.0)
    est = run.record().estimates[-1]["agents"]
    # The four aircraft tracked within a few tens of metres (measured 12-16 m on seeds 1-3).
    assert len(est) == 4
    m = run.metrics
    assert np.isfinite(m["agents"]["ospa_mean_m"]) and m["agents"]["ospa_mean_m"] < 40.0
