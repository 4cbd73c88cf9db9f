"""Feed v1 validation: every malformed scan is refused with its reason, never raised."""

import json

import numpy as np
import pytest

from gcs.feeds import FeedValidator
from planner.geodesy import LocalFrame

FRAME = LocalFrame(33.2140, -87.5440, 0.0)


def scan(**kw):
    obj = {"type": "scan", "v": 1, "sensor": "central-1", "seq": 1, "t": 1.0, "frame": "enu",
           "detections": [[1.0, 2.0]]}
    obj.update(kw)
    return json.dumps(obj)


@pytest.mark.parametrize("data,reason", [
    ("{not json", "json"),
    (b"\xff\xfe", "utf8"),
    ("[1, 2]", "not-object"),
    (scan(type="track"), "type"),
    (scan(v=2), "version"),
    (scan(v=True), "version"),
    (scan(sensor=""), "field-sensor"),
    (scan(seq=-1), "field-seq"),
    (scan(seq=1.5), "field-seq"),
    (scan(t="now"), "field-t"),
    (scan(frame="ned"), "field-frame"),
    (scan(detections={"a": 1}), "field-detections"),
    (scan(detections=[[1.0]]), "detection"),
    (scan(detections=[[1.0, True]]), "detection"),
    (scan(frame="wgs84", detections=[[95.0, 0.0]]), "detection"),
    ('{"type": "scan", "v": 1, "sensor": "s", "seq": 1, "t": NaN, "frame": "enu", "detections": []}', "field-t"),
    ('{"type": "scan", "v": 1, "sensor": "s", "seq": 1, "t": 1, "frame": "enu", "detections": [[Infinity, 0]]}',
     "detection"),
    ("[" * 100000 + "]" * 100000, "oversize"),
    ("[" * 30000 + "]" * 30000, "json"),
    (scan(detections=[[0.0, 0.0]] * 6000), "oversize"),
])
def test_malformed_scans_are_refused_with_their_reason(data, reason):
    v = FeedValidator(frame=FRAME)
    assert v.accept(data) is None
    assert dict(v.rejected) == {reason: 1}
    assert v.accepted == 0


def test_order_duplicates_and_frames():
    v = FeedValidator(frame=FRAME)
    s = v.accept(scan(seq=5, t=5.0))
    assert s.t == 5.0 and s.seq == 5
    np.testing.assert_array_equal(s.detections, [[1.0, 2.0]])
    assert v.accept(scan(seq=5, t=5.0)) is None          # duplicate
    assert v.accept(scan(seq=4, t=6.0)) is None          # out of order
    assert v.accept(scan(seq=6, t=4.0)) is None          # time going back
    assert dict(v.rejected) == {"seq-order": 2, "time-order": 1}
    latlon = FRAME.xy_to_latlon(np.array([[500.0, -250.0]]))
    w = v.accept(scan(seq=7, t=7.0, frame="wgs84", detections=latlon.tolist()))
    np.testing.assert_allclose(w.detections, [[500.0, -250.0]], atol=1e-3)
    # Another sensor has its own sequence.
    assert v.accept(scan(sensor="central-2", seq=1, t=7.0)) is not None
    assert v.accepted == 3
