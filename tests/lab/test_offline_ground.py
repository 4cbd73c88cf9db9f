"""The offline runner starts aircraft parked on the ground as the live ground station does:
each is armed and takes off once ready, is flown its mission once airborne, and one that
never gets ready is given up, its target going to the spare."""

import numpy as np
import pytest

from lab.offline import run_offline

AGENTS = ((100.0, 300.0), (100.0, 900.0), (100.0, 600.0))
TARGETS = ((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0))


def _ground(*rows):
    return "".join(f"\n[[sim.agents]]\nagent = {a}\non_ground = true\ngps_fix_s = {fix}\n" for a, fix in rows)


@pytest.mark.parametrize("seed", [1, 2])
def test_aircraft_on_the_ground_take_off_when_ready_and_the_mission_completes(write_scenario, seed):
    path = write_scenario(agents=AGENTS[:2], targets=TARGETS, density=0.05, extra=_ground((0, 6.0), (1, 12.0)))
    m = run_offline(path, seed=seed).metrics
    assert m["completed"], m
    g = {row["agent"]: row for row in m["ground_start"]}
    for a, fix in ((0, 6.0), (1, 12.0)):
        # Ready at the fix, armed at once (the runner checks every telemetry tick), climbing
        # straight at 25 sin(15 deg) = 6.5 m/s to 100 m after a 25 m/s roll at 3 m/s^2.
        assert g[a]["phase"] == "airborne" and g[a]["t_ready_s"] == fix
        assert fix <= g[a]["t_armed_s"] <= fix + 0.3 and g[a]["t_takeoff_s"] == g[a]["t_armed_s"]
        climb = 25.0 / 3.0 + 100.0 / (25.0 * np.sin(np.radians(15.0)))
        assert g[a]["t_takeoff_alt_s"] - g[a]["t_takeoff_s"] == pytest.approx(climb, abs=1.0)
    # Nobody reached a target before taking off.
    assert all(t is None or t > g[a]["t_takeoff_alt_s"] for a, t in enumerate(m["capture_t_s"][:2]))


def test_a_never_ready_aircraft_is_given_up_and_its_target_goes_to_the_spare(write_scenario):
    path = write_scenario(agents=AGENTS, targets=TARGETS, density=0.0, spare="loiter", extra=_ground((1, -1)))
    run = run_offline(path, seed=3, duration_s=400.0)
    m = run.metrics
    assert set(m["given_up_agents"]) == {"1"} and "GPS 1: Bad fix" in m["given_up_agents"]["1"]
    assert m["completed"], m
    took = [o for o in run.orders if o.agent == 2 and o.target_id == 1]
    assert took and took[0].t <= 120.0 + 5.0 + 1.0
    assert not [o for o in run.orders if o.agent == 1 and o.t > 0.0]


def test_offline_fences_follow_run_fence_and_a_breach_releases_the_agent(tmp_path):
    """``[run] fence = "area+obstacles"`` on the bundled street grid: aircraft circling targets
    beside buildings breach, fly RTL and are released (no order after it); with the area
    alone (the default) nothing breaches and the flight is the same as with no fence."""
    import re
    from pathlib import Path

    base = (Path(__file__).parents[2] / "scenarios" / "streets-grid.toml").read_text()

    def with_fence(fence):
        p = tmp_path / f"{fence.replace('+', '_')}.toml"
        p.write_text(re.sub(r"(?m)^\[run\]\n", f'[run]\nfence = "{fence}"\n', base, count=1))
        return p

    # The breaches come in the first two minutes; a run whose agents were released never
    # completes, so it is cut there rather than flown to the file's 600 s.
    fenced = run_offline(with_fence("area+obstacles"), seed=1, duration_s=150.0)
    m = fenced.metrics
    assert sum(m["fence_breaches"]) > 0 and m["released_agents"], m["fence_breaches"]
    for agent, why in m["released_agents"].items():
        assert "Fence breached" in why and "RTL" in why
    # Nothing is ordered to a released agent after its release (it flies RTL on its own).
    for agent, t in m["released_t_s"].items():
        assert not [o for o in fenced.orders if o.agent == int(agent) and o.t > t], agent
    area = run_offline(with_fence("area"), seed=1).metrics
    none = run_offline(with_fence("none"), seed=1).metrics
    assert sum(area["fence_breaches"]) == 0 and not area["released_agents"]
    assert (area["t_complete_s"], area["path_flown_m"]) == (none["t_complete_s"], none["path_flown_m"])
