"""The buoy trial's bookkeeping, shared by the headless runner and the browser UI: start a
trial once the arm runs (when asked to), and keep each trial's result once, when it ends.
"""

from __future__ import annotations

from dataclasses import dataclass

from console.params import preset_name
from console.pipeline.states import State
from console.pipeline.trial import TrialSpec
from console.recording.trial_results import TrialRecord, TrialResults
from console.runtime import inbox
from console.runtime.handle import LoopHandle
from console.runtime.loop import Snapshot

OPERATOR_NAME_CHARS = 60


def operator_name(text: str) -> str:
    return text.strip()[:OPERATOR_NAME_CHARS] or "anonymous"


@dataclass
class TrialKeeper:
    """Watches the snapshots of one loop (``observe``, from one thread)."""

    loop: LoopHandle
    robot: str
    input_spec: str
    results: TrialResults | None  # None: results are not kept
    auto_start: TrialSpec | None = None  # start this trial once the arm runs
    operator: str = "anonymous"
    started: bool = False
    _kept_started_s: float | None = None

    def start(self, spec: TrialSpec, operator: str | None = None) -> str | None:
        if operator is not None:
            self.operator = operator_name(operator)
        reason = self.loop.post(inbox.StartTrial(spec))
        self.started = self.started or reason is None
        return reason

    def observe(self, snap: Snapshot) -> TrialRecord | None:
        """Start the waiting trial if the arm now runs; the record of a trial that has just
        ended (kept in the results, if any). OSError: the result could not be written."""
        if self.auto_start is not None and snap.tick.state is State.RUNNING:
            spec, self.auto_start = self.auto_start, None
            self.start(spec)
        status = snap.trial
        if status is None or not status.ended or status.started_s == self._kept_started_s:
            return None
        self._kept_started_s = status.started_s
        # The preset the trial ran with: the parameters in effect when it ended.
        record = TrialRecord.of(status, operator=self.operator, input_spec=self.input_spec,
                                robot=self.robot, preset=preset_name(snap.params),
                                params=snap.params.to_dict())
        if self.results is not None:
            self.results.add(record)
        return record
