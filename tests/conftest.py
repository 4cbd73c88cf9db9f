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


#: The longest test files, about longest first (seconds of one worker, summed over the file's tests,
#: from `pytest --junitxml` of the whole suite on the 2-core machine under load; a quiet
#: machine takes about half). `make test` hands whole files to its two workers in the order
#: of the collection (pytest-xdist's `--no-loadscope-reorder`; by default it hands out the
#: files with the most tests first, which left the one-test loopback files, the longest of
#: all, to the end: 20-45 s of one worker idle while the other finished them). While the first
#: file's pools and Dask workers (two more processes) run, the other worker has the
#: lockstep files, which do not run against the clock, so no loopback test starts beside
#: them. Only the order changes; a file not listed runs after these, in the usual order.
LONGEST_FILES = (
    "tests/lab/test_parallel_seeds.py",  # 237
    "tests/lab/test_offline_ground.py",  # 118
    "tests/planner/test_loiter_station.py",  # 80
    "tests/lab/test_offline.py",  # 70
    "tests/planner/test_flight_model.py",  # 69
    "tests/gcs/test_asterix_live.py",  # 125 (less 50: its refusals now share one interpreter)
    "tests/lab/test_live_demo.py",  # 108
    "tests/vehicle_sim/test_sim_cli_mavproxy.py",  # 105
    "tests/lab/test_cli_offline.py",  # 64
    "tests/vehicle_sim/test_sim_guidance_l1.py",  # 61
    "tests/gcs/test_live_end.py",  # 61
    "tests/view/test_view_browser.py",  # 57
    "tests/gcs/test_mavproxy_watch.py",  # 57
    "tests/gcs/test_feed_hostile_live.py",  # 56
    "tests/lab/test_live_reboot.py",  # 55
    "tests/lab/test_cli_view.py",  # 55
    "tests/lab/test_offline_resume.py",  # 53
    "tests/lab/test_first_hour.py",  # 51
    "tests/lab/test_live_faults.py",  # 50
    "tests/gcs/test_live_released.py",  # 49
    "tests/vehicle_sim/test_sim_world_faults.py",  # 48
    "tests/lab/test_bench_safety.py",  # 45
    "tests/vehicle_sim/test_sim_params.py",  # 44
    "tests/vehicle_sim/test_sim_battery.py",  # 39
    "tests/gcs/test_live_px4.py",  # 37
    "tests/gcs/test_live_ground_start.py",  # 37
    "tests/vehicle_sim/test_sim_ground.py",  # 36
    "tests/gcs/test_brain_tracker_mode.py",  # 35
    "tests/gcs/test_brain_stability.py",  # 35
    "tests/lab/test_offline_safety.py",  # 34
    "tests/gcs/test_live_restart.py",  # 34
    "tests/gcs/test_live_params.py",  # 33
    "tests/gcs_mavlink/test_gcs_mav_bench.py",  # 31
    "tests/vehicle_sim/test_sim_asterix.py",  # 30
    "tests/vehicle_sim/test_sim_fence.py",  # 29
    "tests/gcs/test_asterix_loopback.py",  # 29
    "tests/gcs/test_live_operator.py",  # 27
    "tests/gcs/test_feed_auth.py",  # 27
    "tests/lab/test_sweep.py",  # 27
    "tests/lab/test_cli_plan.py",  # 24
    "tests/gcs/test_live_report_truth.py",  # 24
    "tests/lab/test_offline_popup.py",  # 21
    "tests/lab/test_flown_corner.py",  # 20
    "tests/gcs/test_feed_fuzz.py",  # 19
    "tests/gcs_mavlink/test_gcs_mav_hostile.py",  # 18
    "tests/vehicle_sim/test_sim_px4.py",  # 17
)


def pytest_collection_modifyitems(config, items):
    # A stable sort: each file's tests keep their order, and so do the files not listed.
    rank = {path: i for i, path in enumerate(LONGEST_FILES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))
