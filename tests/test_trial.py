"""The buoy trial: the clock and its rules, contact detection, results that last, and the
headless run of the scripted operator (issue 7)."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from console.pipeline.ik import IKSolver
from console.pipeline.mapping import palm_offset_mm
from console.pipeline.touch import TouchSensor
from console.pipeline.trial import Buoy, BuoyTrial, TrialPhase, TrialSpec
from console.recording.trial_results import (
    QUESTIONS,
    TrialRecord,
    TrialResults,
    compare_inputs,
)
from console.robots import load_robot
from console.robots.paths import REPO_ROOT

LEFT = Buoy("left", (0.0, 0.2, 0.0), 0.05)
RIGHT = Buoy("right", (0.0, -0.2, 0.0), 0.05)
SPEC = TrialSpec(LEFT, RIGHT)
NONE: frozenset[str] = frozenset()
L, R = frozenset({"left"}), frozenset({"right"})


def run(trial: BuoyTrial, timeline: list[tuple[float, frozenset[str]]], dt: float = 0.01):
    """Feed contact per interval: [(until_s, touching), ...], ticking every dt."""
    t = 0.0
    status = trial.status()
    for until, touching in timeline:
        while t < until - 1e-9:
            t = round(t + dt, 6)
            status = trial.update(t, touching)
    return status


def test_a_completed_trial_reports_the_studys_three_times():
    trial = BuoyTrial(SPEC)
    trial.start(0.0)
    s = run(trial, [(4.0, NONE), (14.5, L), (20.0, NONE), (21.0, R)])
    assert s.phase is TrialPhase.COMPLETED
    assert s.left_buoy_s == pytest.approx(4.01, abs=0.02)  # first tick in contact
    # The right buoy is touched on the first tick after 20 s, 6 s after the hold ended.
    assert s.right_buoy_s == pytest.approx(6.0, abs=0.02)
    assert s.total_s == pytest.approx(20.01, abs=0.02)
    assert "Completed in 20.0 s" in s.describe()


def test_the_countdown_runs_while_in_contact_and_restarts_when_contact_is_lost():
    trial = BuoyTrial(SPEC)
    trial.start(0.0)
    s = run(trial, [(2.0, NONE), (8.0, L)])
    assert s.phase is TrialPhase.HOLDING_LEFT
    assert s.hold_remaining_s == pytest.approx(4.0, abs=0.02)
    s = run(trial, [(8.5, NONE)])  # contact lost 6 s in: back to reaching for it
    assert s.phase is TrialPhase.TO_LEFT and s.hold_remaining_s is None
    trial2 = BuoyTrial(SPEC)
    trial2.start(0.0)
    s = run(trial2, [(2.0, NONE), (8.0, L), (8.5, NONE), (18.4, L)])
    assert s.phase is TrialPhase.HOLDING_LEFT  # 9.9 s of the new contact: not yet
    s = run(trial2, [(18.6, L)])
    assert s.phase is TrialPhase.TO_RIGHT
    assert s.left_buoy_s == pytest.approx(8.51, abs=0.02)  # the touch that held


def test_touching_the_right_buoy_first_does_not_count():
    trial = BuoyTrial(SPEC)
    trial.start(0.0)
    s = run(trial, [(5.0, R), (6.0, L | R)])
    assert s.phase is TrialPhase.HOLDING_LEFT


def test_over_the_time_limit_is_a_failed_trial():
    trial = BuoyTrial(SPEC)
    trial.start(100.0)
    s = trial.update(100.0 + 329.9, L)
    assert s.phase is TrialPhase.HOLDING_LEFT
    s = trial.update(100.0 + 330.1, L)
    assert s.phase is TrialPhase.FAILED and s.total_s is None
    assert "330 s" in s.reason
    assert trial.update(500.0, R).phase is TrialPhase.FAILED  # ended stays ended


def test_abort_ends_an_active_trial_only():
    trial = BuoyTrial(SPEC)
    trial.abort(1.0)
    assert trial.phase is TrialPhase.READY
    trial.start(0.0)
    trial.update(3.0, L)
    trial.abort(4.0)
    s = trial.status()
    assert s.phase is TrialPhase.ABORTED and s.elapsed_s == pytest.approx(4.0)
    trial.start(10.0)  # a fresh trial, nothing carried over
    s = trial.update(11.0, NONE)
    assert s.phase is TrialPhase.TO_LEFT and s.left_buoy_s is None and s.elapsed_s == 1.0


def test_bad_buoys_and_specs_are_refused():
    with pytest.raises(ValueError, match="radius"):
        Buoy("x", (0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="finite"):
        Buoy("x", (0, float("inf"), 0), 0.05)
    with pytest.raises(ValueError, match="time limit"):
        TrialSpec(LEFT, RIGHT, hold_s=10, time_limit_s=5)


# Contact ---------------------------------------------------------------------------------

def test_contact_is_the_hand_inside_a_buoy_not_near_it(hdt):
    sensor = TouchSensor(hdt.collision, (hdt.settings.trial.left, hdt.settings.trial.right))
    q0 = np.concatenate([hdt.initial_joints, hdt.hand_initial])
    tip = hdt.initial_pose.translation
    assert sensor.touched(q0, tip) == NONE
    # The left buoy moved onto the tool point: touched.
    here = Buoy("left", tuple(tip), 0.05)
    assert TouchSensor(hdt.collision, (here,)).touched(q0, tip) == L
    # A buoy centred 4 cm off the index finger's back face (the finger is a box 22 mm
    # thick): touched with a 5 cm radius, not with a 3 cm one, whatever the tool point.
    data = hdt.full_model.createData()
    pin.framesForwardKinematics(hdt.full_model, data, hdt.collision.full_config(q0))
    finger = data.oMf[hdt.full_model.getFrameId("index_prox_link")]
    centre = tuple(finger.act(np.array([0.011 + 0.04, -0.035, 0.0])))
    far = tip + 10.0
    assert TouchSensor(hdt.collision, (Buoy("left", centre, 0.05),)).touched(q0, far) == L
    assert TouchSensor(hdt.collision, (Buoy("left", centre, 0.03),)).touched(q0, far) == NONE


@pytest.mark.parametrize("name", ["hdt_adroit", "panda", "ur5", "kinova", "reach_alpha5",
                                  "reach_bravo7"])
def test_every_robots_buoys_are_reachable_with_the_initial_orientation(name):
    robot = load_robot(name)
    spec = robot.settings.trial
    assert spec is not None
    for buoy in (spec.left, spec.right):
        target = pin.SE3(robot.initial_pose.rotation, np.array(buoy.centre_m))
        result = IKSolver(robot.kinematics).solve(target, robot.initial_joints, budget_s=0.5)
        assert result.q is not None, f"{name}: the {buoy.name} buoy is out of reach"
    # Left and right as the operator sees them: moving the hand left (tracker -x) takes
    # the tool to the left buoy.
    home = robot.initial_pose.translation
    am, scale = robot.settings.axis_map, 0.005
    assert palm_offset_mm(np.subtract(spec.left.centre_m, home), am, scale)[0] < 0
    assert palm_offset_mm(np.subtract(spec.right.centre_m, home), am, scale)[0] > 0
    # Either side of the arm, apart, and neither touched before the operator moves.
    d = np.linalg.norm(np.subtract(spec.left.centre_m, spec.right.centre_m))
    assert d > 4 * spec.left.radius_m
    q0 = np.concatenate([robot.initial_joints, robot.hand_initial])
    sensor = TouchSensor(robot.collision, (spec.left, spec.right))
    assert sensor.touched(q0, robot.initial_pose.translation) == NONE


# Results ---------------------------------------------------------------------------------

def finished(phase: TrialPhase, total: float | None, left: float | None = 5.0):
    trial = BuoyTrial(SPEC)
    trial.start(0.0)
    if phase is TrialPhase.COMPLETED:
        run(trial, [(left, NONE), (left + 10.1, L), (total - 0.01, NONE), (total, R)])
    elif phase is TrialPhase.ABORTED:
        trial.abort(3.0)
    else:
        trial.update(331.0, NONE)
    return trial.status()


def record(input_spec: str, phase: TrialPhase, total: float | None = None, **kw):
    return TrialRecord.of(finished(phase, total), operator=kw.get("operator", "ann"),
                          input_spec=input_spec, robot="hdt_adroit", preset="defaults",
                          params={"alpha": 0.4})


def test_results_last_across_runs_with_their_answers(tmp_path):
    store = TrialResults(tmp_path / "sessions")
    r = record("demo", TrialPhase.COMPLETED, 21.0)
    store.add(r)
    answers = {q: i + 1 for i, q in enumerate(QUESTIONS)}
    store.set_questionnaire(r.id, answers)
    again = TrialResults(tmp_path / "sessions")
    assert len(again.records) == 1
    kept = again.records[0]
    assert kept.total_s == pytest.approx(21.0, abs=0.02) and kept.outcome == "completed"
    assert kept.questionnaire == answers and kept.params == {"alpha": 0.4}


def test_questionnaire_answers_are_checked(tmp_path):
    store = TrialResults(tmp_path)
    r = record("demo", TrialPhase.COMPLETED, 21.0)
    store.add(r)
    good = dict.fromkeys(QUESTIONS, 3)
    with pytest.raises(ValueError, match="1 to 5"):
        store.set_questionnaire(r.id, {**good, "precise": 6})
    with pytest.raises(ValueError, match="1 to 5"):
        store.set_questionnaire(r.id, {**good, "precise": 2.5})
    with pytest.raises(ValueError, match="missing in_control"):
        store.set_questionnaire(r.id, {k: v for k, v in good.items() if k != "in_control"})
    with pytest.raises(ValueError, match="no trial"):
        store.set_questionnaire("nope", good)
    assert TrialResults(tmp_path).records[0].questionnaire is None


def test_an_unreadable_results_file_is_kept_aside_not_overwritten(tmp_path):
    (tmp_path / "trials.json").write_text("{not json")
    store = TrialResults(tmp_path)
    assert store.records == () and "could not be read" in store.note
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("trials.json.unreadable")]
    assert len(aside) == 1 and aside[0].read_text() == "{not json"
    store.add(record("demo", TrialPhase.COMPLETED, 21.0))
    assert len(TrialResults(tmp_path).records) == 1


def test_csv_export_has_a_row_per_trial_with_its_answers(tmp_path):
    store = TrialResults(tmp_path)
    a = record("demo", TrialPhase.COMPLETED, 21.0)
    store.add(a)
    store.add(record("gizmo", TrialPhase.FAILED))
    store.set_questionnaire(a.id, dict.fromkeys(QUESTIONS, 4))
    rows = list(csv.DictReader(io.StringIO(store.export_csv().read_text())))
    assert [r["input"] for r in rows] == ["demo", "gizmo"]
    assert float(rows[0]["total_s"]) == pytest.approx(21.0, abs=0.02)
    assert rows[0]["intuitive"] == "4" and rows[1]["intuitive"] == ""
    assert rows[1]["outcome"] == "failed" and rows[1]["total_s"] == ""
    assert "330 s" in rows[1]["reason"]


def test_the_comparison_gives_per_input_means_spread_and_completion():
    records = [record("demo", TrialPhase.COMPLETED, 20.0), record("demo", TrialPhase.COMPLETED,
                                                                   30.0),
               record("demo", TrialPhase.FAILED), record("demo", TrialPhase.ABORTED),
               record("gizmo", TrialPhase.COMPLETED, 40.0)]
    records[0] = replace(records[0], questionnaire=dict.fromkeys(QUESTIONS, 2))
    records[1] = replace(records[1], questionnaire=dict.fromkeys(QUESTIONS, 4))
    demo, gizmo = compare_inputs(records)
    assert demo.input == "demo" and demo.trials == 3 and demo.completed == 2  # abort left out
    assert demo.completion_rate == pytest.approx(2 / 3)
    assert demo.total_mean_s == pytest.approx(25.0, abs=0.05)
    assert demo.total_sd_s == pytest.approx(np.std([20.0, 30.0], ddof=1), abs=0.05)
    assert demo.questionnaire_means["precise"] == 3.0
    assert gizmo.completed == 1 and gizmo.total_sd_s == 0.0 and gizmo.questionnaire_means == {}


# Headless --------------------------------------------------------------------------------

def trial_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console", "trial", *args],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.mark.process
def test_the_scripted_operator_completes_the_trial_headless(tmp_path):
    p = trial_cli("--input", "demo", "--headless", "--json", "--sessions", str(tmp_path))
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["outcome"] == "completed"
    # The script reaches the left buoy in about 5 s and the right about 6 s after the
    # hold; the whole trial takes about 21 s.
    assert 2.0 < result["left_buoy_s"] < 9.0
    assert result["left_buoy_s"] + 10.0 < result["total_s"] < 40.0
    kept = TrialResults(tmp_path).records
    assert len(kept) == 1 and kept[0].id == result["id"] and kept[0].input == "demo"


@pytest.mark.process
@pytest.mark.parametrize("name", ["reach_alpha5", "reach_bravo7"])
def test_the_scripted_operator_completes_the_trial_on_each_reach_arm(name, tmp_path):
    p = trial_cli("--input", "demo", "--headless", "--json", "--robot", name,
                  "--sessions", str(tmp_path))
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["outcome"] == "completed" and result["robot"] == name, result


@pytest.mark.process
def test_unreachable_buoys_fail_cleanly(tmp_path):
    p = trial_cli("--input", "demo", "--headless", "--json", "--sessions", str(tmp_path),
                  "--left-buoy=-0.268,1.5,-0.614", "--hold", "2", "--time-limit", "8")
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["outcome"] == "failed" and result["total_s"] is None
    assert result["left_buoy_s"] is None and "8 s limit" in result["reason"]
    assert TrialResults(tmp_path).records[0].outcome == "failed"


@pytest.mark.process
def test_bad_trial_options_are_refused_with_a_reason():
    p = trial_cli("--headless", "--left-buoy", "1,2")
    assert p.returncode == 2 and "X,Y,Z" in p.stderr
    p = trial_cli("--headless", "--json", "--hold", "20", "--time-limit", "10")
    assert p.returncode == 2 and "time limit" in p.stderr
