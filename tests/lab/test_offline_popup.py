"""Pop-up obstacles in the offline runner: the simulator's ``[faults]`` obstacle reaches the
brain through the sensor's feed, in the feed's order, as the live ground station gets it;
the one agent whose mission crosses it is planned again within one replan period and flies
around it, the others are sent nothing, and the run records the live run's ``obstacle``
event.

Three agents fly east in the open to three static targets; at t = 10 s an obstacle of
100 m x 200 m appears across the middle agent's line, 650 m ahead of it.
"""

import json

import numpy as np
import pytest

from lab.offline import run_offline

RECT = (1200.0, 500.0, 1300.0, 700.0)
T_POPUP = 10.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_feed_obstacle_replans_only_the_agent_it_blocks_and_it_flies_around(write_scenario, seed):
    faults = f"[faults]\nevents = [ {{ t = {T_POPUP}, kind = \"obstacle\", rect = {list(RECT)}, id = \"mast\" }} ]\n\n"
    path = write_scenario(agents=((300.0, 300.0), (300.0, 600.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 600.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)),
                          density=0.0, clutter=1.0, faults=faults, duration=150.0)
    run = run_offline(path, seed=seed)
    period = run.scenario.planner.replan_period_s

    popups = [e for e in run.events if e["kind"] == "obstacle"]
    assert len(popups) == 1
    e = popups[0]
    assert e["name"] == "mast" and e["rect"] == list(RECT) and e["source"] == "feed"
    assert e["cells"] == 2 * 4 and e["touched"] == [2] and e["inside"] == []       # sysid 2: agent 1
    assert T_POPUP <= e["t"] < T_POPUP + 1.5                                         # the next scan's instant

    # feed.jsonl has the report where it arrived: after the scans before it, before the
    # scan of its instant, with the next seq of the sensor's one sequence.
    lines = [json.loads(line) for line in run.feed_lines]
    k = [i for i, d in enumerate(lines) if d["type"] == "obstacle"]
    assert len(k) == 1 and lines[k[0]]["id"] == "mast" and lines[k[0]]["rect"] == list(RECT)
    assert [d["seq"] for d in lines] == sorted(d["seq"] for d in lines)
    assert lines[k[0] + 1]["t"] == lines[k[0]]["t"] == e["t"]

    # Only agent 1 is sent a new mission, within one replan period, and it avoids the rectangle.
    later = [o for o in run.orders if o.t >= T_POPUP]
    assert {o.agent for o in later} == {1}
    first = min(later, key=lambda o: o.t)
    assert first.t <= e["t"] + period + 1e-6
    x0, y0, x1, y1 = RECT

    def inside(xy):
        return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)

    dense = np.linspace(0.0, 1.0, 50)
    wps = first.waypoints
    legs = np.vstack([a + dense[:, None] * (b - a) for a, b in zip(wps[:-1], wps[1:])])
    assert not inside(legs).any()

    # Flown: nobody inside it at any scan, no obstacle entry at all (the map had none
    # before), and every target reached.
    for snap in run.truth:
        assert not inside(snap["agents"][snap["agent_alive"]]).any(), snap["t"]
    m = run.metrics
    assert m["obstacle_entries"] == 0
    assert m["completed"]
