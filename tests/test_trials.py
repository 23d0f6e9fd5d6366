"""The buoy trial's bookkeeping that the headless runner and the UI share."""

from __future__ import annotations

from console.params import PRESETS
from console.recording.trial_results import TrialResults
from console.runner import LoopSpec, RunOptions, build_loop
from console.runtime.trials import TrialKeeper, operator_name


def test_the_trial_starts_once_the_arm_runs_and_is_kept_once(hdt, tmp_path):
    spec = hdt.settings.trial
    loop = build_loop(LoopSpec(hdt.settings, PRESETS["study"],
                               RunOptions(input_spec="demo", auto_start=True), trial=spec), hdt)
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
