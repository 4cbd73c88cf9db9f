"""Shared-key HMAC on feed datagrams: the layout, both ends agreeing, refusals counted."""

import hashlib
import hmac
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from feedwire import MAC_TAIL_LEN, MacError, sign_datagram, verify_datagram
from gcs.feeds import FeedValidator
from lab.ports import free_udp_port
from planner.geodesy import LocalFrame
from vehicle_sim.feed import encode_sim_scan
from vehicle_sim.sensor import Scan

ROOT = Path(__file__).parents[2]
KEY = bytes(range(1, 33))
FRAME = LocalFrame(33.214, -87.544, 0.0)


def scan(seq, t=None, dets=((512.3, -88.1), (1204.9, 330.0))):
    return Scan(t=float(seq if t is None else t), seq=seq, detections=np.array(dets, dtype=float).reshape(-1, 2),
                source=np.full(len(dets), -1))


def encode_scan(s, *, sensor, key=None):
    return encode_sim_scan(s, sensor=sensor, key=key)[0]


def test_layout_is_body_with_the_mac_member_appended():
    body = b'{"type":"scan","v":1,"sensor":"s","seq":3,"t":3.0,"frame":"enu","detections":[]}'
    signed = sign_datagram(body, KEY)
    mac = hmac.new(KEY, body, hashlib.sha256).hexdigest()
    assert signed == body[:-1] + b',"mac":"' + mac.encode() + b'"}'
    # ',"mac":"' (8) + 64 hex digits + '"' (1), counted by hand.
    assert len(signed) - len(body) == MAC_TAIL_LEN == 73
    assert json.loads(signed)["mac"] == mac
    verify_datagram(signed, KEY)


def test_simulator_and_ground_station_agree():
    data = encode_scan(scan(7), sensor="central-1", key=KEY)
    verify_datagram(data, KEY)
    unsigned = encode_scan(scan(7), sensor="central-1")
    assert data == sign_datagram(unsigned, KEY)


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d.replace(b"512.3", b"512.4"), "bad-mac"),           # a detection moved
    (lambda d: d.replace(b'"seq":7', b'"seq":8'), "bad-mac"),        # a replay with a new seq
    (lambda d: d[:-3] + (b"0" if d[-3:-2] != b"0" else b"1") + d[-2:], "bad-mac"),   # the mac itself
    (lambda d: d[:d.index(b',"mac"')] + b"}", "unauthenticated"),    # mac stripped
    (lambda d: d.replace(b'"}', b'" }'), "unauthenticated"),         # not the fixed tail
])
def test_tampered_datagrams_are_refused(mutate, reason):
    data = mutate(encode_scan(scan(7), sensor="central-1", key=KEY))
    with pytest.raises(MacError) as exc:
        verify_datagram(data, KEY)
    assert exc.value.reason == reason


def test_validator_with_a_key_counts_unauthenticated_wrong_key_and_replayed_scans():
    v = FeedValidator(frame=FRAME, key=KEY)
    good = [encode_scan(scan(k), sensor="central-1", key=KEY) for k in range(1, 6)]
    assert v.accept(good[0]) is not None
    assert v.accept(encode_scan(scan(2), sensor="central-1")) is None                   # unsigned
    assert v.accept(encode_scan(scan(2), sensor="central-1", key=b"\x07" * 32)) is None  # other key
    assert v.accept(good[1]) is not None
    assert v.accept(good[1]) is None                                                    # replayed verbatim
    accepted = v.accept(good[2])
    assert accepted is not None and accepted.seq == 3
    np.testing.assert_allclose(accepted.detections, [[512.3, -88.1], [1204.9, 330.0]])
    assert v.accepted == 3
    assert dict(v.rejected) == {"unauthenticated": 1, "bad-mac": 1, "seq-order": 1}


def test_validator_without_a_key_ignores_the_mac_member():
    v = FeedValidator(frame=FRAME)
    assert v.accept(encode_scan(scan(1), sensor="s", key=KEY)) is not None
    assert v.accept(encode_scan(scan(2), sensor="s")) is not None


@settings(max_examples=300, deadline=None)
@given(pos=st.integers(min_value=0), byte=st.integers(min_value=0, max_value=255))
def test_any_single_byte_change_is_refused(pos, byte):
    data = bytearray(encode_scan(scan(5), sensor="central-1", key=KEY))
    pos %= len(data)
    if data[pos] == byte:
        return
    data[pos] = byte
    v = FeedValidator(frame=FRAME, key=KEY)
    assert v.accept(bytes(data)) is None
    assert sum(v.rejected.values()) == 1


def _key_file(path: Path, key: bytes) -> Path:
    path.write_bytes(key)
    os.chmod(path, 0o600)
    return path


def test_signed_feed_recorded_by_the_simulator_replays_only_with_the_key(tmp_path, capsys):
    key = _key_file(tmp_path / "feed.key", KEY)
    other = _key_file(tmp_path / "other.key", b"\x05" * 32)
    sc = ROOT / "scenarios" / "paper-fig1-one-agent.toml"
    env = dict(os.environ, MAVLINK20="1")
    sim = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", str(sc), "--no-telemetry", "--speedup", "inf",
                          "--duration", "20", "--feed-key", str(key), "--out", str(tmp_path / "sim")],
                         capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
    assert sim.returncode == 0, sim.stderr
    lines = (tmp_path / "sim" / "feed.jsonl").read_text().splitlines()
    assert len(lines) >= 20 and all('"mac":"' in x for x in lines)

    def replay(*extra):
        # `swarm-gcs run` in this process (each interpreter would import the stack again).
        from lab.cli import main

        out = tmp_path / f"run{len(list(tmp_path.glob('run*')))}"
        rc = main(["run", str(sc), "--feed-replay", str(tmp_path / "sim" / "feed.jsonl"), "--replay-speedup", "inf",
                   "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--discover", "0.2", "--no-start",
                   "--out", str(out), *extra])
        printed = capsys.readouterr()
        assert rc == 3, printed.out[-2000:] + printed.err[-2000:]   # 3: no vehicle answered (a feed-only replay)
        assert str(KEY.hex()) not in printed.out + printed.err
        return json.loads((out / "metrics.json").read_text())["live"]

    good = replay("--feed-key", str(key))
    assert good["scans_accepted"] == len(lines) and good["scans_rejected"] == {}
    bad = replay("--feed-key", str(other))
    assert bad["scans_accepted"] == 0 and bad["scans_rejected"] == {"bad-mac": len(lines)}
    plain = replay()
    assert plain["scans_accepted"] == len(lines)
    # A key file others can read is refused before anything runs.
    os.chmod(key, 0o644)
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(sc), "--feed-replay",
                           str(tmp_path / "sim" / "feed.jsonl"), "--feed-key", str(key)],
                          capture_output=True, text=True, timeout=60, cwd=ROOT, env=env)
    assert proc.returncode == 2 and "feed.key" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(sc), "--feed-replay",
                           str(tmp_path / "sim" / "feed.jsonl"), "--connect", "udpin:127.0.0.1:0"],
                          capture_output=True, text=True, timeout=60, cwd=ROOT, env=env)
    assert proc.returncode == 2 and "port out of range" in proc.stderr and "Traceback" not in proc.stderr
