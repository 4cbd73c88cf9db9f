"""``[tracker.targets] partitioned``: read from the scenario, refused with ``"imm"``, and the
brain's target filter is then the partitioned GLMB, tracking the paper's targets as well as
the joint one does."""

from pathlib import Path

import numpy as np
import pytest

from gcs.brain.trackers import TrackerPair
from gcs.scenario import ScenarioError, load_toml, parse_scenario
from lab.offline import run_offline
from tracker import GLMBFilter
from tracker.partitioned import PartitionedGLMBFilter

SCENARIO = "scenarios/paper-horizontal.toml"


def _doc(**targets):
    doc = load_toml(SCENARIO)
    doc.setdefault("tracker", {}).setdefault("targets", {}).update(targets)
    return doc


def test_the_key_is_read_and_refused_with_imm():
    assert not parse_scenario(load_toml(SCENARIO)).targets_partitioned
    assert parse_scenario(_doc(partitioned=True)).targets_partitioned
    with pytest.raises(ScenarioError, match=r"tracker.targets.partitioned.*imm"):
        parse_scenario(_doc(partitioned=True, motion="imm"))
    with pytest.raises(ScenarioError, match="partitioned"):
        parse_scenario(_doc(partitioned="yes"))


def test_the_tracker_pair_builds_the_filter_asked_for():
    sc = parse_scenario(_doc(partitioned=True))
    pair = TrackerPair(sc.tracker_agents, sc.tracker_targets, bounds=sc.mission.area.bounds_m,
                       rng=np.random.default_rng(0), partitioned_targets=True)
    assert isinstance(pair.target_filter, PartitionedGLMBFilter) and isinstance(pair.agent_filter, GLMBFilter)


@pytest.mark.parametrize("seed", [1, 2])
def test_an_offline_mission_with_the_partitioned_target_filter(tmp_path, seed):
    """The paper's mission flown with each target filter: both complete, and the target
    tracks are as good (within 1.5 m of OSPA)."""
    results = {}
    for partitioned in (False, True):
        path = tmp_path / f"s{int(partitioned)}.toml"
        text = Path(SCENARIO).read_text()
        path.write_text(text.replace("[tracker.targets]", f"[tracker.targets]\npartitioned = {str(partitioned).lower()}", 1))
        results[partitioned] = run_offline(path, seed=seed, keep_history=False).metrics
    for m in results.values():
        assert m["completed"] and m["t_complete_s"] is not None
    print({k: (m["targets"], m["t_complete_s"]) for k, m in results.items()})
    assert results[True]["targets"]["ospa_mean_m"] <= results[False]["targets"]["ospa_mean_m"] + 1.5
