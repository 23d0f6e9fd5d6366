import time

import numpy as np
import pytest

from console.inputs.demo import ScriptedOperator, phase_at
from console.links.sim import SimulatedArm
from console.params import Params
from console.pipeline.controller import Command, Controller
from console.pipeline.states import State
from console.runner import simulated_arm
from console.runtime.loop import ControlLoop


def make_loop(robot, **kw):
    c = Controller(robot)
    link = simulated_arm(c)
    return ControlLoop(c, ScriptedOperator(), link, **kw), link


def test_the_thread_runs_at_its_rate_and_takes_commands(hdt):
    loop, _ = make_loop(hdt, rate_hz=120.0)
    loop.start()
    try:
        time.sleep(0.5)
        loop.command(Command.START)
        time.sleep(0.3)
        snap = loop.snapshot()
        assert snap.tick.state is State.RUNNING
        loop.set_params(Params(alpha=0.25))
        time.sleep(0.1)
        assert loop.snapshot().params.alpha == 0.25
        loop.command(Command.TOGGLE_PAUSE)
        time.sleep(0.1)
        assert loop.snapshot().tick.state is State.PAUSED
    finally:
        loop.stop()
    s = loop.snapshot().stats
    assert loop.error is None
    # Near 120 Hz; this shared VM's own stalls make the loop skip a few slots.
    assert 60 < s.loop_hz < 130
    assert s.input_hz > 80
    assert s.ticks > 80


def test_snapshots_are_immutable_views(hdt):
    loop, _ = make_loop(hdt, auto_start=True)
    a = loop.step(0.0, 1 / 120)
    b = loop.step(1 / 120, 1 / 120)
    assert a is not b and a.tick.time_s == 0.0 and b.tick.time_s > 0


def test_auto_start_once_a_hand_is_seen(hdt):
    loop, _ = make_loop(hdt, auto_start=True)
    for k in range(5):
        snap = loop.step(k / 120, 1 / 120)
    assert snap.tick.state is State.RUNNING


def test_simulated_arm_tracks_within_its_speed_limits(hdt):
    names = hdt.joint_names
    n = len(names)
    from console.links.base import JointState

    arm = SimulatedArm(names, np.zeros(n), np.full(n, 1.0), response_time_s=0.0)
    arm.send(JointState(0.0, names, np.zeros(n), np.zeros(n)))
    arm.send(JointState(0.1, names, np.full(n, 5.0), np.zeros(n)))
    m = arm.measured()
    assert np.allclose(m.position, 0.1) and np.allclose(m.velocity, 1.0)
    # With a servo lag, a small step is approached, not reached, in one short interval.
    lagging = SimulatedArm(names, np.zeros(n), np.full(n, 10.0), response_time_s=0.1)
    lagging.send(JointState(0.0, names, np.zeros(n), np.zeros(n)))
    lagging.send(JointState(0.01, names, np.full(n, 0.1), np.zeros(n)))
    assert np.allclose(lagging.measured().position, 0.01)
    for k in range(2, 100):
        lagging.send(JointState(0.01 * k, names, np.full(n, 0.1), np.zeros(n)))
    assert np.allclose(lagging.measured().position, 0.1, atol=1e-4)


def test_demo_script_covers_the_trial():
    names = {phase_at(t)[0].name for t in np.arange(0, 60, 0.5)}
    assert {"to left buoy", "touch left buoy", "to right buoy"} <= names
    assert phase_at(10.0)[0].name == "touch left buoy"


@pytest.mark.slow
def test_demo_operator_drives_the_arm_to_both_sides(hdt):
    loop, _ = make_loop(hdt, auto_start=True)
    ys = []
    for k in range(30 * 120):
        snap = loop.step(k / 120, 1 / 120)
        ys.append(snap.tick.ee_pose.translation[1])
    y0 = hdt.initial_pose.translation[1]
    assert max(ys) > y0 + 0.15 and min(ys) < y0 - 0.07
    assert sum(snap.stats.rejections.values()) == 0


@pytest.mark.slow
def test_the_loop_reports_how_far_the_tool_trails_the_hand_and_its_jitter(hdt):
    """The live figures the panel shows: lag while the demo hand moves to the left buoy
    (3 to 7 s), jitter while it holds there with its tremor (7 to 17 s)."""
    loop, _ = make_loop(hdt, auto_start=True)
    dt = 1 / 120
    lags, jitters = [], []
    for k in range(int(16.5 / dt)):
        s = loop.step(k * dt, dt).stats
        if s.lag_ms is not None:
            lags.append(s.lag_ms)
        if s.jitter_mm_s is not None and k * dt > 11.0:
            jitters.append(s.jitter_mm_s)
    loop.stop()
    assert jitters and max(jitters) < 1.0  # the demo's tremor: the tool stands still
    assert lags and 0.0 < np.median(lags) < 150.0


def test_a_synthetic_source_is_the_operating_hand(hdt):
    """The demo hand (like the gamepad's and the gizmo's) follows the operating hand."""
    c = Controller(hdt, Params().replace(operating_hand="left"))
    source = ScriptedOperator()
    loop = ControlLoop(c, source, simulated_arm(c), auto_start=True)
    assert source.hand_type == "left"
    for k in range(60):
        snap = loop.step(k / 120, 1 / 120)
    assert snap.tick.state is State.RUNNING and not c.rejections
    loop.set_params(Params())
    loop.step(0.51, 1 / 120)
    assert source.hand_type == "right"
    loop.stop()


def test_the_report_carries_each_camera_frames_age_when_accepted_and_when_first_carried(hdt):
    """bench camera's stages: a frame counted once however many ticks carry it, its age
    at acceptance from the frame itself, its age in the loop from the loop's clock."""
    from console.camera.frames import CameraFrame

    c = Controller(hdt)
    link = simulated_arm(c)
    link.frame = None
    link.camera_frame = lambda: link.frame  # the simulated arm, given a camera
    link.camera_status = lambda: "a camera"
    loop = ControlLoop(c, ScriptedOperator(), link)
    now = time.time()
    loop.step(0.0, 1 / 120)  # no frame yet
    link.frame = CameraFrame(b"", 320, 240, now - 0.050, 1, now - 0.030)
    for k in range(1, 4):  # one frame, three ticks
        loop.step(k / 120, 1 / 120)
    link.frame = CameraFrame(b"", 320, 240, now - 0.010, 2, now - 0.004)
    loop.step(4 / 120, 1 / 120)
    ages = loop.report().camera_ages_ms
    assert len(ages) == 2
    (accepted_1, loop_1), (accepted_2, loop_2) = ages
    assert abs(accepted_1 - 20.0) < 1e-3 and abs(accepted_2 - 6.0) < 1e-3
    assert 50.0 <= loop_1 < 50.0 + 1000 * (time.time() - now) + 1
    assert 10.0 <= loop_2 < loop_1
    timing = loop.report().as_dict(timing=True)
    assert timing["camera_accepted_ages_ms"] == [accepted_1, accepted_2]
    assert timing["camera_loop_ages_ms"] == [loop_1, loop_2]
