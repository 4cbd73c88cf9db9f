"""Small mission scenarios shared by the ground station and lab tests (the simulator tests
have their own, closer fixture of the same name)."""

import textwrap

import pytest


def small_scenario(*, agents, targets, density=0.15, seed=4, clutter=5.0, faults="", duration=400.0,
                   spare="closest", extra="", run_extra=""):
    """Scenario text: 2 km x 1.2 km, 50 m cells, the given agents ((x, y)) and targets ((x, y, vx, vy))."""
    parts = [textwrap.dedent(f"""\
        [area]
        origin = {{ lat = 33.2140, lon = -87.5440, alt = 0.0 }}
        bounds_m = [0.0, 0.0, 2000.0, 1200.0]
        cell_m = 50.0

        [obstacles]
        random_density = {density}
        seed = {seed}
        """)]
    for x, y in agents:
        parts.append(f"[[agents]]\nx = {x}\ny = {y}\nheading_deg = 90.0\nspeed = 25.0\nalt = 100.0\n\n")
    for x, y, vx, vy in targets:
        parts.append(f"[[targets]]\nx = {x}\ny = {y}\nvx = {vx}\nvy = {vy}\n\n")
    parts.append(textwrap.dedent(f"""\
        [sensor]
        rate_hz = 1.0
        p_detect = 0.95
        sigma_m = 10.0
        clutter_rate = {clutter}

        [tracker.agents]
        sigma_accel = 8.0
        clutter_rate = {clutter}

        [tracker.targets]
        sigma_accel = 3.0
        clutter_rate = {clutter}

        [planner]
        spare_agents = "{spare}"

        [run]
        duration_s = {duration}
        seed = 3
        """))
    parts.append(run_extra + ("\n" if run_extra else ""))
    if faults:
        parts.append(faults)
    parts.append(extra)
    return "".join(parts)


@pytest.fixture
def write_scenario(tmp_path):
    def write(name="s.toml", **kw):
        path = tmp_path / name
        path.write_text(small_scenario(**kw))
        return path
    return write
