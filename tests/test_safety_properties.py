"""Safety invariants on random and hostile input streams (hypothesis).

Whatever arrives — good frames, garbage, NaN, the wrong hand, two hands, impossible
jumps, time running backwards, operator commands at any moment, the link dropping,
parameters changing, nobody seeing the arm for a while (the browser console's watch) —
every command stays inside the joint limits, no joint moves faster than its limit, no
command brings any two parts (links, the vehicle) closer than the stop distance or closer
than they already were, nothing moves while paused, locked, waiting, hand-lost, link-lost
or emergency-stopped, nothing moves at all while nobody sees the arm, and an arm seen
again follows only after it was locked.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from console.inputs.replay import load_leap_recording, recording_path
from console.params import PRESETS, OutputLimit, SolveMode
from console.pipeline.controller import Command, Controller
from console.pipeline.states import FOLLOWING, HOLDING, State, Unseen
from console.robots import load_robot
from tests.budget import examples
from tests.frames import frame_dict, hand_json

DT = 1 / 120
MOVING = {State.RUNNING, State.UNREACHABLE, State.HOMING}
ROBOTS = {name: load_robot(name) for name in ("hdt_adroit", "panda")}

finite = st.floats(-1.0, 1.0, allow_nan=False)
unit_ish = st.tuples(finite, finite, finite).filter(lambda v: sum(x * x for x in v) > 0.01)


@st.composite
def good_frame(draw, t_s: float, palm: np.ndarray) -> str:
    kw = {}
    if draw(st.booleans()):
        kw = {"direction": draw(unit_ish), "normal": draw(unit_ish)}
    grab = draw(st.floats(0, 1))
    f = frame_dict(t_s, [hand_json(tuple(palm), grab=grab, **kw)])
    return json.dumps(f)


@st.composite
def hostile_frame(draw, t_s: float, palm: np.ndarray) -> str:
    kind = draw(st.sampled_from(
        ["garbage", "nan", "left", "two", "jump", "backwards", "low_conf", "missing", "huge"]))
    if kind == "garbage":
        return draw(st.text(max_size=40))
    f = frame_dict(t_s, [hand_json(tuple(palm))])
    h = f["hands"][0]
    if kind == "nan":
        h[draw(st.sampled_from(["palmPosition", "direction", "palmNormal"]))][0] = \
            draw(st.sampled_from([float("nan"), float("inf"), -float("inf")]))
    elif kind == "left":
        h["type"] = "left"
    elif kind == "two":
        f["hands"].append(hand_json(kind=draw(st.sampled_from(["left", "right"])), hand_id=2))
    elif kind == "jump":
        h["palmPosition"] = [float(x) for x in palm + draw(
            st.tuples(*[st.floats(-2000, 2000)] * 3))]
    elif kind == "backwards":
        f["timestamp"] = int((t_s - draw(st.floats(0.001, 5.0))) * 1e6)
    elif kind == "low_conf":
        h["confidence"] = draw(st.floats(0, 0.09))
    elif kind == "missing":
        h.pop(draw(st.sampled_from(["palmPosition", "palmNormal", "direction", "type"])))
    elif kind == "huge":
        h["palmPosition"] = [1e300, -1e300, 1e300]
    return json.dumps(f, allow_nan=True)


@st.composite
def scenario(draw):
    n_ticks = draw(st.integers(20, 160))
    palm = np.array([0.0, 200.0, 0.0])
    ticks = []
    unseen: Unseen | None = None
    for k in range(n_ticks):
        t = (k + 1) * DT
        # A wandering hand: mostly small moves, sometimes a fast sweep out of reach.
        palm = palm + np.array(draw(st.tuples(*[st.floats(-6.0, 6.0)] * 3)))
        frames = []
        for _ in range(draw(st.integers(0, 2))):
            if draw(st.integers(0, 9)) < 7:
                frames.append(draw(good_frame(t, palm)))
            else:
                frames.append(draw(hostile_frame(t, palm)))
        cmd = draw(st.one_of(st.none(), st.none(), st.none(), st.none(),
                             st.sampled_from(list(Command))))
        link = draw(st.integers(0, 30)) > 0
        params = None
        if draw(st.integers(0, 40)) == 0:
            base = PRESETS[draw(st.sampled_from(list(PRESETS)))]
            params = base.replace(
                velocity_limit_rad_s=draw(st.floats(0.05, 2.6)),
                alpha=draw(st.floats(0.05, 1.0)),
                median_window=draw(st.integers(1, 9)),
                solve_mode=draw(st.sampled_from([SolveMode.SPEED, SolveMode.DISTANCE])),
                position_only=draw(st.booleans()),
                output_limit=draw(st.sampled_from(list(OutputLimit))),
                acceleration_limit_rad_s2=draw(st.floats(0.5, 30.0)),
                prediction_s=draw(st.floats(0.0, 0.1)),
                ik_budget_s=0.002,
            )
        # Nobody sees the arm for a while now and then (a frozen display, a hidden tab).
        if draw(st.integers(0, 25)) == 0:
            unseen = None if unseen is not None else draw(st.sampled_from(UNSEEN))
        ticks.append((frames, cmd, link, params, unseen))
    # Start early so that the stream exercises running, not only waiting.
    return [([json.dumps(frame_dict(0.0))], Command.START, True, None, None), *ticks]


UNSEEN = [Unseen("display_stopped", "The console's display stopped drawing"),
          Unseen("view_stale", "The tab in control stopped showing the arm")]


def accelerated_too_much(c: Controller, robot, steps: list[np.ndarray], results) -> bool:
    """Over the last three ticks, all following with nothing in between (no transition,
    no collision slow-down, the same parameters): the change of the arm's speed is over
    the acceleration limit in force."""
    p = c.params
    if p.output_limit is OutputLimit.VELOCITY or len(results) < 3:
        return False
    last = results[-3:]
    if any(r.state not in (State.RUNNING, State.UNREACHABLE) or r.transitions
           or r.collision_scale < 1.0 for r in last):
        return False
    amax = np.minimum(p.acceleration_limit_rad_s2, robot.max_acceleration)
    change = np.abs(steps[-1] - steps[-2]) / DT / DT
    return bool(np.any(change > amax * (1 + 1e-6) + 1e-6))


@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("robot_name", list(ROBOTS))
# No shrinking: these streams are long and shrinking them takes minutes; a failure still
# prints the whole falsifying stream.
@settings(max_examples=examples(40), deadline=None,
          phases=[Phase.explicit, Phase.reuse, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenario())
def test_invariants_hold_on_any_stream(robot_name, preset, events):
    robot = ROBOTS[robot_name]
    kin = robot.kinematics
    lower = np.concatenate([kin.lower, robot.hand_lower])
    upper = np.concatenate([kin.upper, robot.hand_upper])
    c = Controller(robot, PRESETS[preset])
    steps: list[np.ndarray] = []
    results = []
    params_changed_at = -10
    prev_q = np.concatenate([c.q_arm, c.q_hand])
    prev_state = c.states.state
    prev_clearance = robot.collision.clearance(prev_q).distance_m
    n_arm = kin.n
    held_unseen = False  # held for nobody seeing it, and not locked since
    for k, (frames, cmd, link, params, unseen) in enumerate(events):
        if params is not None:
            c.set_params(params)
            params_changed_at = k
        if cmd is not None:
            c.command(cmd)
        r = c.tick(k * DT, DT, frames, link, unseen=unseen)
        q = r.q
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(r.velocity))
        assert np.all(q >= lower - 1e-12) and np.all(q <= upper + 1e-12), "outside limits"
        arm_speed = np.minimum(c.params.velocity_limit_rad_s, kin.max_velocity)
        step = np.abs(q - prev_q)
        assert np.all(step[:n_arm] <= arm_speed * DT + 1e-9), "arm joint too fast"
        assert np.all(step[n_arm:] <= robot.hand_max_velocity * DT + 1e-9), "hand too fast"
        # A holding state must not move, unless this tick passed through a moving one
        # (homing that arrived within one step, say).
        passed_moving = prev_state in MOVING or any(t.after in MOVING for t in r.transitions)
        if r.state in HOLDING and not passed_moving:
            assert np.array_equal(q, prev_q), f"moved while {r.state.value}: {r.transitions}"
        if unseen is not None:
            assert np.array_equal(q, prev_q), f"moved while unseen: {r.transitions}"
            assert r.state not in FOLLOWING and r.state is not State.HOMING
        # Held for nobody seeing it: it follows again only once it has been locked (or
        # started anew from waiting, or homed).
        for t in r.transitions:
            if t.after is State.DISPLAY_STOPPED:
                held_unseen = True
            elif t.after in (State.LOCKED, State.WAITING, State.PAUSED, State.ESTOP):
                held_unseen = False
            elif t.after in FOLLOWING and t.before is not State.UNREACHABLE \
                    and t.before is not State.RUNNING:
                assert not held_unseen, f"followed again without the lock: {r.transitions}"
        # Measured by the robot's own checker, not the controller's (1e-5 m: the distance
        # solvers' tolerance).
        clearance = robot.collision.clearance(q).distance_m
        assert clearance >= min(prev_clearance, c.params.collision_stop_distance_m) - 1e-5, \
            "closer than the stop distance"
        steps.append((q - prev_q)[:n_arm])
        results.append(r)
        if k - params_changed_at > 2:
            assert not accelerated_too_much(c, robot, steps, results), "too much acceleration"
        prev_q, prev_state, prev_clearance = q, r.state, clearance


@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("recording", ["grab", "rollAndPitchCropped", "confidence2", "wave"])
def test_real_recordings_keep_the_invariants(recording, preset):
    """The recordings that come with the console, replayed tick by tick on the HDT-style
    arm with each preset: inside the limits, never too fast, never accelerating past the
    limit, nothing moving while holding."""
    robot = ROBOTS["hdt_adroit"]
    kin = robot.kinematics
    frames = load_leap_recording(recording_path(recording))
    c = Controller(robot, PRESETS[preset])
    prev_q = np.concatenate([c.q_arm, c.q_hand])
    steps: list[np.ndarray] = []
    results = []
    i = 0
    t_end = frames[-1].offset_s + 0.5
    for k in range(int(t_end / DT)):
        now = k * DT
        batch = []
        while i < len(frames) and frames[i].offset_s <= now:
            batch.append(frames[i].raw)
            i += 1
        if k == 5:
            c.command(Command.START)
        r = c.tick(now, DT, batch)
        q = r.q
        assert np.all(np.isfinite(q))
        assert np.all(q[:kin.n] >= kin.lower - 1e-12) and np.all(q[:kin.n] <= kin.upper + 1e-12)
        step = q - prev_q
        speed = np.minimum(c.params.velocity_limit_rad_s, kin.max_velocity)
        assert np.all(np.abs(step[:kin.n]) <= speed * DT + 1e-9)
        steps.append(step[:kin.n])
        results.append(r)
        assert not accelerated_too_much(c, robot, steps, results)
        if r.state in HOLDING and (not results[:-1] or results[-2].state in HOLDING) \
                and not r.transitions:
            assert np.array_equal(q, prev_q)
        prev_q = q
    assert any(r.state is State.RUNNING for r in results)
