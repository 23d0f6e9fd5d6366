"""The buoy trial's bookkeeping that the headless runner and the UI share."""

from __future__ import annotations

import numpy as np
import pytest

from console.params import PRESETS
from console.recording.trial_results import TrialResults
from console.runner import LoopSpec, build_loop
from console.runtime.trials import TrialKeeper, operator_name
from tests.consoles import config


@pytest.mark.slow
def test_the_trial_starts_once_the_arm_runs_and_is_kept_once(hdt, tmp_path):
    spec = hdt.settings.trial
    loop = build_loop(LoopSpec(hdt.settings, PRESETS["study"],
                               config(input_spec="demo", auto_start=True), trial=spec), hdt)
    results = TrialResults(tmp_path)
    keeper = TrialKeeper(loop, hdt.name, "demo", results, auto_start=spec,
                         operator=operator_name("  Ada  "))
    records = []
    dt = 1 / 120
    for i in range(int(60 / dt)):
        snap = loop.step(i * dt, dt)
        if not keeper.started:
            assert snap.trial is None  # nothing starts before the arm runs
        record = keeper.observe(snap)
        if record is not None:
            records.append(record)
        if records and i % 120 == 0:
            break
    for _ in range(240):  # the ended trial, seen again and again: kept once
        assert keeper.observe(loop.step(loop.snapshot().tick.time_s + dt, dt)) is None
    loop.stop()
    assert len(records) == 1
    record = records[0]
    assert record.outcome == "completed" and record.operator == "Ada"
    assert record.preset == "study"  # the parameters in force when it ended
    assert [r.id for r in results.records] == [record.id]


def test_operator_names_are_trimmed_and_bounded():
    assert operator_name("   ") == "anonymous"
    assert len(operator_name("x" * 500)) == 60


def run_trial_started_at(hdt, start_s: float) -> tuple[float, float, float]:
    """A demo run whose trial is started (as the panel does) at ``start_s``: the trial's
    left-buoy and total times, and the largest palm step between frames."""
    from console.runtime import inbox

    loop = build_loop(LoopSpec(hdt.settings, PRESETS["study"],
                               config(input_spec="demo", auto_start=True)), hdt)
    dt = 1 / 120
    try:
        i = 0
        while i * dt < start_s:
            loop.step(i * dt, dt)
            i += 1
        assert loop.post(inbox.StartTrial(hdt.settings.trial)) is None
        palms = []
        for _ in range(int(60 / dt)):
            snap = loop.step(i * dt, dt)
            i += 1
            if snap.tick.hand is not None:
                palms.append(snap.tick.hand.palm_position_m * 1000.0)
            if snap.trial is not None and snap.trial.ended:
                break
        assert snap.trial is not None and snap.trial.ended and snap.trial.total_s is not None
        steps = np.linalg.norm(np.diff(np.array(palms), axis=0), axis=1)
        return snap.trial.left_buoy_s, snap.trial.total_s, float(steps.max())
    finally:
        loop.stop()


@pytest.mark.slow
def test_a_trial_started_mid_cycle_restarts_the_demo_and_times_the_same_moves(hdt):
    """Started while the demo's hand is away at a buoy, the trial still takes as long as
    one started at the beginning: the demo restarts its moves, bringing the hand home
    smoothly (no jump of the palm)."""
    left_0, total_0, _ = run_trial_started_at(hdt, 0.5)
    left_mid, total_mid, biggest_step_mm = run_trial_started_at(hdt, 24.0)  # right buoy
    assert abs(total_mid - total_0) < 1.5, (total_0, total_mid)
    assert abs(left_mid - left_0) < 1.5
    assert total_0 < 25.0
    assert biggest_step_mm < 3.0  # about 0.1 mm a frame, and tremor: never a jump
