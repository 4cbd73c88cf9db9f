"""The report's map figures stay readable for a large swarm: one legend entry per vehicle up
to LEGEND_VEHICLES_MAX, one for all of them past it."""

import matplotlib.pyplot as plt
import pytest

from gcs import report
from lab.offline import run_offline
from lab.scenario_large import LargeSwarmSpec, large_swarm_toml


def _legend_of(monkeypatch, draw, *args):
    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    draw(*args)
    (fig,) = figures
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    plt.figure(fig.number)
    plt.close("all")
    return texts


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for n in (report.LEGEND_VEHICLES_MAX, 40):
        path = tmp_path_factory.mktemp(f"n{n}") / "large.toml"
        path.write_text(large_swarm_toml(LargeSwarmSpec(agents=n, targets=n, area_km=8.0, obstacle_density=0.05)))
        out[n] = run_offline(path, seed=1, duration_s=6.0, keep_history=True).record()
    return out


@pytest.mark.parametrize("figure", ["_plans_figure", "_truth_figure"])
def test_vehicles_get_their_own_legend_entries_up_to_the_limit_and_one_past_it(runs, tmp_path, monkeypatch, figure):
    n = report.LEGEND_VEHICLES_MAX
    few = _legend_of(monkeypatch, getattr(report, figure), runs[n], tmp_path / "few.png")
    assert [t for t in few if t.startswith("v")] == [f"v{i + 1}" for i in range(n)]
    many = _legend_of(monkeypatch, getattr(report, figure), runs[40], tmp_path / "many.png")
    assert not [t for t in many if t.startswith("v")]
    assert "40 vehicles (v1-v40, colours repeat every 10)" in many and len(many) <= 5
    assert report._marker_size(40) < report._marker_size(n) == 9.0
