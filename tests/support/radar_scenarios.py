"""A small radar scenario for the ASTERIX tests (2 km x 1.2 km, a radar about 8 km south-west)."""

import textwrap

RADAR_SENSOR = """[sensor]
kind = "radar"
position = { lat = 33.1500, lon = -87.5900, alt = 30.0 }
rotation_period_s = 1.0
sigma_range_m = 10.0
sigma_azimuth_deg = 0.15
sac = 12
sic = 34
sectors = 8
p_detect = 0.9
clutter_rate = 6.0
"""


def radar_scenario_text(*, agents, targets, duration=400.0, density=0.15, seed=4) -> str:
    """Scenario text: the given agents ((x, y)) and targets ((x, y, vx, vy)), seen by the radar."""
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
    parts.append(RADAR_SENSOR + "\n")
    parts.append(textwrap.dedent(f"""\
        [tracker.agents]
        sigma_accel = 8.0
        sigma_meas_m = 25.0
        clutter_rate = 6.0

        [tracker.targets]
        sigma_accel = 3.0
        sigma_meas_m = 25.0
        clutter_rate = 6.0

        [run]
        duration_s = {duration}
        seed = 3
        """))
    return "".join(parts)
