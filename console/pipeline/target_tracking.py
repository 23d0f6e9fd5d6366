"""Where the hand asks the tool to go (pipeline stages 1-2, one tick's part of them).

Each raw frame is parsed, the operating hand chosen and gated (``accept``); an accepted
frame maps to an offset from the baseline, the hand's pose at Start, and goes through the
input filters (``take``). The target is the anchor moved by that offset:

    offset = filters(hand_offset(hand, baseline))        [dx dy dz droll dpitch dyaw]
    target = anchor * offset

The anchor is the tool's initial pose from each Start; a re-base (a new scale, the other
hand) moves it to the target of the moment and takes the baseline again where the hand
is, so nothing moves.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import pinocchio as pin

from console.params import Params
from console.pipeline.hand import HandFrame
from console.pipeline.input_stage import InputStage
from console.pipeline.leap import Rejection, parse_hands
from console.pipeline.mapping import AxisMap, Baseline, hand_offset, target_pose


class TargetTracking:
    """The hand's target: the baseline, the anchor, the input filters and the offset."""

    def __init__(self, initial_pose: pin.SE3, axis_map: AxisMap) -> None:
        self._initial_pose = initial_pose
        self._axis_map = axis_map
        self.stage = InputStage()
        self.rejections: Counter[str] = Counter()  # frames refused, by reason
        self.baseline: Baseline | None = None
        self.anchor: pin.SE3 = initial_pose  # the tool pose a zero offset asks for
        self.rebase_pending = False  # re-base on the next accepted frame (the other hand)
        self.offset: np.ndarray | None = None  # filtered [dx dy dz droll dpitch dyaw]
        self.raw_offset: np.ndarray | None = None  # the same before any filter
        self.latest_hand: HandFrame | None = None
        self.last_hand_time_s: float | None = None  # the tick that accepted it

    # The one reset: motion measured from ``hand``, the filters at rest there.
    def _measure_from(self, hand: HandFrame, anchor: pin.SE3,
                      offset: np.ndarray | None) -> None:
        self.baseline = Baseline.of(hand)
        self.anchor = anchor
        self.stage.reset()
        # The dead band (and the One Euro filter, at a start) begin at the baseline (zero
        # offset): tremor between the baseline frame and the next must not get through as
        # the first sample.
        self.stage.deadband.reset(np.zeros(6))
        self.offset = offset
        self.raw_offset = None

    def start(self, params: Params) -> None:
        """At Start: the newest hand is the baseline, the anchor the initial pose."""
        assert self.latest_hand is not None
        self._measure_from(self.latest_hand, self._initial_pose, None)
        self.stage.start_at_rest(self.latest_hand.timestamp_s, params)

    def rebase(self) -> bool:
        """Measure the hand's motion from where it is now, from where the target is (the
        offset is zero again, or still None before the first); False when there is nothing
        to re-base from (no Start, no hand)."""
        if self.baseline is None or self.latest_hand is None:
            return False
        anchor = target_pose(self.anchor, self.offset) if self.offset is not None \
            else self.anchor
        self._measure_from(self.latest_hand, anchor,
                           np.zeros(6) if self.offset is not None else None)
        return True

    def homed(self) -> None:
        """The arm reached its initial pose: a zero offset asks for it again."""
        self.anchor = self._initial_pose
        self.offset = None

    def resume(self, baseline: Baseline | None, anchor: pin.SE3 | None) -> None:
        self.baseline = baseline
        self.anchor = anchor if anchor is not None else self._initial_pose

    def hand_fresh(self, now_s: float, params: Params) -> bool:
        return (self.last_hand_time_s is not None
                and now_s - self.last_hand_time_s <= params.hand_lost_timeout_s)

    def accept(self, frame: Any, now_s: float, params: Params) -> HandFrame | None:
        """Parse one raw frame, pick the operating hand and gate it; count the reason when
        it is refused."""
        try:
            stage = self.stage
            if not self.hand_fresh(now_s, params):
                # The hand was lost: what comes now is a new stream (a restarted tracker
                # starts its clock again), judged on its own. The arm locks on it.
                stage.gate.reset()
                stage.selector.reset()
                stage.reset_one_euro()
            if isinstance(frame, HandFrame):
                hand: HandFrame | Rejection = frame
            else:
                hands = parse_hands(frame)
                hand = hands if isinstance(hands, Rejection) else stage.selector.choose(
                    hands, params.operating_hand.value)
            if isinstance(hand, Rejection):
                self.rejections[hand.reason] += 1
                return None
            if hand.confidence < params.min_confidence:
                self.rejections["low_confidence"] += 1
                return None
            gate = stage.gate
            gate.max_palm_speed_m_s = params.max_palm_speed_m_s
            refused = gate.check(hand)
            if refused is not None:
                self.rejections[refused.reason] += 1
                return None
            return hand
        except Exception:  # a parser bug must not stop the arm's loop
            self.rejections["internal_error"] += 1
            return None

    def seen(self, hand: HandFrame, now_s: float) -> None:
        """An accepted frame is the newest hand."""
        self.latest_hand = hand
        self.last_hand_time_s = now_s

    def stabilise(self, hand: HandFrame, params: Params) -> None:
        """Map one accepted frame to a target offset and run the input filters."""
        if self.baseline is None:
            return
        p = params
        raw = hand_offset(hand, self.baseline, self._axis_map, p.scale_m_per_mm)
        self.raw_offset = raw
        thresholds = np.array([p.deadband_position_m] * 3 + [p.deadband_orientation_rad] * 3)
        held = self.stage.deadband.step(raw, thresholds)
        offset = self.stage.mean.step(held, p.mean_window)
        if p.one_euro:
            offset = self.stage.one_euro(offset, hand.timestamp_s, p)
        self.offset = offset

    def target(self) -> pin.SE3 | None:
        """Where the filtered hand asks the tool to go (base frame), once there is one."""
        if self.offset is None or self.baseline is None:
            return None
        return target_pose(self.anchor, self.offset)

    def raw_target(self) -> pin.SE3 | None:
        """Where the hand itself asks the tool to go, before any filter."""
        if self.raw_offset is None or self.baseline is None:
            return None
        return target_pose(self.anchor, self.raw_offset)
