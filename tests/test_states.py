import pytest

from console.pipeline.states import (
    HOMES,
    MESSAGES,
    PAUSES,
    RESETS,
    STARTS,
    OperatorStateMachine,
    State,
)


def test_the_study_messages():
    assert MESSAGES[State.WAITING] == \
        "Place your right hand over the sensor and press S to start"
    assert MESSAGES[State.PAUSED] == "Program is paused"
    assert MESSAGES[State.LOCKED] == \
        "Program is locked, place your right hand over the sphere to unlock"
    assert MESSAGES[State.UNREACHABLE] == "Position not reachable"


def test_start_pause_resume_lock_unlock():
    sm = OperatorStateMachine()
    t = sm.start(1.0, hand_present=False)
    assert sm.state is State.WAITING and "No right hand" in t.message
    assert sm.start(1.1, hand_present=True).after is State.RUNNING
    assert sm.toggle_pause(2.0).after is State.PAUSED
    assert sm.lock_check(2.1, 0.0, 0.07) is None  # paused stays paused
    assert sm.toggle_pause(3.0).after is State.LOCKED
    assert sm.lock_check(3.1, 0.08, 0.07) is None
    assert sm.lock_check(3.2, 0.06, 0.07).after is State.RUNNING
    causes = [e.cause for e in sm.events]
    assert causes == ["init", "start_without_hand", "start", "pause", "resume", "unlocked"]
    assert all(e.message for e in sm.events)


def test_unreachable_hand_lost_and_back():
    sm = OperatorStateMachine()
    sm.start(0.0, True)
    assert sm.ik_outcome(0.1, False, "too close to a singularity").after is State.UNREACHABLE
    assert "singularity" in sm.message
    assert sm.hand_missing_for(0.2, 0.1, 0.25) is None
    assert sm.hand_missing_for(0.5, 0.3, 0.25).after is State.HAND_LOST
    assert sm.ik_outcome(0.6, True) is None  # hand lost is not unreachable
    assert sm.hand_back(0.7).after is State.LOCKED


def test_estop_overrides_everything_and_needs_a_reset():
    sm = OperatorStateMachine()
    sm.start(0.0, True)
    assert sm.emergency_stop(1.0).after is State.ESTOP
    for action in (lambda: sm.start(1.1, True), lambda: sm.toggle_pause(1.2),
                   lambda: sm.home(1.3), lambda: sm.hand_back(1.4),
                   lambda: sm.lock_check(1.5, 0.0, 1.0), lambda: sm.link_status(1.6, False)):
        assert action() is None
        assert sm.state is State.ESTOP
    assert sm.reset(2.0).after is State.WAITING


def test_link_lost_then_back_locks_after_a_start():
    sm = OperatorStateMachine()
    assert sm.link_status(0.0, False).after is State.LINK_LOST
    assert sm.link_status(0.1, True).after is State.WAITING
    sm.start(0.2, True)
    sm.link_status(0.3, False)
    assert sm.link_status(0.4, True).after is State.LOCKED


def test_home_then_waiting():
    sm = OperatorStateMachine()
    sm.start(0.0, True)
    assert sm.home(1.0).after is State.HOMING
    assert sm.toggle_pause(1.1) is None
    assert sm.home_reached(2.0).after is State.WAITING
    assert not sm.started


@pytest.mark.parametrize("state", list(State))
def test_the_panels_enabled_commands_are_the_ones_that_act(state):
    """A button is enabled in a state exactly when its command changes something there."""
    def acts(press) -> bool:
        sm = OperatorStateMachine()
        sm.state, sm.started = state, True
        return press(sm) is not None

    assert acts(lambda sm: sm.start(1.0, hand_present=True)) == (state in STARTS)
    assert acts(lambda sm: sm.toggle_pause(1.0)) == (state in PAUSES)
    assert acts(lambda sm: sm.home(1.0)) == (state in HOMES)
    assert acts(lambda sm: sm.reset(1.0)) == (state in RESETS)


def test_each_input_is_spoken_of_in_its_own_words():
    from console.pipeline.states import INPUT_KINDS, input_kind

    assert input_kind("demo") == input_kind("leap") == input_kind("replay:x.json") == "hand"
    assert input_kind("gamepad") == "gamepad"
    for kind in INPUT_KINDS:
        sm = OperatorStateMachine()
        sm.set_input(kind)
        words = [sm.message]
        words.append(sm.start(0.5, hand_present=False).message)
        sm.start(1.0, hand_present=True)
        words.append(sm.message)
        sm.toggle_pause(2.0)
        words.append(sm.toggle_pause(3.0).message)  # locked
        sm.lock_check(3.5, 0.0, 0.07)
        words.append(sm.hand_missing_for(4.0, 1.0, 0.5).message)
        said = " ".join(words)
        if kind in ("gizmo", "gamepad"):
            assert "hand" not in said.replace("the arm is holding", ""), said
            assert "sensor" not in said and "camera" not in said
            assert kind in said
        elif kind == "webcam":
            assert "camera" in said and "sensor" not in said
        elif kind == "xr":
            assert "headset" in said and "sensor" not in said
        else:
            assert "sensor" in said
    with pytest.raises(ValueError, match="unknown input kind"):
        OperatorStateMachine().set_input("telepathy")


def test_rewording_keeps_a_special_message_and_names_the_operating_hand():
    sm = OperatorStateMachine()
    sm.hand = "left"
    sm.start(0.0, hand_present=False)
    special = sm.message
    sm.set_input("webcam")
    assert sm.message == special  # said for a reason: not replaced
    sm.start(1.0, hand_present=True)
    sm.hand_missing_for(2.0, 1.0, 0.5)
    assert "left hand back in front of the camera" in sm.message
