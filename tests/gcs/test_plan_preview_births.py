"""``swarm-gcs plan`` plans what the ground station's first plan would: targets present at
the start only, with the scenario's target indices."""

import numpy as np

from gcs.brain import Brain
from gcs.plan_preview import initial_plan
from gcs.scenario import load_scenario


def test_targets_born_later_are_not_planned_and_indices_stay_the_scenario_s(write_scenario, tmp_path):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0), (300.0, 600.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0), (1000.0, 600.0, 0.0, 0.0)),
                          density=0.0)
    text = path.read_text().replace("x = 1000.0\ny = 600.0\n", "x = 1000.0\ny = 600.0\nt_birth = 100.0\n")
    path.write_text(text)
    sc = load_scenario(path)
    assert sc.mission.targets[2].t_birth == 100.0
    ip = initial_plan(sc, workers=1)
    got = {a.agent: a.target for a in ip.plan.assignments}
    assert 2 not in got.values() and 2 in ip.plan.unassigned_targets
    assert ip.plan.cost.shape == (3, 3) and np.all(np.isinf(ip.plan.cost[:, 2]))
    for a in ip.plan.assignments:
        np.testing.assert_allclose(a.waypoints[-1], [sc.mission.targets[a.target].x, sc.mission.targets[a.target].y])
    # The same assignment the brain's first plan makes.
    first = Brain(sc, rng=np.random.default_rng(0)).start(0.0)
    assert {o.agent: o.target_id for o in first} == got
