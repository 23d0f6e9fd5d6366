"""The operator state machine: what the arm may do, and what the operator is told.

    WAITING --start--> RUNNING <--> UNREACHABLE
    RUNNING/UNREACHABLE --pause--> PAUSED --resume--> LOCKED --hand on sphere--> RUNNING
    RUNNING/UNREACHABLE/LOCKED --no hand for the timeout--> HAND_LOST --hand back--> LOCKED
    any --link lost--> LINK_LOST --link back--> LOCKED (or WAITING before any start)
    any moving or holding --arm not following--> TRACKING_FAULT --resume--> LOCKED (or WAITING)
    any but ESTOP --arm measured far from its command--> POSE_MISMATCH --resume--> LOCKED
        (or WAITING), from the pose the arm is at
    any --emergency stop--> ESTOP --reset--> WAITING
    any but ESTOP --home--> HOMING --arrived--> WAITING
    RUNNING/UNREACHABLE/LOCKED/HAND_LOST/HOMING --nobody can see the arm--> DISPLAY_STOPPED
        --seen again--> LOCKED (or WAITING before any start)

Only RUNNING follows the hand and only HOMING moves towards home; every other state holds
the last command. Every transition is recorded as an event carrying the operator message.

"Seen" (``Unseen``): in the browser console the arm may move only while the console's
display is drawing and the tab in control shows fresh state (``console.runtime.watch``
decides); while it is not, the states that could move the arm become DISPLAY_STOPPED, and
Start (and the demo's own start) waits. Back in view, the arm is locked: the hand finds the
sphere before it moves again.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class State(StrEnum):
    WAITING = "waiting"
    RUNNING = "running"
    PAUSED = "paused"
    LOCKED = "locked"
    UNREACHABLE = "unreachable"
    HAND_LOST = "hand_lost"
    LINK_LOST = "link_lost"
    TRACKING_FAULT = "tracking_fault"
    ESTOP = "estop"
    HOMING = "homing"
    POSE_MISMATCH = "pose_mismatch"
    DISPLAY_STOPPED = "display_stopped"


@dataclass(frozen=True)
class Unseen:
    """Why nobody can see the arm now (the console's display stopped drawing, the tab in
    control shows nothing fresh, no tab is in control): the arm must not move."""

    cause: str  # "display_stopped", "view_stale", "no_view": recorded with the transition
    detail: str  # a sentence for the operator (and the recording)


MESSAGES: dict[State, str] = {
    State.WAITING: "Place your right hand over the sensor and press S to start",
    State.RUNNING: "Running: the arm follows your right hand",
    State.PAUSED: "Program is paused",
    State.LOCKED: "Program is locked, place your right hand over the sphere to unlock",
    State.UNREACHABLE: "Position not reachable",
    State.HAND_LOST: "Hand lost: the arm is holding; bring your right hand back over the sensor",
    State.LINK_LOST: "Link to the arm lost: holding until it returns",
    State.TRACKING_FAULT: "The arm is not following its command: holding where it is; "
                          "press space to go on",
    State.ESTOP: "EMERGENCY STOP: the arm is stopped; reset to continue",
    State.HOMING: "Moving to the home pose",
    State.POSE_MISMATCH: "The arm is far from where the console last had it: nothing is "
                         "sent; check it is the right arm, then press space to go on from "
                         "where it is",
    State.DISPLAY_STOPPED: "Nobody can see the arm: it holds where it is until the display "
                           "is back, then locks",
}

# What the operator drives with changes what they are told: a hand over the Leap (the
# messages above), a hand in front of a webcam, the gizmo in the scene, or a gamepad. Only
# the sentences that name the hand differ; "start_without_hand" is S pressed with none.
INPUT_KINDS = ("hand", "webcam", "xr", "gizmo", "gamepad")
INPUT_MESSAGES: dict[str, dict[State | str, str]] = {
    "hand": {"start_without_hand": "No right hand seen: place your right hand over the "
                                   "sensor, then press S"},
    "webcam": {
        State.WAITING: "Hold your right hand up in front of the camera and press S to start",
        State.HAND_LOST: "Hand lost: the arm is holding; bring your right hand back in front "
                         "of the camera",
        "start_without_hand": "No right hand seen: hold your right hand up in front of the "
                              "camera, then press S",
    },
    "xr": {
        State.WAITING: "Hold your right hand out in front of you and press S to start",
        State.LOCKED: "Program is locked: put your right hand into the sphere to unlock",
        State.HAND_LOST: "Hand lost: the arm is holding; bring your right hand back into the "
                         "headset's view",
        "start_without_hand": "No right hand seen: hold your right hand out in front of the "
                              "headset, then press S",
    },
    "gizmo": {
        State.WAITING: "Press S to start, then drag the gizmo: the arm follows it",
        State.RUNNING: "Running: the arm follows the gizmo",
        State.LOCKED: "Program is locked: drag the gizmo into the sphere to unlock",
        State.HAND_LOST: "No gizmo pose: the arm is holding",
        "start_without_hand": "No gizmo pose yet: press S again in a moment",
    },
    "gamepad": {
        State.WAITING: "Press S to start, then hold LB and use the sticks: the arm follows",
        State.RUNNING: "Running: hold LB and use the sticks to move the arm",
        State.LOCKED: "Program is locked: hold LB and jog the tool into the sphere to unlock",
        State.HAND_LOST: "LB released or the gamepad page stopped: the arm is holding; hold "
                         "LB to go on",
        "start_without_hand": "Nothing from the gamepad yet: open its page (the link under "
                              "Control), hold LB, then press S",
    },
}


def input_kind(input_spec: str) -> str:
    """The words to use for an input (``--input``): a Leap, a replay of one or the demo's
    synthetic hand are all "hand"."""
    return input_spec if input_spec in INPUT_KINDS else "hand"


FOLLOWING = frozenset({State.RUNNING, State.UNREACHABLE})
HOLDING = frozenset(
    {State.WAITING, State.PAUSED, State.LOCKED, State.HAND_LOST, State.LINK_LOST, State.ESTOP,
     State.TRACKING_FAULT, State.POSE_MISMATCH, State.DISPLAY_STOPPED}
)
# The states that move the arm, or go on to move it with no operator command (the hand on
# the sphere, the hand back): held while nobody can see the arm.
MOVES_UNSEEN = FOLLOWING | {State.LOCKED, State.HAND_LOST, State.HOMING}
NO_LINK_YET = "Waiting for the arm: no joint states from the link yet"

# The states in which each operator command does something (what a panel enables).
STARTS = frozenset({State.WAITING})
PAUSES = FOLLOWING | {State.LOCKED, State.PAUSED, State.TRACKING_FAULT, State.POSE_MISMATCH,
                     State.DISPLAY_STOPPED}
HOMES = frozenset(State) - {State.ESTOP, State.HOMING, State.LINK_LOST, State.TRACKING_FAULT,
                            State.POSE_MISMATCH, State.DISPLAY_STOPPED}
RESETS = frozenset({State.ESTOP})



@dataclass(frozen=True)
class Transition:
    time_s: float
    before: State
    after: State
    cause: str
    message: str


class OperatorStateMachine:
    def __init__(self, now_s: float = 0.0) -> None:
        self.state = State.WAITING
        self.hand = "right"  # the operating hand, which the messages name
        self.input = "hand"  # what the operator drives with (``INPUT_KINDS``)
        self.message = MESSAGES[State.WAITING]
        self.started = False  # a baseline exists
        self.linked = False  # measured states have come at least once
        self._unseen_cause = ""  # why the arm is held unseen (DISPLAY_STOPPED)
        self.events: list[Transition] = [
            Transition(now_s, State.WAITING, State.WAITING, "init", self.message)
        ]

    def words(self, key: State | str) -> str:
        """The sentence for a state (or a special case) in the words of the input in use."""
        text = INPUT_MESSAGES[self.input].get(key) or MESSAGES[key]  # type: ignore[index]
        return text.replace("right hand", f"{self.hand} hand")

    def set_input(self, kind: str) -> None:
        """Speak of this input from now on (``INPUT_KINDS``; ValueError otherwise); the
        message in force is reworded when it is a state's plain one."""
        if kind not in INPUT_KINDS:
            raise ValueError(f"unknown input kind {kind!r}: {', '.join(INPUT_KINDS)}")
        plain = self.message == self.words(self.state)
        self.input = kind
        if plain:
            self.message = self.words(self.state)

    def _go(self, after: State, now_s: float, cause: str, message: str | None = None) -> Transition:
        text = message.replace("right hand", f"{self.hand} hand") if message \
            else self.words(after)
        t = Transition(now_s, self.state, after, cause, text)
        self.state = after
        self.message = t.message
        self.events.append(t)
        return t

    # Operator commands ---------------------------------------------------------------

    def start(self, now_s: float, hand_present: bool,
              unseen: Unseen | None = None) -> Transition | None:
        if self.state is not State.WAITING:
            return None
        if unseen is not None:
            # Stay waiting: an arm nobody can see does not start.
            return self._go(State.WAITING, now_s, "start_unseen",
                            f"Not started: {unseen.detail}")
        if not hand_present:
            # Stay waiting, but say why S did nothing.
            return self._go(State.WAITING, now_s, "start_without_hand",
                            self.words("start_without_hand"))
        self.started = True
        return self._go(State.RUNNING, now_s, "start")

    def toggle_pause(self, now_s: float) -> Transition | None:
        if self.state in FOLLOWING or self.state in (State.LOCKED, State.DISPLAY_STOPPED):
            return self._go(State.PAUSED, now_s, "pause")
        if self.state is State.PAUSED:
            return self._go(State.LOCKED, now_s, "resume")
        if self.state is State.TRACKING_FAULT:
            return self._go(State.LOCKED if self.started else State.WAITING, now_s,
                            "fault_acknowledged")
        if self.state is State.POSE_MISMATCH:
            return self._go(State.LOCKED if self.started else State.WAITING, now_s,
                            "pose_accepted")
        return None

    def lock(self, now_s: float, cause: str = "handed_over") -> Transition | None:
        """Lock the arm for a new operator (they took control: they must find the sphere
        with their own hand before it moves again)."""
        if self.state in FOLLOWING or self.state in (State.HOMING, State.PAUSED):
            return self._go(State.LOCKED, now_s, cause)
        return None

    def hold_for_nobody(self, now_s: float) -> Transition | None:
        """Nobody is in control (released, or the operator's tab went away): pause."""
        if self.state in FOLLOWING or self.state in (State.HOMING, State.LOCKED,
                                                     State.DISPLAY_STOPPED):
            return self._go(State.PAUSED, now_s, "nobody_in_control",
                            "Paused: nobody is in control. Take control to go on")
        return None

    def resumed(self, now_s: float, started: bool) -> Transition:
        """A restarted control loop picks up an earlier one's arm: locked, when a start
        had been given (the hand must find the sphere again), else waiting."""
        self.started = started
        return self._go(State.LOCKED if started else State.WAITING, now_s, "loop_restarted")

    def emergency_stop(self, now_s: float) -> Transition | None:
        if self.state is State.ESTOP:
            return None
        return self._go(State.ESTOP, now_s, "emergency_stop")

    def reset(self, now_s: float) -> Transition | None:
        if self.state is not State.ESTOP:
            return None
        self.started = False
        return self._go(State.WAITING, now_s, "reset")

    def home(self, now_s: float) -> Transition | None:
        if self.state not in HOMES:
            return None
        self.started = False
        return self._go(State.HOMING, now_s, "home")

    # Observations ----------------------------------------------------------------------

    def home_reached(self, now_s: float) -> Transition | None:
        if self.state is State.HOMING:
            return self._go(State.WAITING, now_s, "home_reached")
        return None

    def hand_missing_for(
        self, now_s: float, missing_s: float, timeout_s: float
    ) -> Transition | None:
        if missing_s > timeout_s and (self.state in FOLLOWING or self.state is State.LOCKED):
            return self._go(State.HAND_LOST, now_s, "hand_lost")
        return None

    def hand_back(self, now_s: float) -> Transition | None:
        if self.state is State.HAND_LOST:
            return self._go(State.LOCKED, now_s, "hand_back")
        return None

    def ik_outcome(self, now_s: float, reachable: bool, detail: str = "") -> Transition | None:
        msg = MESSAGES[State.UNREACHABLE] + (f" ({detail})" if detail else "")
        if self.state is State.RUNNING and not reachable:
            return self._go(State.UNREACHABLE, now_s, "unreachable", msg)
        if self.state is State.UNREACHABLE and not reachable and msg != self.message:
            # Still out of reach, for another reason (following the nearest pose now, or
            # a singularity): the operator is told what the arm does.
            return self._go(State.UNREACHABLE, now_s, "unreachable", msg)
        if self.state is State.UNREACHABLE and reachable:
            return self._go(State.RUNNING, now_s, "reachable")
        return None

    def lock_check(self, now_s: float, distance_m: float, radius_m: float) -> Transition | None:
        if self.state is State.LOCKED and distance_m <= radius_m:
            return self._go(State.RUNNING, now_s, "unlocked")
        return None

    def link_status(self, now_s: float, connected: bool) -> Transition | None:
        if not connected and self.state not in (State.LINK_LOST, State.ESTOP):
            if not self.linked:
                return self._go(State.LINK_LOST, now_s, "no_link_yet", NO_LINK_YET)
            return self._go(State.LINK_LOST, now_s, "link_lost")
        if connected:
            self.linked = True
            if self.state is State.LINK_LOST:
                return self._go(State.LOCKED if self.started else State.WAITING, now_s,
                                "link_back")
        return None

    def watch(self, now_s: float, unseen: Unseen | None) -> Transition | None:
        """Hold an arm nobody can see (``unseen``: why not); lock it once it is seen again
        (the hand must find the sphere), or wait when it had not been started."""
        if unseen is not None:
            # Into the hold; or still unseen for another reason, which the operator is told.
            if self.state in MOVES_UNSEEN or (self.state is State.DISPLAY_STOPPED
                                              and self._unseen_cause != unseen.cause):
                self._unseen_cause = unseen.cause
                return self._go(State.DISPLAY_STOPPED, now_s, unseen.cause,
                                f"{unseen.detail}: the arm holds where it is, and locks once "
                                "it is seen again")
            return None
        if self.state is State.DISPLAY_STOPPED:
            self._unseen_cause = ""
            return self._go(State.LOCKED if self.started else State.WAITING, now_s, "seen_again")
        return None

    def tracking_fault(self, now_s: float, detail: str) -> Transition | None:
        if self.state in (State.ESTOP, State.LINK_LOST, State.TRACKING_FAULT):
            return None
        return self._go(State.TRACKING_FAULT, now_s, "tracking_fault",
                        f"The arm is not following its command ({detail}): holding where "
                        "it is; press space to go on")

    def pose_mismatch(self, now_s: float, detail: str) -> Transition | None:
        """The arm was measured far from its command (back after a loss, or a tracking
        fault too large to be an arm stopped short): refused, not adopted. In an e-stop
        the e-stop stays, and says so."""
        if self.state is State.ESTOP:
            return self._go(State.ESTOP, now_s, "pose_mismatch",
                            f"EMERGENCY STOP; the arm is far from its last command ({detail}): "
                            "nothing is sent; reset to go on from where it is")
        if self.state is State.POSE_MISMATCH:
            return None
        return self._go(State.POSE_MISMATCH, now_s, "pose_mismatch",
                        f"The arm is far from where the console last had it ({detail}): "
                        "nothing is sent; check it is the right arm, then press space to go "
                        "on from where it is")
