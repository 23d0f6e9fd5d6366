"""The loop's inbox: what is refused, and that a refused message changes nothing."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command
from console.runner import make_loop
from console.runtime import inbox
from tests.consoles import config


def _loop(hdt):
    return make_loop(hdt, Params(), config(input_spec="gizmo"), None)


def test_every_kind_of_good_message_is_taken(hdt):
    good = [
        inbox.SendCommand(Command.START),
        inbox.SetParams(dataclasses.replace(Params(), velocity_limit_rad_s=0.3)),
        inbox.SetKeepOut((KeepOutBox("rock", (0.3, 0.0, -0.5), (0.1, 0.1, 0.1)),)),
        inbox.StartTrial(hdt.settings.trial),
        inbox.AbortTrial(),
        inbox.GizmoTarget.of(hdt.initial_pose.rotation, hdt.initial_pose.translation),
        inbox.WebKey("0123456789abcdef"),
        inbox.WebKey(None),
        inbox.RecordEvent("control", {"before": None, "after": 1}, 1.0),
        inbox.Stop(),
    ]
    assert [inbox.refusal(m) for m in good] == [None] * len(good)


@pytest.mark.parametrize("message, reason", [
    ("start", "not an inbox message"),
    (("command", Command.START), "not an inbox message"),
    (inbox.SendCommand("start"), "unknown command"),  # type: ignore[arg-type]
    (inbox.SetParams({"alpha": 0.5}), "params must be a Params"),  # type: ignore[arg-type]
    (inbox.SetParams(dataclasses.replace(Params(), alpha=-1.0)), "bad params"),
    (inbox.SetKeepOut([]), "tuple of KeepOutBox"),  # type: ignore[arg-type]
    (inbox.StartTrial(None), "TrialSpec"),  # type: ignore[arg-type]
    (inbox.GizmoTarget((1.0,) * 9, (0.0, 0.0, 0.0)), "not a rotation"),
    (inbox.GizmoTarget((1.0, 0, 0, 0, 1, 0, 0, 0, 1), (math.nan, 0.0, 0.0)), "finite"),
    (inbox.GizmoTarget((-1.0, 0, 0, 0, 1, 0, 0, 0, 1), (0.0, 0.0, 0.0)), "not a rotation"),
    (inbox.WebKey(""), "web key"),
    (inbox.WebKey("k" * 500), "web key"),
    (inbox.RecordEvent("/joint_commands", {}, 0.0), "not the UI's"),
    (inbox.RecordEvent("control", {"x": "y" * 5000}, 0.0), "small dict"),
    (inbox.RecordEvent("control", {}, math.inf), "finite"),
])
def test_bad_messages_are_refused_with_a_reason(message, reason):
    said = inbox.refusal(message)
    assert said is not None and reason in said


@given(st.one_of(
    st.integers(), st.text(max_size=20), st.none(), st.lists(st.floats(), max_size=5),
    st.builds(inbox.GizmoTarget, st.tuples(*[st.floats(allow_nan=True)] * 9),
              st.tuples(*[st.floats(allow_nan=True)] * 3)),
    st.builds(inbox.SendCommand, st.text(max_size=10)),
))
def test_a_refused_message_never_moves_the_arm(hdt, message):
    reason = inbox.refusal(message)
    if reason is None:  # a gizmo pose that happens to be a rotation: fine, it is a pose
        return
    loop = _loop(hdt)
    before = loop.step(0.0, 1 / 120)
    assert loop.post(message) == reason
    after = loop.step(1 / 120, 1 / 120)
    assert np.array_equal(after.tick.q, before.tick.q)
    assert after.tick.state is before.tick.state
    assert after.refused == {reason: 1}


def test_messages_apply_in_order_at_the_next_tick(hdt):
    loop = _loop(hdt)
    loop.step(0.0, 1 / 120)
    for v in (0.3, 0.2, 0.25):
        loop.post(inbox.SetParams(dataclasses.replace(Params(), velocity_limit_rad_s=v)))
    assert loop.snapshot().params == Params()  # nothing applied between ticks
    assert loop.step(1 / 120, 1 / 120).params.velocity_limit_rad_s == 0.25
