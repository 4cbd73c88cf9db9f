"""Input never names a file and is never executed.

A feed whose sensor names look like paths, replayed through ``swarm-gcs run``, writes only
the run folder's fixed set of files, inside the run folder; and no module of the project
evaluates, unpickles or shells out on data.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from lab.ports import free_udp_port

ROOT = Path(__file__).parents[2]
PACKAGES = ("planner", "tracker", "vehicle_sim", "gcs")
RUN_FILES = {"scenario.toml", "feed.jsonl", "events.jsonl", "tracks.jsonl", "brain.jsonl", "metrics.json",
             "report.md", "estimates.png"}   # no plans.png: no vehicle answered, nothing was planned for one


def test_hostile_sensor_names_do_not_name_files(tmp_path):
    names = ["../../escape", "/tmp/absolute", "a/b/c", "..", "vehicle_001.tlog", "feed.jsonl\u0000x", "C:\\evil"]
    lines = [json.dumps({"type": "scan", "v": 1, "sensor": s, "seq": k, "t": float(k), "frame": "enu",
                         "detections": [[500.0 + k, 400.0]]}) for k, s in enumerate(names * 3)]
    feed = tmp_path / "in" / "feed.jsonl"
    feed.parent.mkdir()
    feed.write_text("\n".join(lines) + "\n")
    before = {p for p in tmp_path.rglob("*")}
    absolute_existed = Path("/tmp/absolute").exists()
    out = tmp_path / "deep" / "run"
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(ROOT / "scenarios" / "paper-fig1-one-agent.toml"),
                           "--feed-replay", str(feed), "--replay-speedup", "inf", "--connect",
                           f"udpin:127.0.0.1:{free_udp_port()}", "--discover", "0.2", "--no-start", "--out", str(out)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 3, proc.stderr[-2000:]   # 3: no vehicle answered (a feed-only replay)
    created = {p for p in tmp_path.rglob("*")} - before
    assert {p for p in created if p.is_file()} == {out / f for f in RUN_FILES}
    assert {p for p in created if p.is_dir()} == {tmp_path / "deep", out}
    m = json.loads((out / "metrics.json").read_text())["live"]
    assert m["scans_accepted"] == len(lines)   # odd names are just names
    assert Path("/tmp/absolute").exists() == absolute_existed


_FORBIDDEN = [
    (re.compile(r"(?<![\w.])eval\("), "eval"),
    (re.compile(r"(?<![\w.])exec\("), "exec"),
    (re.compile(r"\bpickle\b"), "pickle"),
    (re.compile(r"\bmarshal\b"), "marshal"),
    (re.compile(r"shell\s*=\s*True"), "shell=True"),
    (re.compile(r"os\.system\("), "os.system"),
    (re.compile(r"yaml\.load\("), "yaml.load"),
    (re.compile(r"\b__import__\("), "__import__"),
]


def test_no_module_evaluates_unpickles_or_shells_out():
    hits = []
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                code = line.split("#", 1)[0]
                for rx, what in _FORBIDDEN:
                    if rx.search(code):
                        hits.append(f"{path.relative_to(ROOT)}:{n}: {what}: {line.strip()}")
    assert hits == [], "\n".join(hits)
