"""WebXR hand joints -> Leap frames (console.inputs.xr_hands), on synthetic hands whose
pose is known: the palm's normal and direction, grab, roll, the viewer's heading, and
joint data that is not a hand."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.inputs.xr_hands import N_JOINTS, XrHandError, xr_frame
from console.pipeline.leap import parse_hands

# A right hand in the Leap's axes (mm, about the palm): palm down, fingers forward (-z).
KNUCKLES = {"index": (-22.0, 0.0, -40.0), "middle": (-3.0, 0.0, -45.0),
            "ring": (14.0, 0.0, -42.0), "pinky": (30.0, 0.0, -36.0)}
WRIST = np.array([0.0, 0.0, 45.0])


def leap_hand(curl_rad: float = 0.0, right: bool = True) -> np.ndarray:
    """25 joints in WebXR's order (mm, Leap axes, about the palm)."""
    joints = [WRIST]
    thumb = np.array([-25.0, -5.0, 25.0])
    way = np.array([-0.45, 0.0, -0.9]) / np.linalg.norm([-0.45, 0.0, -0.9])
    joints += [thumb + way * d for d in (0.0, 30.0, 55.0, 75.0)]
    for knuckle in KNUCKLES.values():
        k = np.array(knuckle)
        joints.append(WRIST + (k - WRIST) * 0.35)  # the metacarpal's base
        joints.append(k)
        angle, p = 0.0, k
        for length in (40.0, 28.0, 22.0):
            angle += curl_rad
            p = p + np.array([0.0, -math.sin(angle), -math.cos(angle)]) * length
            joints.append(p)
    pts = np.array(joints)
    if not right:
        pts[:, 0] *= -1.0
    return pts


def message(hands: list[tuple[str, np.ndarray]], palm_mm=(0.0, 200.0, 0.0),
            rpy=(0.0, 0.0, 0.0), origin=(0.3, 0.9, -0.4), yaw=0.0) -> dict:
    """The page's message for hands posed (rpy, about the Leap's axes) at palm_mm over a
    sensor at ``origin`` (m) facing ``yaw``: each joint put into the XR space."""
    r = pin.rpy.rpyToMatrix(*rpy)
    c, s = math.cos(yaw), math.sin(yaw)
    r_yaw = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # R_y(+yaw)
    out = []
    for label, pts in hands:
        leap = (r @ pts.T).T + np.array(palm_mm)
        xr = (r_yaw @ (leap / 1000.0).T).T + np.array(origin)
        out.append({"handedness": label,
                    "joints": [[*p.tolist(), 0.0, 0.0, 0.0, 1.0] for p in xr]})
    return {"kind": "xrhands", "t": 1000.0, "origin": list(origin), "yaw": yaw, "hands": out}


def parsed(msg: dict, hand: int = 0):
    frame = xr_frame(msg, 1.0, 7)
    return parse_hands(frame)[hand], frame


def test_a_flat_right_hand_is_palm_down_fingers_forward_and_open():
    hand, frame = parsed(message([("right", leap_hand())]))
    assert hand.kind == "right"
    assert np.allclose(hand.palm_normal, [0.0, -1.0, 0.0], atol=0.02)
    assert np.allclose(hand.direction, [0.0, 0.0, -1.0], atol=0.05)
    assert frame["hands"][0]["grabStrength"] < 0.1
    palm = np.array(frame["hands"][0]["palmPosition"])
    assert palm[1] == pytest.approx(200.0, abs=1.0)  # over the virtual sensor
    assert abs(palm[0]) < 10.0 and abs(palm[2]) < 30.0


def test_a_left_hand_is_its_mirror():
    hand, _ = parsed(message([("left", leap_hand(right=False))]))
    assert hand.kind == "left"
    assert np.allclose(hand.palm_normal, [0.0, -1.0, 0.0], atol=0.02)


def test_a_fist_grabs_and_the_fingers_follow():
    _, frame = parsed(message([("right", leap_hand(curl_rad=math.pi / 2))]))
    assert frame["hands"][0]["grabStrength"] > 0.9
    assert not any(p["extended"] for p in frame["pointables"] if p["type"] > 0)


