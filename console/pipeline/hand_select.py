"""Which hand in the tracker's view is the operator's: the operating hand, whatever else
the tracker sees.

The study's tracker refused a frame with two hands, so an operator whose other hand came
into view stopped the arm, and a left-handed operator could not use it at all. Here the
operator names the operating hand (right or left); each frame's hands are chosen by, in
order:

1. the hand the console is following (the tracker's id): kept even when the tracker
   relabels it left-for-right for a frame or two, since its geometry is still the
   operating hand's (a label flip must not flip the arm);
2. else the hands of the operating kind: one is taken; of several, the one nearest to
   where the followed palm last was;
3. else none: the frame is refused ("no right hand"), and the arm holds once the hand
   has been missing for the hand-lost timeout.

The other hands are ignored and counted. The chosen hand comes back read as a right hand
(``HandFrame.as_right_hand`` when the operating hand is the left).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from console.pipeline.hand import HandFrame
from console.pipeline.leap import Rejection, no_operating_hand

HANDS = ("right", "left")


@dataclass
class HandSelector:
    counts: Counter[str] = field(default_factory=Counter)  # what was chosen, and why
    _followed_id: int | None = None
    _last_palm_m: np.ndarray | None = None

    def reset(self) -> None:
        """The hand was lost: choose afresh."""
        self._followed_id = None
        self._last_palm_m = None

    def choose(self, hands: tuple[HandFrame, ...], operating_hand: str) -> HandFrame | Rejection:
        if operating_hand not in HANDS:
            raise ValueError(f"the operating hand is 'right' or 'left', not {operating_hand!r}")
        chosen: HandFrame | None = None
        followed = [h for h in hands if self._followed_id is not None
                    and h.hand_id == self._followed_id]
        if followed:
            chosen = followed[0]
            if chosen.kind != operating_hand:
                self.counts["label_flip_followed"] += 1
        else:
            mine = [h for h in hands if h.kind == operating_hand]
            if len(mine) == 1:
                chosen = mine[0]
            elif mine:
                self.counts[f"nearest_of_{len(mine)}_{operating_hand}"] += 1
                last = self._last_palm_m
                chosen = mine[0] if last is None else min(
                    mine, key=lambda h: float(np.linalg.norm(h.palm_position_m - last)))
        if chosen is None:
            return no_operating_hand(operating_hand)
        ignored = len(hands) - 1
        if ignored:
            self.counts["other_hand_ignored"] += ignored
        self._followed_id = chosen.hand_id
        self._last_palm_m = chosen.palm_position_m
        return chosen.as_right_hand() if operating_hand == "left" else chosen
