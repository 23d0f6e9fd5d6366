"""The input stage: what each accepted hand frame goes through before the IK (pipeline stage 2).

    hand offset -> dead band -> moving mean -> One Euro (R^3 and SO(3)) -> prediction -> play

The study's dead band and mean filter, then (in the default preset) the One Euro filter
on the offset's position and rotation, a motion-gated prediction and a play sized from
the noise the filter leaves. The operating hand's selector and the cross-frame gate live
here too: they are the state an input frame meets on its way in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from console.params import Params
from console.pipeline.deadband import DeadBand, Play
from console.pipeline.gate import FrameGate
from console.pipeline.hand_select import HandSelector
from console.pipeline.mean_filter import MeanFilter
from console.pipeline.one_euro import (
    OneEuroRotation,
    OneEuroSettings,
    OneEuroVector,
    output_noise,
)


@dataclass
class InputStage:
    selector: HandSelector = field(default_factory=HandSelector)
    gate: FrameGate = field(default_factory=FrameGate)
    deadband: DeadBand = field(default_factory=DeadBand)
    mean: MeanFilter = field(default_factory=lambda: MeanFilter(angular=(3, 4, 5)))
    position: OneEuroVector = field(default_factory=OneEuroVector)
    rotation: OneEuroRotation = field(default_factory=OneEuroRotation)
    play_position: Play = field(default_factory=Play)
    play_rotation: Play = field(default_factory=Play)

    def reset(self) -> None:
        self.deadband.reset()
        self.mean.reset()
        self.reset_one_euro()

    def start_at_rest(self, t_s: float, p: Params) -> None:
        """The filters' first sample: the baseline itself (no offset) at its time."""
        self.reset_one_euro()
        if p.one_euro:
            self.one_euro(np.zeros(6), t_s, p)

    def reset_one_euro(self) -> None:
        self.position.reset()
        self.rotation.reset()
        self.play_position.reset()
        self.play_rotation.reset()

    def one_euro(self, offset: np.ndarray, t_s: float, p: Params) -> np.ndarray:
        """The One Euro filter on the offset's position (as a vector) and its rotation
        (on SO(3)), then the prediction, if any."""
        xyz = OneEuroSettings(p.one_euro_min_cutoff_hz, p.one_euro_beta,
                              p.one_euro_d_cutoff_hz, p.one_euro_noise_floor)
        rot = OneEuroSettings(p.one_euro_rot_min_cutoff_hz, p.one_euro_rot_beta,
                              p.one_euro_d_cutoff_hz, p.one_euro_noise_floor)
        position = self.position.step(offset[:3], t_s, xyz)
        rotation = self.rotation.step(pin.rpy.rpyToMatrix(*(float(a) for a in offset[3:])),
                                      t_s, rot)
        if p.prediction_s > 0:
            position = self.position.predict(p.prediction_s)
            rotation = self.rotation.predict(p.prediction_s)
        # The play swallows what noise the filter lets through when the hand is still.
        leftover = math.sqrt(3.0) * output_noise(self.position.noise.sigma,
                                                 p.one_euro_min_cutoff_hz,
                                                 self.position.interval_s)
        leftover_rot = math.sqrt(3.0) * output_noise(self.rotation.noise.sigma,
                                                     p.one_euro_rot_min_cutoff_hz,
                                                     self.rotation.interval_s)
        radius = max(p.play_position_m, p.play_noise_sigmas * leftover)
        radius_rot = max(p.play_orientation_rad, p.play_noise_sigmas * leftover_rot)
        return np.concatenate([self.play_position.step(position, radius),
                               self.play_rotation.step(pin.rpy.matrixToRpy(rotation),
                                                       radius_rot)])