@pytest.mark.parametrize("roll", [-0.6, 0.3, 0.9])
def test_the_wrist_roll_is_the_leaps_roll(roll):
    # A roll turns the hand about the Leap's z axis (its direction of travel).
    hand, _ = parsed(message([("right", leap_hand())], rpy=(0.0, 0.0, roll)))
    assert hand.roll_rad == pytest.approx(roll, abs=0.03)


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, -2.5])
def test_forward_is_the_way_the_operator_faced_whatever_the_heading(yaw):
    """Moving the hand 100 mm forward from where the operator faced at the start of the
    session is 100 mm along the Leap's -z."""
    here, _ = parsed(message([("right", leap_hand())], yaw=yaw))
    there, _ = parsed(message([("right", leap_hand())], palm_mm=(0.0, 200.0, -100.0),
                              yaw=yaw))
    moved = (there.palm_position_m - here.palm_position_m) * 1000.0
    assert np.allclose(moved, [0.0, 0.0, -100.0], atol=0.5)
    assert np.allclose(here.direction, [0.0, 0.0, -1.0], atol=0.05)


def test_both_hands_are_sent_and_no_hand_is_an_empty_frame():
    frame = xr_frame(message([("left", leap_hand(right=False)), ("right", leap_hand())]),
                     1.0, 1)
    assert [h["type"] for h in frame["hands"]] == ["left", "right"]
    assert len(frame["pointables"]) == 10
    empty = xr_frame({"origin": [0, 0, 0], "yaw": 0, "hands": []}, 1.0, 2)
    assert empty["hands"] == [] and parse_hands(empty).reason == "no_hand"


def bad(change) -> dict:
    msg = message([("right", leap_hand())])
    change(msg)
    return msg


@pytest.mark.parametrize("change, reason", [
    (lambda m: m["hands"][0]["joints"][3].__setitem__(0, float("nan")), "not finite"),
    (lambda m: m["hands"][0]["joints"].pop(), "25 joints, not 24"),
    (lambda m: m["hands"][0].pop("joints"), "25 joints"),
    (lambda m: m["hands"][0]["joints"].__setitem__(5, [1.0, 2.0]), "expected"),
    (lambda m: m["hands"][0]["joints"].__setitem__(5, [True, 0, 0]), "expected"),
    (lambda m: m["hands"][0]["joints"].__setitem__(5, [1e9, 0, 0]), "more than"),
    (lambda m: m["hands"][0].__setitem__("handedness", "both"), "handedness"),
    (lambda m: m["hands"].append(dict(m["hands"][0])), "two right hands"),
    (lambda m: m.__setitem__("origin", [0, 0]), "origin"),
    (lambda m: m.__setitem__("yaw", float("inf")), "finite"),
    (lambda m: m.__setitem__("hands", {"right": []}), "list"),
])
def test_joint_data_that_is_not_a_hand_is_refused_with_a_reason(change, reason):
    with pytest.raises(XrHandError, match=reason):
        xr_frame(bad(change), 1.0, 1)


@given(st.lists(st.lists(st.one_of(st.floats(), st.integers(), st.booleans(), st.none(),
                                   st.text(max_size=3)), max_size=8),
                max_size=N_JOINTS + 2))
def test_any_joint_list_is_a_hand_or_a_refusal(joints):
    msg = {"origin": [0.0, 0.0, 0.0], "yaw": 0.0,
           "hands": [{"handedness": "right", "joints": joints}]}
    try:
        frame = xr_frame(msg, 1.0, 1)
    except XrHandError:
        return
    for hand in frame["hands"]:
        assert all(math.isfinite(v) for v in hand["palmPosition"])


@pytest.mark.socket
def test_a_flood_of_frames_from_a_page_is_counted_and_dropped():
    """A page (or a script) sending far faster than any headset's display rate: past the
    burst, messages are dropped unread and counted; what passes stays within the rate."""
    import json
    import time

    from websockets.sync.client import connect

    from console.inputs.web_input import MESSAGES_BURST, MESSAGES_PER_S, BrowserHandSource
    from console.web.ports import free_port

    port = free_port()
    source = BrowserHandSource("xr", "127.0.0.1", port, open_access=True)
    try:
        text = json.dumps(message([("right", leap_hand())]))
        start = time.monotonic()
        with connect(f"ws://127.0.0.1:{port}/hand", origin=f"http://127.0.0.1:{port}") as ws:
            for _ in range(3000):
                ws.send(text)
            deadline = time.monotonic() + 10
            while source.frames + source.rejections["flood"] < 3000 \
                    and time.monotonic() < deadline:
                time.sleep(0.05)
        elapsed = time.monotonic() - start
        assert source.rejections["flood"] > 0
        assert source.frames + source.rejections["flood"] == 3000
        assert source.frames <= MESSAGES_BURST + MESSAGES_PER_S * elapsed + 1
    finally:
        source.close()
