"""Is the arm where the console thinks it is? The link's side of a tick (pipeline stage 2).

Three things, one object:

- **The link coming back.** Measured states after none (at the first, or after a loss)
  mean the command starts again from where the arm now is, unless the arm is further
  than ``pose_mismatch_rad`` from where the console last had it,

      max_i |q_meas,i - q_cmd,i| > pose_mismatch_rad,

  which the operator must accept first (the pose is *refused* until then: nothing is
  sent).
- **Tracking.** The measured arm should follow the command (``link_health``'s
  ``TrackingMonitor``); a fault far past the tolerance is another arm, or states from
  someone else, and is refused as a mismatch, never made the command.
- **The refusal itself**, kept until a pose is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from console.params import Params
from console.pipeline.link_health import TrackingFault, TrackingMonitor


@dataclass(frozen=True)
class LinkArrival:
    """The link came up this tick; ``before``: it had been up earlier in this run (so
    the arm was driven, and its pose is checked against the command)."""

    before: bool


class LinkSupervision:
    def __init__(self, joint_names: tuple[str, ...]) -> None:
        self._names = joint_names
        self.tracking = TrackingMonitor(joint_names)
        self._up = False  # measured states were coming at the last tick
        self._was_up = False  # the link has been up (commands went to the arm)
        self.pose_refused = False  # a far-off measured pose waits for the operator

    def observe(self, link_connected: bool) -> LinkArrival | None:
        """This tick's link: its arrival, if it came up now."""
        came = link_connected and not self._up
        before = self._was_up
        self._up = link_connected
        self._was_up = self._was_up or link_connected
        return LinkArrival(before) if came else None

    def far_from(self, q_arm: np.ndarray, measured_q: np.ndarray, p: Params) -> str | None:
        """How the measured arm is further than ``pose_mismatch_rad`` from the command
        ``q_arm`` (arm joints), or None when it is not (or the measurement is unusable)."""
        q = np.asarray(measured_q, dtype=float)[: len(q_arm)]
        if q.shape != q_arm.shape or not np.all(np.isfinite(q)):
            return None
        error = np.abs(q - q_arm)
        worst = int(np.argmax(error))
        if error[worst] <= p.pose_mismatch_rad:
            return None
        return f"{self._names[worst]} {error[worst]:.2f} rad away"

    def tracking_fault(self, now_s: float, q_arm: np.ndarray, measured_q: np.ndarray | None,
                       checked: bool, p: Params) -> TrackingFault | None:
        """The arm's tracking of the command (arm joints only: fingers closing on an
        object stop short of their command by design); ``checked``: whether this tick's
        state is one the arm is driven in. A fault far past the tolerance refuses the
        pose."""
        if measured_q is None or not checked or self.pose_refused:
            self.tracking.reset()
            return None
        fault = self.tracking.update(now_s, q_arm, np.asarray(measured_q)[: len(q_arm)],
                                     p.tracking_tolerance_rad, p.tracking_fault_s,
                                     far_rad=p.pose_mismatch_rad)
        if fault is not None and fault.error_rad > p.pose_mismatch_rad:
            self.pose_refused = True
        return fault
