"""The replan trigger names every reason."""

import numpy as np
import pytest

from planner.replan import PlanBasis, replan_decision

BASIS = PlanBasis(target_ids=(0, 1, 2), target_xy=np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]]),
                  agent_ids=(1, 2))


def test_nothing_changed():
    d = replan_decision(BASIS, target_ids=(0, 1, 2), target_xy=[[10.0, 0.0], [100.0, 49.9], [200.0, 0.0]],
                        agent_ids=(1, 2), move_threshold_m=50.0)
    assert not d.replan and d.reasons == ()


def test_move_at_threshold_triggers():
    d = replan_decision(BASIS, target_ids=(0, 1, 2), target_xy=[[30.0, 40.0], [100.0, 0.0], [200.0, 0.0]],
                        agent_ids=(1, 2), move_threshold_m=50.0)
    assert d.replan and d.moved == (0,) and d.reasons == ("target 0 moved 50 m",)


def test_every_cause_is_listed():
    d = replan_decision(BASIS, target_ids=(0, 2, 7), target_xy=[[0.0, 0.0], [300.0, 0.0], [5.0, 5.0]],
                        agent_ids=(2, 3), move_threshold_m=50.0)
    assert d.replan
    assert d.moved == (2,) and d.appeared == (7,) and d.vanished == (1,)
    assert d.agents_lost == (1,) and d.agents_joined == (3,)
    assert d.reasons == ("target 2 moved 100 m", "target 7 appeared", "target 1 vanished",
                         "agent 1 lost", "agent 3 joined")


def test_validation():
    with pytest.raises(ValueError):
        PlanBasis(target_ids=(0, 0), target_xy=np.zeros((2, 2)), agent_ids=())
    with pytest.raises(ValueError):
        replan_decision(BASIS, target_ids=(0,), target_xy=np.zeros((2, 2)), agent_ids=(), move_threshold_m=50.0)
