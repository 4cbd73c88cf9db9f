"""Scenario validation of the simulator's sections; errors name the key."""

from __future__ import annotations

import pytest

from planner.schema import ScenarioError
from vehicle_sim.scenario import FaultConfig, LinkLossWindow, SensorConfig, load_sim_scenario


def test_defaults(write_scenario):
    sc = load_sim_scenario(write_scenario())
    assert sc.sensor == SensorConfig(rate_hz=1.0, p_detect=0.95, sigma_m=10.0, clutter_rate=20.0)
    assert sc.faults == FaultConfig()
    assert sc.run.seed == 3 and len(sc.mission.agents) == 2
    assert sc.planner.acceptance_radius_m == 50.0


def test_full_sections(write_scenario):
    sc = load_sim_scenario(write_scenario("""
        [sensor]
        rate_hz = 2.0
        p_detect = 0.8
        sigma_m = 5.0
        clutter_rate = 3.0
        name = "hawk"
        [faults]
        packet_loss = 0.1
        events = [ { t = 120.0, kind = "kill", agent = 1 },
                   { t = 10.0, kind = "link_loss", t_end = 20.0 },
                   { t = 30.0, kind = "link_loss", t_end = 35.0, agent = 0 } ]
        [planner]
        acceptance_radius_m = 30.0
        some_gcs_setting = "the GCS validates its own section"
        [tracker.targets]
        anything = 1
    """))
    assert sc.sensor == SensorConfig(2.0, 0.8, 5.0, 3.0, "hawk")
    assert sc.faults.kills[0].t == 120.0 and sc.faults.kills[0].agent == 1
    assert sc.faults.link_loss == (LinkLossWindow(10.0, 20.0, None), LinkLossWindow(30.0, 35.0, 0))
    assert sc.faults.packet_loss == 0.1
    assert sc.faults.link_down(1, 15.0) and not sc.faults.link_down(1, 32.0) and sc.faults.link_down(0, 32.0)
    assert not sc.faults.link_down(0, 20.0)  # t_end is exclusive
    assert sc.planner.acceptance_radius_m == 30.0


@pytest.mark.parametrize("extra,key", [
    ("[sensor]\nrate_hz = 0.0\n", "sensor.rate_hz"),
    ("[sensor]\np_detect = 1.5\n", "sensor.p_detect"),
    ("[sensor]\nsigma_m = -1.0\n", "sensor.sigma_m"),
    ("[sensor]\nclutter_rate = \"lots\"\n", "sensor.clutter_rate"),
    ("[sensor]\nrate_hx = 1.0\n", "sensor.rate_hx"),
    ("[faults]\npacket_loss = 1.0\n", "faults.packet_loss"),
    ("[faults]\nevents = [ { t = 1.0, kind = \"explode\", agent = 0 } ]\n", "faults.events[0].kind"),
    ("[faults]\nevents = [ { t = 1.0, kind = \"kill\", agent = 2 } ]\n", "faults.events[0].agent"),
    ("[faults]\nevents = [ { t = 1.0, kind = \"kill\" } ]\n", "faults.events[0].agent"),
    ("[faults]\nevents = [ { t = -1.0, kind = \"kill\", agent = 0 } ]\n", "faults.events[0].t"),
    ("[faults]\nevents = [ { t = 5.0, kind = \"link_loss\", t_end = 5.0 } ]\n", "faults.events[0].t_end"),
    ("[faults]\nevents = [ { t = 5.0, kind = \"kill\", agent = 0, colour = 1 } ]\n", "faults.events[0].colour"),
    ("[faults]\nkill = 3\n", "faults.kill"),
    ("[weather]\nwind = 3\n", "weather"),
    ("[planner]\nacceptance_radius_m = 0.0\n", "planner.acceptance_radius_m"),
])
def test_errors_name_the_key(write_scenario, extra, key):
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(extra))
    assert exc.value.key == key
    assert str(exc.value).startswith(key + ":")


def test_non_table_gcs_section_and_bad_run(write_scenario):
    BASE = write_scenario.base
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(base="tracker = 3\n" + BASE))
    assert exc.value.key == "tracker"
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(base=BASE.replace("duration_s = 600.0", "duration_s = -5.0")))
    assert exc.value.key == "run.duration_s"


def test_agent_errors_come_from_planner(write_scenario):
    base = open(write_scenario()).read().replace("speed = 20.0", "speed = -3.0")
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(base=base))
    assert exc.value.key == "agents[1].speed"


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_sim_scenario(tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[area\n")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_sim_scenario(p)
