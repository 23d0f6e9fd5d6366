"""The operating hand, whatever else the tracker sees (pipeline/hand_select.py): the other
hand ignored, a left-handed operator mirrored, two hands of one kind told apart, and a
label that flips for a frame or two followed without a jump."""

from __future__ import annotations

import json
import math

import numpy as np

from console.params import Params
from console.pipeline.controller import Command
from console.pipeline.hand_select import HandSelector
from console.pipeline.leap import Rejection, parse_hands
from console.pipeline.states import State
from tests.driver import DT, Driver
from tests.frames import frame_dict, hand_json


def two_hands(t: float, right=(0.0, 200.0, 0.0), left=(-150.0, 220.0, 30.0), **kw) -> str:
    return json.dumps(frame_dict(t, [hand_json(right, hand_id=1, **kw),
                                     hand_json(left, kind="left", hand_id=2)]))


def test_the_other_hand_in_view_is_ignored_and_counted(hdt):
    d = Driver(hdt)
    d.tick([two_hands(d.t + DT)])
    d.c.command(Command.START)
    d.tick([two_hands(d.t + DT)])
    for _ in range(int(2.0 / DT)):
        r = d.tick([two_hands(d.t + DT, right=(20.0, 200.0, 0.0))])
    assert r.state is State.RUNNING  # the study refused every such frame ("two_hands")
    assert r.ee_pose.translation[1] - hdt.initial_pose.translation[1] > 0.08
    assert d.c.hand_choices["other_hand_ignored"] > 100
    assert not d.c.rejections


def test_a_left_handed_operator_drives_with_the_left_hand_mirrored(hdt):
    """Moving either hand right moves the tool right; turning either palm up (supination:
    roll of opposite signs for the two hands) turns the tool the same way."""
    results = {}
    for hand in ("right", "left"):
        d = Driver(hdt, Params().replace(operating_hand=hand))
        kind = {"kind": hand}
        d.run(0.1, (0, 200, 0), **kind)
        d.press(Command.START)
        roll = 0.3 if hand == "right" else -0.3
        normal = (math.sin(roll), -math.cos(roll), 0.0)
        r = d.run(3.0, (20, 200, 0), normal=normal, **kind)
        assert r.state is State.RUNNING, r.message
        results[hand] = r
        assert f"{hand} hand" in r.message
    right, left = results["right"], results["left"]
    assert right.ee_pose.translation[1] > hdt.initial_pose.translation[1] + 0.08
    assert np.allclose(left.ee_pose.translation, right.ee_pose.translation, atol=2e-3)
    assert np.allclose(left.ee_pose.rotation, right.ee_pose.rotation, atol=5e-3)


def test_two_hands_of_one_kind_the_followed_one_by_id_else_the_nearest():
    sel = HandSelector()
    frame = json.dumps(frame_dict(0.0, [hand_json((0, 200, 0), hand_id=5),
                                        hand_json((100, 200, 0), hand_id=6)]))
    hands = parse_hands(frame)
    first = sel.choose(hands, "right")
    assert first.hand_id == 5 and sel.counts["nearest_of_2_right"] == 1
    # Ids swapped positions: the followed id wins over the nearest.
    swapped = parse_hands(json.dumps(frame_dict(0.01, [hand_json((0, 200, 0), hand_id=6),
                                                       hand_json((100, 200, 0), hand_id=5)])))
    assert sel.choose(swapped, "right").hand_id == 5
    # The followed id gone: the nearest to where it last was.
    fresh = parse_hands(json.dumps(frame_dict(0.02, [hand_json((90, 200, 0), hand_id=7),
                                                     hand_json((0, 200, 0), hand_id=8)])))
    assert sel.choose(fresh, "right").hand_id == 7
    none = parse_hands(json.dumps(frame_dict(0.03, [hand_json(kind="left", hand_id=9)])))
    assert isinstance(sel.choose(none, "right"), Rejection)


def label_flip_stream(flip: bool, n: int = 360) -> list[str]:
    """A right hand moving right; with ``flip`` the tracker labels it left for two frames
    every half second (same id: the same hand)."""
    out = []
    for k in range(n):
        t = (k + 1) * DT
        palm = (min(20.0, 10.0 * t), 200.0, 0.0)
        kind = "left" if flip and k % 60 in (30, 31) else "right"
        out.append(json.dumps(frame_dict(t, [hand_json(palm, kind=kind, hand_id=3)])))
    return out


def test_a_label_that_flips_for_a_frame_or_two_does_not_jump_the_arm(hdt):
    runs = {}
    for flip in (False, True):
        d = Driver(hdt)
        frames = label_flip_stream(flip)
        d.tick([frames[0]])
        d.press(Command.START)
        for f in frames[2:]:
            d.tick([f])
        runs[flip] = d
    plain, flipped = runs[False], runs[True]
    assert flipped.c.hand_choices["label_flip_followed"] >= 10
    q_plain = np.array([r.q for r in plain.results])
    q_flip = np.array([r.q for r in flipped.results])
    # The flipped frames are read exactly as the hand they are: nothing differs.
    assert np.allclose(q_plain, q_flip, atol=1e-9)
    assert flipped.results[-1].state is State.RUNNING
