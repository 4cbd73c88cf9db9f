"""``swarm-gcs view RUN_DIR`` serves a replay of a run folder until Ctrl-C; bad folders and
bad addresses are refused with a clear message (exit 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from cli_each import cli_each

ROOT = Path(__file__).parents[2]
SCENARIO = ROOT / "scenarios" / "paper-fig1-one-agent.toml"


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "lab.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _terminal_sigint() -> None:
    """In the child before exec: SIGINT at its default and not blocked."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_view_serves_a_replay_of_an_offline_folder_until_ctrl_c(tmp_path):
    out = tmp_path / "off"
    r = _cli("offline", SCENARIO, "--out", out)
    assert r.returncode == 0, r.stderr
    # Started as from a terminal, with Ctrl-C at its default: a child inherits an ignored or
    # blocked SIGINT, and the suite's worker processes were seen to pass one on (the view
    # then never saw Ctrl-C, in three suite runs, never alone).
    p = subprocess.Popen([sys.executable, "-m", "lab.cli", "view", str(out), "--for", "60"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=ROOT, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                         preexec_fn=_terminal_sigint)
    try:
        line = p.stdout.readline()
        assert line.startswith("view: http://127.0.0.1:"), line + p.stderr.read()
        url = line.split()[1]
        base = url.split("/#")[0]
        assert "replay of" in line and "feed time" in line
        with urllib.request.urlopen(base + "/", timeout=5) as resp:
            assert b"<canvas" in resp.read()
        with urllib.request.urlopen(base + "/state.json", timeout=5) as resp:
            state = json.loads(resp.read())
        assert state["mode"] == "replay"
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        assert p.wait(15) == 0
        assert time.monotonic() - t0 < 10.0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)


def test_view_refuses_what_is_not_a_run_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (rc, err), (rc_empty, err_empty) = cli_each(("view", tmp_path / "nowhere"), ("view", tmp_path / "empty"))
    assert rc == 2 and "nowhere" in err, err
    assert rc_empty == 2 and "scenario.toml" in err_empty, err_empty


def test_bad_view_addresses_are_refused(tmp_path):
    (rc_run, err_run), (rc_demo, err_demo) = cli_each(
        ("run", SCENARIO, "--view", "127.0.0.1:http", "--out", tmp_path / "r", "--wall-timeout", "5"),
        ("demo", SCENARIO, "--view", "127.0.0.1:99999", "--out", tmp_path / "d"))
    assert rc_run == 2 and "not a number" in err_run, err_run
    assert rc_demo == 2 and "0-65535" in err_demo, err_demo
