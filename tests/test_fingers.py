import gzip
import json

import numpy as np
import pytest

from console.pipeline.fingers import bone_frame, finger_angles, gripper_opening
from console.pipeline.hand import HandFrame
from console.pipeline.leap import parse_frame
from tests.frames import frame


def test_bone_frames_are_rotations():
    R = bone_frame(np.array([0.1, -0.3, -0.9]), np.array([0.0, -1.0, 0.05]))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # degenerate: bone along the palm normal still gives a rotation
    R = bone_frame(np.array([0.0, -1.0, 0.0]), np.array([0.0, -1.0, 0.0]))
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_curling_fingers_raise_the_proximal_joints():
    open_hand = parse_frame(frame(0.0, grab=0.0))
    fist = parse_frame(frame(0.1, grab=1.0))
    a, b = finger_angles(open_hand), finger_angles(fist)
    assert a["index_prox"] == pytest.approx(0.0, abs=0.05)
    assert b["index_prox"] > a["index_prox"] + 0.5
    assert b["middle_prox"] > a["middle_prox"] + 0.5
    assert set(a) >= {"thumb_base", "thumb_prox", "index_prox", "middle_prox"}


def test_the_studys_gains_and_offsets():
    open_hand = parse_frame(frame(0.0, grab=0.0))
    a = finger_angles(open_hand)
    # index metacarpal and distal are parallel in the open synthetic hand: roll 0
    assert a["index_prox"] == pytest.approx(0.0, abs=1e-6)
    # thumb values are scale * angle + offset: offsets show through for a small angle
    assert np.isfinite(a["thumb_base"]) and np.isfinite(a["thumb_prox"])


def test_recorded_grab_closes_the_robot_fingers(leap_dir):
    with gzip.open(leap_dir / "grab.json.gz", "rt") as fh:
        frames = json.load(fh)["frames"]
    hands = [h for h in (parse_frame(json.dumps(f)) for f in frames) if isinstance(h, HandFrame)]
    grabbed = [finger_angles(h)["index_prox"] for h in hands if h.grab_strength > 0.9]
    opened = [finger_angles(h)["index_prox"] for h in hands if h.grab_strength < 0.1]
    assert grabbed and opened
    assert np.median(grabbed) > np.median(opened) + 0.3


def test_gripper_maps_grab_strength_onto_its_travel():
    h = parse_frame(frame(0.0, grab=0.25))
    assert gripper_opening(h, 0.04, 0.0) == pytest.approx(0.03)
