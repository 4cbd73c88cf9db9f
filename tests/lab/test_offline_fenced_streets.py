"""Plans a fenced aircraft can fly: the bundled street grid with its buildings as exclusion
fences, paths fitted to ArduPlane's L1 and loiters joined from outside (the aircraft fly
L1). The seeds are those on which the ground station's plans once breached a fence (an
aircraft released to RTL each time): seed 5 by a turn-around predicted into a building
20 s ahead, seed 17 by a loiter predicted 5 m from one, seed 20 by a first version of the
rule that mended 17 (an aircraft held on a circle its target had left)."""

import re
from pathlib import Path

import pytest

from lab.offline import run_offline


@pytest.fixture(scope="module")
def fenced_grid(tmp_path_factory) -> Path:
    base = (Path(__file__).parents[2] / "scenarios" / "streets-grid.toml").read_text()
    text = re.sub(r"(?m)^\[planner\]\n", '[planner]\npath_model = "fitted"\n', base, count=1)
    text = re.sub(r"(?m)^\[run\]\n", '[run]\nfence = "area+obstacles"\n', text, count=1)
    assert 'path_model = "fitted"' in text and 'fence = "area+obstacles"' in text
    assert "[sim]" not in text
    path = tmp_path_factory.mktemp("fenced") / "streets-grid-fenced.toml"
    path.write_text(text + '\n[sim]\nguidance = "l1"\n')
    return path


@pytest.mark.parametrize("seed", [5, 17, 20])
def test_the_fenced_street_grid_is_flown_without_a_breach_and_completes(fenced_grid, seed):
    m = run_offline(fenced_grid, seed=seed, duration_s=200.0).metrics
    assert sum(m["fence_breaches"]) == 0 and not m["released_agents"], (m["fence_breaches"], m["released_agents"])
    assert m["obstacle_entries_transit"] == 0
    assert m["completed"] and m["t_complete_s"] < 120.0, m["t_complete_s"]
