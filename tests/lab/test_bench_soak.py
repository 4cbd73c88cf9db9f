"""The soak benchmark's figures, computed from a hand-made run folder."""

import json

from lab.bench.soak import _table, analyse


def _write(path, rows):
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_soak_figures_from_a_run_folder(tmp_path):
    out = tmp_path / "run"
    (out / "sim").mkdir(parents=True)
    scans = [json.dumps({"type": "scan", "v": 1, "sensor": "s", "seq": k, "t": float(k), "frame": "enu",
                         "detections": []}, separators=(",", ":")) for k in range(12)]
    (out / "sim" / "feed.jsonl").write_text("\n".join(scans) + "\n")
    # The ground station recorded all but scan 4; scan 11 came after it stopped (t_end 10).
    (out / "feed.jsonl").write_text("\n".join(s for k, s in enumerate(scans) if k not in (4, 11)) + "\n")
    rss = [300.0, 100.0, 100.0, 101.0, 102.0, 103.0, 104.0, 105.0, 110.0, 111.0, 111.0, 111.0]
    events = [{"kind": "health", "rss_mb": r, "peak_rss_mb": 300.0 + k} for k, r in enumerate(rss)]
    events += [{"kind": "vehicle", "event": "LinkLost", "sysid": 1}, {"kind": "reconcile", "sysid": 1},
               {"kind": "upload", "ok": True, "retries": 2}, {"kind": "upload", "ok": False, "retries": 5},
               {"kind": "end", "feed_time_s": 10.0, "scans_accepted": 10, "scans_rejected": {}, "replans": 3,
                "completed": True}]
    _write(out / "events.jsonl", events)
    r = analyse(out, exit_code=0, stderr="", wall_s=5.0)
    # Warm-up: the first 10 % (one sample) is skipped; quarters of 3 samples.
    assert r["rss_first_mb"] == 100.0 and r["rss_last_mb"] == 111.0
    assert r["rss_growth_pct"] == 11.0
    assert r["rss_peak_mb"] == 311.0
    assert r["scans_sent"] == 11 and r["scans_dropped"] == 1
    assert (r["uploads"], r["uploads_failed"], r["upload_retries"]) == (2, 1, 7)
    assert (r["link_lost"], r["reconciled"], r["replans"]) == (1, 1, 3)
    assert not r["crashed"]
    table = _table(r)
    assert "NOT met" in table.splitlines()[3] and "NOT met" in table.splitlines()[5]
    assert analyse(out, exit_code=-9, stderr="", wall_s=5.0)["crashed"]
    _write(out / "events.jsonl", events[:-1])
    assert analyse(out, exit_code=0, stderr="", wall_s=5.0)["crashed"]   # no end record


def test_the_soak_progress_reads_the_run_clock_from_the_events_tail(tmp_path):
    from lab.bench.soak import _mission_clock

    path = tmp_path / "events.jsonl"
    assert _mission_clock(path) is None                     # not written yet
    rows = [{"kind": "clock", "t": float(t), "rate": 10.0} for t in range(0, 900, 1)]
    rows += [{"kind": "health", "rss_mb": 100.0 + k, "pad": "x" * 200} for k in range(20)]
    _write(path, rows)
    assert _mission_clock(path) == 899.0
    with open(path, "a") as f:
        f.write('{"kind": "clock", "t": 9')                  # a line being written
    assert _mission_clock(path) == 899.0
