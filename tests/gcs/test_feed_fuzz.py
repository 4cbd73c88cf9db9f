"""Hostile feed input: random bytes, random JSON, and a fixed-seed corpus of 10,000 broken
datagrams mixed with good scans. Nothing raises, every bad datagram is refused with a
counted reason, and every well-formed scan in between is accepted."""

import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from feedwire import MAX_DATAGRAM
from gcs.feeds import FeedValidator
from planner.geodesy import LocalFrame

FRAME = LocalFrame(33.2140, -87.5440, 0.0)


def _good(seq, t, rng, n=5):
    return json.dumps({"type": "scan", "v": 1, "sensor": "central-1", "seq": seq, "t": t, "frame": "enu",
                       "detections": rng.uniform(0, 3000, (n, 2)).round(2).tolist()}).encode()


def _check(v: FeedValidator, data) -> None:
    out = v.accept(data)
    if out is not None:
        assert np.all(np.isfinite(out.detections)) and out.detections.shape[1] == 2


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise(data):
    v = FeedValidator(frame=FRAME)
    _check(v, data)
    assert v.accepted + sum(v.rejected.values()) == 1


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=5),
    max_leaves=30)


@settings(max_examples=400, deadline=None)
@given(st.dictionaries(st.sampled_from(["type", "v", "sensor", "seq", "t", "frame", "detections", "x"]), json_values))
def test_random_json_objects_never_raise(obj):
    v = FeedValidator(frame=FRAME)
    _check(v, json.dumps(obj, allow_nan=True))
    assert v.accepted + sum(v.rejected.values()) == 1


def _mutations(rng):
    """Ways to break a scan, each producing one bad datagram from a good one."""
    def truncate(b):
        return b[: int(rng.integers(1, len(b) - 1))]

    def flip(b):
        arr = bytearray(b)
        for i in rng.integers(0, len(arr), 3):
            arr[i] = int(rng.integers(0, 256))
        return bytes(arr)

    def field(name, value):
        def f(b):
            obj = json.loads(b)
            obj[name] = value
            return json.dumps(obj, allow_nan=True).encode()
        return f

    def drop(name):
        def f(b):
            obj = json.loads(b)
            obj.pop(name)
            return json.dumps(obj).encode()
        return f

    def deep(b):
        return b"[" * 40000 + b"]" * 40000

    def huge(b):
        obj = json.loads(b)
        obj["detections"] = [[1, 2]] * 6000  # 36 KB: under the datagram limit, over the count limit
        return json.dumps(obj).encode()

    def oversize(b):
        return b + b" " * MAX_DATAGRAM

    return [truncate, flip, field("v", 2), field("v", "1"), field("seq", -3), field("seq", 1.5), field("t", None),
            field("t", float("nan")), field("detections", [[float("inf"), 0.0]]), field("detections", [[1, 2, 3]]),
            field("detections", "none"), field("frame", "ecef"), field("type", "track"), field("sensor", 42),
            drop("seq"), drop("detections"), drop("t"), deep, huge, oversize]


def test_ten_thousand_broken_datagrams_are_refused_and_good_scans_survive():
    rng = np.random.default_rng(20261212)
    mutations = _mutations(rng)
    v = FeedValidator(frame=FRAME)
    seq, t = 0, 0.0
    good_sent = 0
    bad_sent = 0
    accepted = []
    last_good = None
    for k in range(10_000):
        if k % 10 == 0:
            seq += 1
            t += 1.0
            last_good = _good(seq, t, rng)
            s = v.accept(last_good)
            good_sent += 1
            assert s is not None and s.seq == seq, (k, v.last_error)
            accepted.append(s.seq)
            continue
        if k % 97 == 0:
            data = last_good                      # replayed: duplicate seq
        elif k % 89 == 0:
            data = _good(max(seq - 5, 0), t, rng)   # out of order
        else:
            m = mutations[int(rng.integers(len(mutations)))]
            data = m(_good(seq + 1, t + 0.5, rng))
        before = sum(v.rejected.values())
        out = v.accept(data)
        if out is not None:
            # A mutation (a byte flip inside a number) can still be a valid, newer scan; it
            # is then a good scan, and order checks apply to what follows.
            seq, t = out.seq, out.t
            accepted.append(out.seq)
            continue
        bad_sent += 1
        assert sum(v.rejected.values()) == before + 1
    assert v.accepted == len(accepted) >= good_sent
    assert sum(v.rejected.values()) == bad_sent
    assert accepted == sorted(accepted) and len(set(accepted)) == len(accepted)
    reasons = set(v.rejected)
    assert {"json", "version", "field-seq", "field-t", "detection", "field-detections", "field-frame", "type",
            "field-sensor", "oversize", "too-many-detections", "seq-order"} <= reasons, reasons
