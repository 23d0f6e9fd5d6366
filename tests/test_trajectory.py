"""The output stage's limiters (pipeline/trajectory.py): speed and acceleration (and jerk)
never above their limits, whatever the goals do; a still goal reached without overshoot,
every joint arriving together; the play (pipeline/deadband.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.pipeline.deadband import Play
from console.pipeline.trajectory import AccelerationLimiter, JerkLimiter, stopping_speed
from tests.budget import examples

DT = 1 / 120
LIMITERS = {"acceleration": AccelerationLimiter, "jerk": JerkLimiter}


@st.composite
def goal_streams(draw):
    n = draw(st.integers(1, 7))
    vmax = np.array(draw(st.lists(st.floats(0.05, 2.6), min_size=n, max_size=n)))
    amax = np.array(draw(st.lists(st.floats(0.5, 20.0), min_size=n, max_size=n)))
    goals = []
    g = np.zeros(n)
    for _ in range(draw(st.integers(5, 120))):
        if draw(st.integers(0, 4)) == 0:  # now and then the goal jumps far
            g = np.array(draw(st.lists(st.floats(-3.0, 3.0), min_size=n, max_size=n)))
        else:
            g = g + np.array(draw(st.lists(st.floats(-0.02, 0.02), min_size=n, max_size=n)))
        goals.append(g.copy())
    return vmax, amax, goals


@pytest.mark.parametrize("kind", list(LIMITERS))
@settings(max_examples=examples(60), deadline=None)
@given(goal_streams())
def test_speed_and_acceleration_never_exceed_their_limits(kind, stream):
    vmax, amax, goals = stream
    limiter = LIMITERS[kind]()
    limiter.reset(np.zeros(len(vmax)))
    q_prev = np.zeros(len(vmax))
    v_prev = np.zeros(len(vmax))
    for goal in goals:
        q, _ = limiter.step(goal, vmax, amax, amax * 20, DT)
        assert np.all(np.isfinite(q))
        speed = (q - q_prev) / DT
        # ruckig follows its trajectory for the tick: its mean speed over it is what counts.
        assert np.all(np.abs(speed) <= vmax * (1 + 1e-6) + 1e-9), (speed, vmax)
        assert np.all(np.abs(speed - v_prev) <= 2 * amax * DT * (1 + 1e-6) + 1e-9)
        q_prev, v_prev = q, speed


@pytest.mark.parametrize("kind", list(LIMITERS))
def test_a_still_goal_is_reached_without_overshoot_all_joints_together(kind):
    goal = np.array([0.6, -0.2, 0.05, 0.0, 1.1])
    limiter = LIMITERS[kind]()
    limiter.reset(np.zeros(5))
    qs = []
    for _ in range(600):
        q, _ = limiter.step(goal, np.full(5, 0.5), np.full(5, 10.0), np.full(5, 200.0), DT)
        qs.append(q)
    qs = np.array(qs)
    assert np.allclose(qs[-1], goal, atol=1e-9)
    moving = goal != 0
    assert np.all(qs[:, moving] / goal[moving] <= 1 + 1e-9)  # never past the goal
    # Every joint arrives (reaches its goal and stays) at the same tick, within one.
    arrive = [int(np.argmax(np.abs(qs[:, i] - goal[i]) <= 1e-9)) for i in np.flatnonzero(moving)]
    assert max(arrive) - min(arrive) <= 1, arrive


@settings(max_examples=examples(50), deadline=None)
@given(d=st.floats(1e-6, 5.0), a=st.floats(0.1, 50.0))
def test_the_discrete_stopping_speed_brakes_at_exactly_the_acceleration(d, a):
    """S(d) is consistent tick to tick: after one tick at S(d) the speed that still stops
    in time is one tick's braking less, S(d - S(d) dt) = S(d) - a dt."""
    s = float(stopping_speed(np.array([d]), np.array([a]), DT)[0])
    if s > a * DT:
        after = float(stopping_speed(np.array([d - s * DT]), np.array([a]), DT)[0])
        assert after == pytest.approx(s - a * DT, rel=1e-6, abs=1e-9)


def test_play_drags_without_jumping():
    p = Play()
    assert np.array_equal(p.step(np.zeros(3), 0.01), np.zeros(3))
    assert np.array_equal(p.step(np.array([0.005, 0, 0]), 0.01), np.zeros(3))  # in the play
    out = p.step(np.array([0.03, 0, 0]), 0.01)
    assert np.allclose(out, [0.02, 0, 0])  # dragged, exactly the radius behind
    out = p.step(np.array([0.025, 0, 0]), 0.01)
    assert np.allclose(out, [0.02, 0, 0])  # back inside: stays


@settings(max_examples=examples(50), deadline=None)
@given(xs=st.lists(st.tuples(*[st.floats(-1, 1)] * 3), min_size=1, max_size=50),
       r=st.floats(0.0, 0.2))
def test_play_keeps_within_its_radius_and_moves_no_more_than_the_input(xs, r):
    p = Play()
    prev_x = prev_y = None
    for x in map(np.array, xs):
        y = p.step(x, r)
        assert np.linalg.norm(x - y) <= r + 1e-9
        if prev_y is not None:
            assert np.linalg.norm(y - prev_y) <= np.linalg.norm(x - prev_x) + 1e-9
        prev_x, prev_y = x, y
