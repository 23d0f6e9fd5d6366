import gzip
import json
import math

import numpy as np
import pytest

from console.pipeline.hand import HandFrame
from console.pipeline.leap import Rejection, parse_frame
from tests.frames import frame, frame_dict, hand_json

RECORDINGS = ["waiting-short", "wave", "grab", "pinch", "rollAndPitchCropped", "confidence2"]


def load(leap_dir, name):
    with gzip.open(leap_dir / f"{name}.json.gz", "rt") as fh:
        return json.load(fh)["frames"]


@pytest.mark.parametrize("name", RECORDINGS)
def test_every_recorded_frame_parses_or_is_refused_with_a_reason(leap_dir, name):
    frames = load(leap_dir, name)
    results = [parse_frame(json.dumps(f)) for f in frames]
    hands = [r for r in results if isinstance(r, HandFrame)]
    for f, r in zip(frames, results, strict=True):
        types = [h["type"] for h in f["hands"]]
        if types.count("right") == 1:  # the other hand, if any, is ignored
            assert isinstance(r, HandFrame), r
        else:
            assert isinstance(r, Rejection)
    if name != "confidence2":
        assert len(hands) > 0.9 * len(frames)
    for h in hands:
        assert np.all(np.isfinite(h.palm_position_m))
        # millimetres became metres: a hand over the sensor is 5-60 cm up
        assert 0.03 < h.palm_position_m[1] < 0.7
        assert abs(np.linalg.norm(h.palm_normal) - 1) < 1e-9
        assert [f.name for f in h.fingers] == ["thumb", "index", "middle", "ring", "pinky"]


def test_both_hands_recording_gives_each_operating_hand(leap_dir):
    two = [f for f in load(leap_dir, "confidence2") if len(f["hands"]) == 2]
    assert two
    for f in two:
        right = parse_frame(json.dumps(f))
        left = parse_frame(json.dumps(f), "left")
        assert isinstance(right, HandFrame) and isinstance(left, HandFrame)
        assert right.hand_id != left.hand_id
        # Each hand keeps its own fingers.
        ids = {h["type"]: h["id"] for h in f["hands"]}
        assert right.hand_id == ids["right"] and left.hand_id == ids["left"]


def test_angles_follow_the_leap_sdk():
    d = np.array([0.3, 0.4, -0.866])
    n = np.array([0.2, -0.97, 0.1])
    h = parse_frame(frame(0.0, direction=d, normal=n))
    assert isinstance(h, HandFrame)
    d, n = d / np.linalg.norm(d), n / np.linalg.norm(n)
    assert h.pitch_rad == pytest.approx(math.atan2(d[1], -d[2]))
    assert h.yaw_rad == pytest.approx(math.atan2(d[0], -d[2]))
    assert h.roll_rad == pytest.approx(math.atan2(n[0], -n[1]))


def test_newer_service_fields_are_taken():
    f = frame_dict(0.0)
    f["pointables"][1]["carpPosition"] = [1.0, 2.0, 3.0]
    f["pointables"][1]["btipPosition"] = [0, 0, 0]
    f["pointables"][1]["bases"] = [[[1, 0, 0], [0, 1, 0], [0, 0, 1]]] * 4
    f["hands"][0]["wrist"] = [0, 150, 60]
    f["hands"][0]["elbow"] = [0, 100, 250]
    h = parse_frame(json.dumps(f))
    assert isinstance(h, HandFrame)
    assert np.allclose(h.finger("index").joints_m[0], [0.001, 0.002, 0.003])


def _bad(mutate):
    f = frame_dict(1.0)
    mutate(f)
    return json.dumps(f, allow_nan=True)


@pytest.mark.parametrize("text,reason", [
    ("{not json", "malformed_json"),
    ("[1, 2, 3]", "malformed_frame"),
    ('{"serviceVersion": "2.3.1", "version": 6}', "service_message"),
    (_bad(lambda f: f.pop("hands")), "missing_field"),
    (_bad(lambda f: f.pop("timestamp")), "missing_field"),
    (_bad(lambda f: f["hands"][0].pop("palmPosition")), "missing_field"),
    (_bad(lambda f: f["hands"][0].__setitem__("palmPosition", [1, "a", 2])), "bad_field"),
    (_bad(lambda f: f["hands"][0].__setitem__("palmPosition", [1, 2])), "bad_field"),
    (_bad(lambda f: f["hands"][0].__setitem__("palmPosition", [float("nan"), 0, 0])),
     "non_finite"),
    (_bad(lambda f: f["hands"][0].__setitem__("direction", [float("inf"), 0, 0])),
     "non_finite"),
    (_bad(lambda f: f["hands"][0].__setitem__("palmNormal", [0, 0, 0])), "bad_field"),
    (_bad(lambda f: f["hands"][0].__setitem__("confidence", 3.0)), "bad_field"),
    (_bad(lambda f: f["hands"][0].__setitem__("type", "left")), "no_right_hand"),
    (_bad(lambda f: f["hands"][0].__setitem__("type", "middle")), "bad_field"),
    (_bad(lambda f: f["hands"].append(hand_json(hand_id=2))), "two_right_hands"),
    (_bad(lambda f: f.__setitem__("hands", [])), "no_hand"),
    (_bad(lambda f: f["pointables"][0].pop("tipPosition")), "missing_field"),
    (_bad(lambda f: f.__setitem__("timestamp", "soon")), "bad_field"),
    ("[" * 60000, "malformed_json"),  # nested too deep (and under the size bound)
    ("[" * 100000, "frame_too_large"),  # refused by its size, before it is read
    (json.dumps({"timestamp": 1, "hands": [hand_json(hand_id=k) for k in range(5)]}),
     "too_many_hands"),
    (json.dumps({"timestamp": 1, "hands": [hand_json()], "pointables": [{}] * 33}),
     "too_many_fingers"),
    (_bad(lambda f: f["hands"][0].__setitem__("palmPosition", [1e300, 0, 0])), "out_of_range"),
])
def test_bad_frames_get_a_reason_and_never_raise(text, reason):
    r = parse_frame(text)
    assert isinstance(r, Rejection)
    assert r.reason == reason
    assert r.detail


def test_bytes_and_dicts_are_accepted():
    f = frame_dict(0.5)
    assert isinstance(parse_frame(json.dumps(f).encode()), HandFrame)
    assert isinstance(parse_frame(f), HandFrame)
    assert isinstance(parse_frame(b"\xff\xfe"), Rejection)
