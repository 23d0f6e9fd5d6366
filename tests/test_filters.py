import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.pipeline.alpha_beta import AlphaBetaFilter
from console.pipeline.deadband import DeadBand
from console.pipeline.gate import FrameGate
from console.pipeline.joint_limits import clamp_to_limits
from console.pipeline.leap import parse_frame
from console.pipeline.mean_filter import MeanFilter
from console.pipeline.median_filter import MedianFilter
from tests.frames import frame


def test_deadband_holds_tremor_and_passes_real_motion_per_component():
    db = DeadBand()
    th = np.array([0.009, 0.009, 0.009, 0.05, 0.05, 0.05])
    x0 = np.zeros(6)
    assert np.array_equal(db.step(x0, th), x0)
    tremor = np.array([0.008, -0.008, 0.005, 0.04, -0.049, 0.0])
    assert np.array_equal(db.step(tremor, th), x0)
    moved = np.array([0.02, 0.001, 0.0, 0.06, 0.0, 0.0])
    assert np.allclose(db.step(moved, th), [0.02, 0, 0, 0.06, 0, 0])
    # The held value is where the next comparison starts from.
    assert np.allclose(db.step(moved + 0.005, th), [0.02, 0, 0, 0.06, 0, 0])


def test_mean_filter_window_and_circular_angles():
    mf = MeanFilter(angular=(1,))
    outs = [mf.step(np.array([float(i), 0.0]), window=4) for i in range(1, 7)]
    assert outs[0][0] == 1.0
    assert outs[3][0] == pytest.approx(2.5)
    assert outs[5][0] == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    mf = MeanFilter(angular=(0,))
    mf.step(np.array([math.pi - 0.1]), 2)
    out = mf.step(np.array([-math.pi + 0.1]), 2)
    assert abs(abs(out[0]) - math.pi) < 1e-9  # not zero


def test_alpha_beta_follows_the_studys_equations():
    ab = AlphaBetaFilter()
    ab.reset(np.array([0.0]))
    alpha, beta, dt = 0.4, 0.005, 0.5
    x_p, v_p = 0.0, 0.0
    for x in [1.0, 1.0, 1.2, 0.9, 1.0]:
        out = ab.step(np.array([x]), alpha, beta, dt)
        x_p = x_p + v_p * dt  # 4.17, 4.18
        e = x - x_p  # 4.19
        x_p = x_p + alpha * e  # 4.20
        v_p = v_p + beta * e / dt  # 4.21
        assert out[0] == pytest.approx(x_p)


def test_alpha_beta_converges_to_a_constant_input_without_a_start_jump():
    ab = AlphaBetaFilter()
    ab.reset(np.array([0.7, -0.2]))
    first = ab.step(np.array([0.7, -0.2]), 0.4, 0.005, 0.5)
    assert np.allclose(first, [0.7, -0.2])
    for _ in range(300):
        out = ab.step(np.array([1.0, 0.5]), 0.4, 0.005, 0.5)
    assert np.allclose(out, [1.0, 0.5], atol=1e-3)


def test_median_removes_a_spike():
    mf = MedianFilter()
    outs = [mf.step(np.array([v]), 5)[0] for v in [1, 1, 1, 9, 1, 1]]
    assert max(outs) == 1


@given(st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_clamp_stays_in_limits(values):
    lo, hi = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 0.5, 3.0])
    q = clamp_to_limits(np.array(values), lo, hi)
    assert np.all(q >= lo) and np.all(q <= hi)


def test_gate_refuses_backwards_time_and_impossible_jumps_without_forgetting():
    gate = FrameGate(max_palm_speed_m_s=5.0)
    a = parse_frame(frame(1.0, (0, 200, 0)))
    assert gate.check(a) is None
    back = parse_frame(frame(0.99, (0, 200, 0)))
    assert gate.check(back).reason == "timestamp_not_increasing"
    same = parse_frame(frame(1.0, (0, 200, 0)))
    assert gate.check(same).reason == "timestamp_not_increasing"
    jump = parse_frame(frame(1.01, (300, 200, 0)))  # 0.3 m in 10 ms = 30 m/s
    assert gate.check(jump).reason == "palm_jump"
    ok = parse_frame(frame(1.02, (10, 200, 0)))  # 1 m/s: a quick but human move
    assert gate.check(ok) is None
    # After a long gap the old position says nothing: a new position is accepted.
    far = parse_frame(frame(3.0, (250, 250, 50)))
    assert gate.check(far) is None
