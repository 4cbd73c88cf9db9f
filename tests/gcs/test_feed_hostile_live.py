"""A recorded feed with thousands of broken datagrams interleaved, replayed through
``swarm-gcs run``: every broken one is refused and counted, and the ground station's tracks
are exactly those of the clean feed (nothing bad reaches a filter, nothing good is lost)."""

import json
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from lab.ports import free_udp_port

ROOT = Path(__file__).parents[2]
#: Long loopback runs (real processes and sockets): `pytest -m "not slow"` leaves them out.
pytestmark = pytest.mark.slow
SCENARIO = ROOT / "scenarios" / "paper-fig2-four-agents.toml"
ENV = dict(os.environ, MAVLINK20="1")


def _broken(good: bytes, rng, older: bytes) -> tuple[bytes, str]:
    """One datagram that is never a valid newer scan, and the reason it must be refused for."""
    obj = json.loads(good)
    k = int(rng.integers(12))
    if k == 0:
        return good[: int(rng.integers(1, len(good) - 1))], "json"
    if k == 1:
        return json.dumps({**obj, "v": 2}).encode(), "version"
    if k == 2:
        return json.dumps({**obj, "t": float("nan")}, allow_nan=True).encode(), "field-t"
    if k == 3:
        return json.dumps({**obj, "detections": [[float("inf"), 1.0]]}, allow_nan=True).encode(), "detection"
    if k == 4:
        return json.dumps({**obj, "frame": "ecef"}).encode(), "field-frame"
    if k == 5:
        return json.dumps({**obj, "seq": -1}).encode(), "field-seq"
    if k == 6:
        return b"[" * 30000 + b"]" * 30000, "json"
    if k == 7:
        return json.dumps({**obj, "detections": [[1, 2]] * 6000}, separators=(",", ":")).encode(), "too-many-detections"
    if k == 8:
        return good, "seq-order"                                  # replayed verbatim
    if k == 9:
        return older, "seq-order"                                 # an old scan again
    if k == 10:
        return bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8)), None
    return json.dumps({k2: v for k2, v in obj.items() if k2 != "detections"}).encode(), "field-detections"


def _replay(feed: Path, out: Path) -> dict:
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(SCENARIO), "--feed-replay", str(feed),
                           "--replay-speedup", "inf", "--connect", f"udpin:127.0.0.1:{free_udp_port()}",
                           "--discover", "0.2", "--no-start", "--out", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT, env=ENV)
    assert proc.returncode == 3, proc.stderr[-2000:]   # 3: no vehicle answered (a feed-only replay)
    return json.loads((out / "metrics.json").read_text())["live"]


def test_interleaved_garbage_changes_nothing_in_the_tracks(tmp_path):
    sim = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", str(SCENARIO), "--no-telemetry", "--speedup",
                          "inf", "--duration", "60", "--out", str(tmp_path / "sim")],
                         capture_output=True, text=True, timeout=120, cwd=ROOT, env=ENV)
    assert sim.returncode == 0, sim.stderr
    good = (tmp_path / "sim" / "feed.jsonl").read_bytes().splitlines()
    rng = np.random.default_rng(7)
    hostile, expected = [], Counter()
    for i, line in enumerate(good):
        hostile.append(line)
        for _ in range(50):
            data, reason = _broken(line, rng, good[max(0, i - 3)])
            if b"\n" in data or b"\r" in data or not data.strip():
                continue   # one datagram per line in a recording
            hostile.append(data)
            expected[reason] += 1
    (tmp_path / "hostile.jsonl").write_bytes(b"\n".join(hostile) + b"\n")
    (tmp_path / "clean.jsonl").write_bytes(b"\n".join(good) + b"\n")
    clean = _replay(tmp_path / "clean.jsonl", tmp_path / "clean")
    noisy = _replay(tmp_path / "hostile.jsonl", tmp_path / "noisy")
    n_bad = len(hostile) - len(good)
    assert n_bad >= 2500
    assert clean["scans_accepted"] == noisy["scans_accepted"] == len(good)
    assert sum(noisy["scans_rejected"].values()) == n_bad
    for reason, n in expected.items():
        if reason is not None:
            assert noisy["scans_rejected"].get(reason, 0) >= n, (reason, noisy["scans_rejected"])
    assert (tmp_path / "noisy" / "tracks.jsonl").read_text() == (tmp_path / "clean" / "tracks.jsonl").read_text()
    assert (tmp_path / "noisy" / "feed.jsonl").read_bytes() == (tmp_path / "clean" / "feed.jsonl").read_bytes()
