"""A newcomer's first hour: what a new user runs into first, each case as it was reported.

Every test here failed before the change it guards (compile on the first plan, link
errors as tracebacks, a wall timeout that did not bound discovery, exit code 0 for a run
that heard nothing, a damaged first line that lost a whole recording, numbering and
help text explained nowhere).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_each import cli_each

from feedwire import encode_scan
from gcs.feeds import recorded_chunks, recording_kind
from lab.ports import free_udp_port

ROOT = Path(__file__).parents[2]
ENV = dict(os.environ, MAVLINK20="1")
ONE_AGENT = ROOT / "scenarios" / "paper-fig1-one-agent.toml"


def _cli(*args, timeout=120, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "lab.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=ENV)


def _main(capsys, *args) -> tuple[int, str, str]:
    """``swarm-gcs ARGS`` in this process (the imports are paid once): exit code, out, err."""
    from lab.cli import main

    try:
        rc = main([str(a) for a in args])
    except SystemExit as exc:   # --help, --version
        rc = int(exc.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def _closed_tcp_port() -> int:
    """A TCP port on loopback that nothing listens on (bound, then released)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_kernels_are_compiled_ahead_so_the_first_plan_and_scan_load_machine_code():
    # make install and make test run `python -m lab.warmup`; a fresh process must then find
    # every kernel of the planner and the tracker in numba's cache: hits, no compile.
    code = ("from planner import warmup as pw\n"
            "from tracker import warmup as tw\n"
            "import importlib\n"
            "pw.warm_up(); tw.warm_up()\n"
            "out = {}\n"
            "for mod, names in (('', pw.compiled_kernels()), ('', tw.compiled_kernels())):\n"
            "    for n in names:\n"
            "        m, _, f = (mod + '.' + n).lstrip('.').rpartition('.')\n"
            "        k = getattr(importlib.import_module(m), f)\n"
            "        if k.signatures:\n"
            "            out[n] = (sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values()))\n"
            "print(out)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    stats = eval(proc.stdout.strip())  # noqa: S307 - our own subprocess's dict literal
    grid = {f"planner._grid_search.{n}" for n in ("astar", "distance_field", "field_path", "prune_path", "segment_clear")}
    assert grid <= set(stats), stats
    assert "planner._forward_search.forward_search" in stats, stats
    assert "planner._flight_kernel.fly_from" in stats, stats
    assert "planner._track_check.loiter_hits" in stats, stats
    assert any(n.startswith("tracker.gibbs.") for n in stats), stats
    assert all(hits >= 1 and misses == 0 for hits, misses in stats.values()), stats


def test_a_link_that_cannot_open_is_one_line_naming_the_url_exit_4_and_a_run_folder(tmp_path):
    url = f"tcp:127.0.0.1:{_closed_tcp_port()}"
    out = tmp_path / "run"
    (rc, err), (rc_bad, err_bad) = cli_each(
        ("run", ONE_AGENT, "--connect", url, "--feed-listen", f"127.0.0.1:{free_udp_port()}", "--out", out),
        ("run", ONE_AGENT, "--connect", "bogus:127.0.0.1:1", "--out", tmp_path / "r2"), env=ENV)
    assert rc == 4, err
    assert "Traceback" not in err
    first = err.splitlines()[0]
    assert first.startswith("swarm-gcs: MAVLink link:") and url in first
    assert (out / "scenario.toml").exists() and (out / "report.md").exists()
    m = json.loads((out / "metrics.json").read_text())["live"]
    assert m["ended_by"] == "link error" and url in m["error"]
    assert rc_bad == 2 and "Traceback" not in err_bad and "bogus" in err_bad


def test_the_wall_timeout_bounds_discovery_too_and_no_vehicle_exits_3_with_a_warning(tmp_path):
    out = tmp_path / "run"
    t0 = time.monotonic()
    proc = _cli("run", ONE_AGENT, "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--feed-listen",
                f"127.0.0.1:{free_udp_port()}", "--discover", "120", "--wall-timeout", "3", "--out", out)
    wall = time.monotonic() - t0
    # 3 s of run plus the interpreter's start and the report (seconds; tens on a loaded
    # machine), far below the 120 s discovery wait it used to add.
    assert wall < 60.0, wall
    assert proc.returncode == 3, proc.stdout + proc.stderr
    m = json.loads((out / "metrics.json").read_text())["live"]
    assert m["ended_by"] == "wall timeout" and m["vehicles_heard"] == []
    assert any("no vehicle answered" in w for w in m["warnings"])
    assert "Warning: no vehicle answered" in (out / "report.md").read_text()
    assert "warning: no vehicle answered" in proc.stdout


def test_ctrl_c_exits_130_with_the_run_folder_written(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "lab.cli", "run", str(ONE_AGENT), "--connect",
                             f"udpin:127.0.0.1:{free_udp_port()}", "--feed-listen", f"127.0.0.1:{free_udp_port()}",
                             "--discover", "60", "--out", str(out)], cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while not (out / "events.jsonl").exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert (out / "events.jsonl").exists(), "the run never started"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 130, err
    assert json.loads((out / "metrics.json").read_text())["live"]["ended_by"] == "interrupted"


def _scan_lines(n: int) -> list[bytes]:
    return [encode_scan(sensor="s", seq=k, t=float(k), detections=[[100.0 + k, 200.0]])[0] for k in range(n)]


def test_a_damaged_first_line_does_not_make_a_json_recording_look_like_asterix(tmp_path, capsys):
    lines = _scan_lines(6)
    data = b"\x00\x17{garbage cut by a kill\n" + b"\n".join(lines) + b"\n"
    assert recording_kind(data) == "json"
    feed = tmp_path / "feed.jsonl"
    feed.write_bytes(data)
    for extra in ((), ("--feed-format", "json")):
        rc, out, err = _main(capsys, "track", feed, "--scenario", ONE_AGENT, *extra)
        assert rc == 0, err
        assert len(out.splitlines()) == 6
        assert "6 scans tracked (json recording); rejected: json 1" in err
    rc, _, err = _main(capsys, "track", feed, "--scenario", ONE_AGENT, "--feed-format", "asterix")
    assert rc == 2 and "radar" in err


def test_a_damaged_asterix_datablock_keeps_the_good_ones_after_it():
    def block(cat: int, payload: bytes) -> bytes:
        return bytes([cat]) + (3 + len(payload)).to_bytes(2, "big") + payload

    good = [block(48, b"\x01\x02\x03\x04"), block(34, b"\x05\x06"), block(48, b"\x07" * 9), block(48, b"\x08")]
    damaged = b"\x30\xff\xff\x00\x01"   # CAT048 claiming 65535 octets: cannot be right
    kind, chunks = recorded_chunks(good[0] + damaged + good[1] + good[2] + good[3])
    assert kind == "asterix"
    assert chunks == [good[0], damaged, good[1], good[2], good[3]]
    assert recorded_chunks(b"".join(good), kind="asterix")[1] == good


def test_one_numbering_everywhere_and_the_legend_in_help(capsys):
    rc, plan_out, err = _main(capsys, "plan", ROOT / "scenarios" / "paper-fig2-four-agents.toml")
    assert rc == 0, err
    rows = [x.strip() for x in plan_out.splitlines()[1:]]
    assert rows and all(x.startswith("v") and " -> T" in x for x in rows if "->" in x)
    assert not any("agent" in x or "sysid" in x for x in rows)
    rc_top, top, _ = _main(capsys, "--help")
    rc_run, run, _ = _main(capsys, "run", "--help")
    assert rc_top == rc_run == 0
    for text in (top, run):
        assert "numbering:" in text and "v<sysid>" in text and "exit codes:" in text
        assert "3 run: no vehicle answered" in text and "130 interrupted" in text


def test_status_line_shows_the_asterix_counters():
    from gcs.live.status import status_line

    class _Brain:
        t, targets, assignment, captured, agent_estimates, target_estimates = 12.0, None, {}, {}, (), ()

        class scenario:
            class mission:
                class area:
                    origin = None

    status = {"scans_accepted": 7, "scans_rejected": {"json": 1},
              "asterix": {"datagrams": 21, "plots": 140, "north_markers": 7}}
    line = status_line(_Brain(), {}, status, rate=1.0, n=1, uploads=0, in_flight=0)
    assert "scans 7 (bad 1) dg 21 plots 140 nm 7" in line and "v1:--" in line


def _all_actions(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from ((f"{name} {a}", h) for a, h in _all_actions(sub))
        elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            yield "/".join(action.option_strings) or action.dest, action.help


def test_every_option_and_argument_is_described_and_version_is_there(capsys):
    from lab.cli import _parser

    missing = [name for name, text in _all_actions(_parser()) if not text]
    assert not missing, f"no help text: {missing}"
    from vehicle_sim.cli import build_parser

    missing = [name for name, text in _all_actions(build_parser()) if not text]
    assert not missing, f"swarm-sim: no help text: {missing}"
    assert _main(capsys, "--version")[1].startswith("swarm-gcs ")
    sim = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--version"], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert sim.stdout.startswith("swarm-sim ")
    assert "runs/<UTC time>-sim" in subprocess.run([sys.executable, "-m", "vehicle_sim.cli", "--help"],
                                                    capture_output=True, text=True, timeout=60, cwd=ROOT).stdout


@pytest.mark.parametrize("name", ["planner", "tracker", "sim", "mission", "soak", "radar"])
def test_bench_subcommands_name_themselves_as_invoked(name, capsys):
    from lab.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["bench", name, "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: swarm-gcs bench {name}")


def test_swarm_sim_without_telemetry_announces_no_ports(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", str(ONE_AGENT), "--no-telemetry", "--speedup",
                           "inf", "--duration", "3", "--out", str(tmp_path / "sim")], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, env=ENV)
    assert proc.returncode == 0, proc.stderr
    assert "no MAVLink telemetry" in proc.stdout and "ports" not in proc.stdout
