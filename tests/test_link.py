"""The link's parts, in process: ROS 2 CDR, injected faults, the watchdog and tracking
checks, and what the controller and the loop do when the arm goes away or stops
following."""

from __future__ import annotations

import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap_ros2._dynamic import serialize_dynamic

from console.links.base import JointState
from console.links.faults import DelayLine, Stall
from console.links.ros_cdr import BadMessage, decode_joint_state, encode_joint_state
from console.links.sim import ArmModel
from console.params import Params
from console.pipeline.controller import Command
from console.pipeline.link_health import StateWatchdog, TrackingMonitor
from console.pipeline.states import State
from console.ros.types import msgdef
from console.runtime.loop import ControlLoop
from tests.budget import examples
from tests.driver import DT, Driver
from tests.frames import frame

NAMES = ("a", "b", "c")


def test_cdr_is_byte_for_byte_what_ros2_writes():
    js = JointState(0.0, NAMES, np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -3.0]))
    ours = encode_joint_state(js, stamp_wall_s=1765536000.25)
    # mcap-ros2-support's encoder, from the message definition ROS 2 ships.
    encoders = serialize_dynamic("sensor_msgs/msg/JointState",
                                 msgdef("sensor_msgs/msg/JointState"))
    theirs = encoders["sensor_msgs/msg/JointState"]({
        "header": {"stamp": {"sec": 1765536000, "nanosec": 250_000_000}, "frame_id": ""},
        "name": list(NAMES), "position": [0.1, -0.2, 0.3], "velocity": [1.0, 2.0, -3.0],
        "effort": []})
    assert ours == bytes(theirs)
    back = decode_joint_state(ours)
    assert back.names == NAMES and np.array_equal(back.position, js.position)
    assert back.stamp_s == pytest.approx(1765536000.25)


@pytest.mark.parametrize("payload, reason", [
    (b"", "not a CDR"), (b"\x00\x01\x00\x00garbage", "not a CDR"),
])
def test_cdr_garbage_is_refused_with_a_reason(payload, reason):
    with pytest.raises(BadMessage, match=reason):
        decode_joint_state(payload)


def test_cdr_non_finite_and_mismatched_are_refused():
    nan = JointState(0.0, NAMES, np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(BadMessage, match="non-finite"):
        decode_joint_state(encode_joint_state(nan))
    short = JointState(0.0, NAMES, np.zeros(2), np.zeros(3))
    with pytest.raises(BadMessage, match="3 names but 2 positions"):
        decode_joint_state(encode_joint_state(short))


def test_a_state_naming_a_joint_twice_is_refused_and_positions_only_at_a_zero_stamp_taken():
    twice = JointState(0.0, ("a", "b", "a"), np.zeros(3), np.zeros(3))
    with pytest.raises(BadMessage, match="names a twice"):
        decode_joint_state(encode_joint_state(twice))
    bare = decode_joint_state(encode_joint_state(
        JointState(0.0, NAMES, np.array([1.0, 2.0, 3.0]), np.zeros(0)), stamp_wall_s=0.0))
    assert bare.stamp_s == 0.0 and np.array_equal(bare.velocity, np.zeros(3))


def test_delay_line_delays_in_order_and_loses_the_fraction_asked():
    line: DelayLine[int] = DelayLine(0.05, 0.03, 0.0, random.Random(1))
    for k in range(100):
        line.push(k, k * 0.001)
    assert line.due(0.049) == []
    out = line.due(1.0)
    assert out == list(range(100))  # jitter delays, never reorders
    lossy: DelayLine[int] = DelayLine(loss=0.1, rng=random.Random(2))
    kept = sum(lossy.push(k, 0.0) for k in range(20_000))
    assert lossy.dropped + kept == 20_000
    assert abs(lossy.dropped / 20_000 - 0.1) < 0.01
    assert lossy.clear() == kept and len(lossy) == 0
    with pytest.raises(ValueError):
        DelayLine(loss=1.0)
    assert Stall(2.0, 1.0).active(2.5) and not Stall(2.0, 1.0).active(3.0)


def test_arm_model_matches_joints_by_name():
    arm = ArmModel(NAMES, np.zeros(3), np.full(3, 10.0), response_time_s=0.0)
    arm.command(JointState(0.0, ("c", "a", "b"), np.array([3.0, 1.0, 2.0]), np.zeros(3)))
    arm.advance(0.0)
    arm.advance(1.0)
    assert np.allclose(arm.state().position, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="lacks"):
        arm.command(JointState(0.0, ("a", "b"), np.zeros(2), np.zeros(2)))


def test_watchdog_counts_states_not_stamps():
    w = StateWatchdog()
    w.observe(0, 0.0)
    assert not w.fresh(0.0, 0.5) and w.age_s(0.0) is None  # nothing yet: not fresh
    w.observe(1, 0.1)
    assert w.fresh(0.6, 0.5) and not w.fresh(0.61, 0.5)
    w.observe(1, 0.5)  # the same state again is not a heartbeat
    assert w.age_s(0.7) == pytest.approx(0.6)
    w.observe(2, 0.7)
    assert w.fresh(0.8, 0.5)


def test_tracking_fault_needs_the_error_to_last():
    m = TrackingMonitor(NAMES)
    q = np.zeros(3)
    off = np.array([0.0, 0.4, 0.0])
    assert m.update(0.0, q, off, 0.3, 0.5) is None
    assert m.update(0.4, q, off, 0.3, 0.5) is None
    assert m.update(0.45, q, q, 0.3, 0.5) is None  # back within: the clock restarts
    assert m.update(0.5, q, off, 0.3, 0.5) is None
    fault = m.update(1.01, q, off, 0.3, 0.5)
    assert fault is not None and fault.joint == "b" and fault.error_rad == pytest.approx(0.4)
    assert "b is 0.40 rad off" in fault.describe()



def test_far_off_states_between_near_ones_are_a_fault_a_stray_one_is_not():
    m = TrackingMonitor(NAMES)
    q = np.zeros(3)
    far = np.array([0.0, 0.0, 2.8])
    # One stray state far off, then a quiet spell as long as fault_s: forgiven.
    assert m.update(0.0, q, far, 0.3, 0.5, far_rad=0.8) is None
    for t in np.arange(0.01, 0.52, 0.01):
        assert m.update(t, q, q, 0.3, 0.5, far_rad=0.8) is None
    assert m.update(0.6, q, far, 0.3, 0.5, far_rad=0.8) is None  # a new clock from here
    # Far-off states every 0.1 s, near ones between (each would restart the old clock).
    fault = None
    for k in range(1, 80):
        t = 0.6 + 0.02 * k
        fault = m.update(t, q, far if k % 5 == 0 else q, 0.3, 0.5, far_rad=0.8)
        if fault is not None:
            break
    assert fault is not None and t == pytest.approx(1.1)
    assert fault.joint == "c" and fault.error_rad == pytest.approx(2.8) and fault.interleaved
    assert "a second source of joint states" in fault.describe()
    assert m.update(t + 0.01, q, far, 0.3, 0.5, far_rad=0.8) is None  # reported once


@st.composite
def far_and_near(draw):
    """Tick gaps (s), and which ticks bring a state far off (the rest are near)."""
    n = draw(st.integers(2, 150))
    gaps = draw(st.lists(st.floats(0.001, 0.2), min_size=n, max_size=n))
    far = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    return gaps, far


@settings(max_examples=examples(200), deadline=None)
@given(far_and_near(), st.floats(0.05, 1.0))
def test_the_far_off_clock_fires_when_and_only_when_far_states_keep_coming(stream, fault_s):
    """Fired: far-off states spanning fault_s with no gap over fault_s between them,
    whatever came between; or (the ordinary clock) only far-off ones for fault_s."""
    gaps, far = stream
    m = TrackingMonitor(NAMES)
    q = np.zeros(3)
    t = 0.0
    first = last = None  # the run of far-off states the monitor should be timing
    past_since = None  # since when every state was past the tolerance
    for gap, is_far in zip(gaps, far, strict=True):
        t += gap
        if last is not None and t - last > fault_s:
            first = last = None
        fault = m.update(t, q, np.array([0.0, 2.0 if is_far else 0.1, 0.0]), 0.3, fault_s,
                         far_rad=0.8)
        if is_far:
            first = t if first is None else first
            last = t
            past_since = t if past_since is None else past_since
        else:
            past_since = None
        due = is_far and (t - first >= fault_s or t - past_since >= fault_s)
        assert (fault is not None) == due, (t, first, last, past_since)
        if due:
            assert fault.error_rad == pytest.approx(2.0) and fault.for_s >= fault_s
            first = last = past_since = None


@settings(max_examples=examples(30), deadline=None)
@given(st.lists(st.integers(1, 60), min_size=1, max_size=30), st.floats(0.9, 3.0))
def test_a_second_source_of_states_makes_the_console_hold_not_follow(hdt, gaps, offset_rad):
    """Forged states (offset_rad off on joint 1, past the pose mismatch) come between the
    arm's own, `gap` ticks apart (the gaps cycled, each cut to fault_s): from fault_s after
    the first to a gap later the console is in pose mismatch, sending nothing, and no
    command ever jumps towards them."""
    d = _following(hdt)
    fault_s = d.c.params.tracking_fault_s
    max_gap = int(fault_s / DT)
    prev = d.results[-1]
    forged = far_from(prev.q, hdt, by_rad=offset_rad)
    assert abs(forged[0] - prev.q[0]) > d.c.params.pose_mismatch_rad
    forged_at = {1}
    k = 1
    while k < 3 * max_gap:
        k += min(gaps[len(forged_at) % len(gaps)], max_gap)
        forged_at.add(k)
    for tick in range(1, k + 1):
        measured = forged if tick in forged_at else prev.q.copy()
        r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=measured)
        assert np.all(np.abs(r.q[:7] - prev.q[:7]) <= 0.5 * DT + 1e-9)  # never a jump
        if r.state is State.POSE_MISMATCH:
            assert r.withhold and "rad off" in r.message
            between = set(range(1, tick)) - forged_at
            assert not between or "second source" in r.message
            assert fault_s - 1e-9 <= (tick - 1) * DT <= fault_s + max_gap * DT + 1e-9
            return
        prev = r
    raise AssertionError("forged states kept coming for 3 x fault_s: never held")


def _following(hdt) -> Driver:
    d = Driver(hdt).started()
    d.run(2.0, lambda t: (25.0 * min(t, 1.0), 200, 0))
    assert d.results[-1].state is State.RUNNING
    return d


def test_link_back_restarts_from_the_measured_pose_and_locks(hdt):
    d = _following(hdt)
    moved = d.results[-1].q.copy()
    assert not np.allclose(moved[:7], hdt.initial_joints, atol=0.05)
    for _ in range(10):
        r = d.tick([frame(d.t + DT, (25, 200, 0))], link=False)
        assert r.state is State.LINK_LOST and np.array_equal(r.q, moved)
    # The arm comes back somewhere else (a restarted driver at its initial pose).
    elsewhere = np.concatenate([hdt.initial_joints, hdt.hand_initial])
    r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=elsewhere)
    assert r.state is State.LOCKED
    assert np.allclose(r.q, elsewhere)  # nothing jumps back to where it was
    assert np.allclose(r.last_valid_ee_m, hdt.initial_pose.translation, atol=1e-6)
    # Still locked with the hand 0.125 m away; unlocked once it comes to the sphere.
    for _ in range(20):
        r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=elsewhere)
        assert r.state is State.LOCKED and np.allclose(r.q, elsewhere)
    for _ in range(40):
        r = d.tick([frame(d.t + DT, (0, 200, 0))], measured=r.q)
    assert r.state is State.RUNNING


def test_an_arm_back_during_an_emergency_stop_is_held_where_it_is(hdt):
    d = _following(hdt)
    d.press(Command.ESTOP)
    held = d.results[-1].q.copy()
    for _ in range(10):
        r = d.tick(link=False)
        assert r.state is State.ESTOP and np.array_equal(r.q, held)
    elsewhere = np.concatenate([hdt.initial_joints, hdt.hand_initial])
    r = d.tick(measured=elsewhere)
    assert r.state is State.ESTOP and np.allclose(r.q, elsewhere)  # not back to `held`


def test_tracking_fault_holds_where_the_arm_is_until_acknowledged(hdt):
    d = _following(hdt)
    stuck = d.results[-1].q.copy()
    # The arm stops following (jammed): the command moves on, the measurement does not.
    palm = 25.0
    r = d.results[-1]
    for _ in range(int(3.0 / DT)):
        palm -= 0.05
        r = d.tick([frame(d.t + DT, (palm, 200, 0))], measured=stuck)
        if r.state is State.TRACKING_FAULT:
            break
    assert r.state is State.TRACKING_FAULT, r.message
    assert "not following" in r.message and "rad off" in r.message
    assert np.allclose(r.q, stuck)  # holding where the arm is, not pushing on
    for _ in range(20):
        r = d.tick([frame(d.t + DT, (palm, 200, 0))], measured=stuck)
        assert r.state is State.TRACKING_FAULT and np.allclose(r.q, stuck)
    assert d.press(Command.HOME).state is State.TRACKING_FAULT  # no driving a jammed arm
    d.c.command(Command.TOGGLE_PAUSE)
    assert d.tick([frame(d.t + DT, (palm, 200, 0))], measured=stuck).state is State.LOCKED


def far_from(q: np.ndarray, hdt, by_rad: float = 2.0) -> np.ndarray:
    """q with joint 1 moved by_rad (towards whichever limit has room)."""
    out = q.copy()
    k = hdt.kinematics
    out[0] = max(k.lower[0], q[0] - by_rad) if q[0] - k.lower[0] > k.upper[0] - q[0] \
        else min(k.upper[0], q[0] + by_rad)
    return out


def test_an_arm_back_far_from_its_command_is_refused_until_the_operator_accepts(hdt):
    """GELLO and LeRobot refuse to start when leader and follower disagree; here an arm
    that comes back far from where it was (another arm, a forged state) is not adopted."""
    d = _following(hdt)
    held = d.results[-1].q.copy()
    for _ in range(10):
        d.tick(link=False)
    far = far_from(held, hdt)
    r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=far)
    assert r.state is State.POSE_MISMATCH and r.withhold
    assert "joint1 2.00 rad away" in r.message and "press space" in r.message
    assert np.array_equal(r.q, held)  # neither adopted nor pushed back
    for _ in range(20):
        r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=far)
        assert r.state is State.POSE_MISMATCH and r.withhold and np.array_equal(r.q, held)
    assert d.press(Command.HOME).state is State.POSE_MISMATCH
    assert d.press(Command.START).state is State.POSE_MISMATCH
    d.c.command(Command.TOGGLE_PAUSE)  # checked: go on from where the arm is
    r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=far)
    assert r.state is State.LOCKED and not r.withhold and np.allclose(r.q[:7], far[:7])


def test_a_small_difference_on_return_is_taken_as_before(hdt):
    d = _following(hdt)
    held = d.results[-1].q.copy()
    d.tick(link=False)
    for _ in range(70):
        d.tick(link=False)
    near = far_from(held, hdt, 0.5)
    r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=near)
    assert r.state is State.LOCKED and np.allclose(r.q[:7], near[:7]) and not r.withhold


def test_a_forged_state_far_from_the_command_never_becomes_the_command(hdt):
    """States from someone else on the link: a tracking error far past what an arm stopped
    short shows is a mismatch, not a fault whose pose is then adopted."""
    d = _following(hdt)
    held = d.results[-1].q.copy()
    forged = far_from(held, hdt, 2.8)
    r = d.results[-1]
    for _ in range(int(1.0 / DT)):
        r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=forged)
        if r.state is State.POSE_MISMATCH:
            break
    assert r.state is State.POSE_MISMATCH and r.withhold
    assert np.max(np.abs(r.q[:7] - held[:7])) < 0.5 * 1.0 + 1e-9  # only its own motion


def test_a_far_arm_back_during_an_emergency_stop_stays_stopped_and_is_not_sent(hdt):
    d = _following(hdt)
    d.press(Command.ESTOP)
    held = d.results[-1].q.copy()
    for _ in range(10):
        d.tick(link=False)
    far = far_from(held, hdt)
    r = d.tick(measured=far)
    assert r.state is State.ESTOP and r.withhold and np.array_equal(r.q, held)
    assert "reset to go on" in r.message
    d.c.command(Command.RESET)
    r = d.tick(measured=far)
    assert r.state is State.WAITING and not r.withhold and np.allclose(r.q[:7], far[:7])


def test_fingers_short_of_their_command_are_no_fault(hdt):
    """Fingers closing on a buoy stop short by design; only arm joints are checked."""
    d = _following(hdt)
    p = Params(tracking_fault_s=0.1)
    d.c.set_params(p)
    for _ in range(60):
        q = d.results[-1].q.copy()
        q[7:] += 1.0  # every finger far from its command
        r = d.tick([frame(d.t + DT, (25, 200, 0))], measured=q)
        assert r.state is State.RUNNING


class QuietLink:
    """A link whose arm can fall silent: it counts what is sent while silent."""

    def __init__(self, names, q0):
        self.names = names
        self.q = np.array(q0, dtype=float)
        self.state_count = 0
        self.silent = False
        self.connected = True
        self.sent: list[tuple[bool, JointState]] = []

    def send(self, command: JointState) -> None:
        self.sent.append((self.silent, command))
        self.q = command.position.copy()

    def measured(self) -> JointState | None:
        if not self.silent:
            self.state_count += 1
        return JointState(0.0, self.names, self.q.copy(), np.zeros(len(self.q)))

    def describe(self) -> str:
        return "silent" if self.silent else "talking"

    def close(self) -> None:
        pass


@settings(max_examples=examples(25), deadline=None)
@given(silent_ticks=st.integers(1, 200), at=st.integers(30, 300))
def test_loop_sends_nothing_while_lost_and_detects_within_the_timeout(hdt, silent_ticks, at):
    from console.pipeline.controller import Controller

    c = Controller(hdt)
    link = QuietLink(hdt.joint_names, np.concatenate([c.q_arm, c.q_hand]))
    loop = ControlLoop(c, None, link)
    timeout = c.params.link_timeout_s
    lost_at = None
    for k in range(at + silent_ticks + 5):
        link.silent = at <= k < at + silent_ticks
        snap = loop.step(k * DT, DT)
        if snap.tick.state is State.LINK_LOST and lost_at is None and k >= at:
            lost_at = k
    if silent_ticks * DT > timeout + DT:
        assert lost_at is not None
        # The last state came at tick at-1: lost within the timeout (one tick's grain).
        assert (lost_at - (at - 1)) * DT <= timeout + DT + 1e-9
        assert loop.commands_withheld > 0
    elif silent_ticks * DT < timeout - 1e-9:
        assert lost_at is None
    # (Silent for the timeout to within a tick: either, by the clock's rounding.)
    withheld_sent = [cmd for silent, cmd in link.sent if silent]
    # Commands sent while silent (before the timeout) hold the pose: none moves the arm.
    held = link.sent[at - 1][1].position if at - 1 < len(link.sent) else None
    for cmd in withheld_sent:
        assert held is not None and np.array_equal(cmd.position, held)


@st.composite
def link_stream(draw):
    """Ticks of (palm x offset mm, link fresh, how the measurement relates to the command:
    'same', 'lag' (a little behind) or 'elsewhere' (a restarted or pushed arm))."""
    n = draw(st.integers(30, 200))
    ticks = []
    x = 0.0
    for _ in range(n):
        x = min(40.0, max(-40.0, x + draw(st.floats(-2.0, 2.0))))
        fresh = draw(st.integers(0, 12)) > 0
        how = draw(st.sampled_from(["same", "same", "lag", "lag", "elsewhere"]))
        ticks.append((x, fresh, how, draw(st.integers(0, 2**31 - 1))))
    return ticks


@settings(max_examples=examples(40), deadline=None)
@given(link_stream())
def test_commands_jump_only_to_the_measured_pose_and_hold_while_lost(hdt, ticks):
    from console.pipeline.joint_limits import clamp_to_limits

    kin = hdt.kinematics
    lower = np.concatenate([kin.lower, hdt.hand_lower])
    upper = np.concatenate([kin.upper, hdt.hand_upper])
    d = Driver(hdt, Params(tracking_fault_s=0.05, ik_budget_s=0.002)).started()
    prev = d.results[-1]
    prev_fresh = True
    for x, fresh, how, seed in ticks:
        q_cmd = prev.q
        rng = np.random.default_rng(seed)
        if how == "same":
            measured = q_cmd.copy()
        elif how == "lag":
            measured = q_cmd + rng.uniform(-0.05, 0.05, len(q_cmd))
        else:
            measured = rng.uniform(lower, upper)
        if rng.integers(0, 4) == 0:
            d.c.command(Command.TOGGLE_PAUSE)  # the operator acknowledging, now and then
        r = d.tick([frame(d.t + DT, (x, 200, 0))], link=fresh, measured=measured)
        assert np.all(r.q >= lower - 1e-12) and np.all(r.q <= upper + 1e-12)
        causes = {t.cause for t in r.transitions}
        step = np.abs(r.q[:7] - prev.q[:7])
        if np.any(step > 0.5 * DT + 1e-9):
            # The only way past the velocity limit: starting again from where the arm is.
            # (Locked there, the hand may already be on the sphere: then one ordinary step
            # on from it, within the velocity limit.) Further than pose_mismatch_rad only
            # once the operator has accepted that pose.
            came_back = fresh and not prev_fresh
            accepted = bool(causes & {"pose_accepted", "reset"})
            assert came_back or accepted or "tracking_fault" in causes, (causes, step.max())
            if not accepted:
                assert step.max() <= d.c.params.pose_mismatch_rad + 0.5 * DT + 1e-9
            restart = np.concatenate([
                clamp_to_limits(measured[:7], kin.lower, kin.upper),
                clamp_to_limits(measured[7:], hdt.hand_lower, hdt.hand_upper)])
            assert np.all(np.abs(r.q[:7] - restart[:7]) <= 0.5 * DT + 1e-9)
            assert np.all(np.abs(r.q[7:] - restart[7:]) <= hdt.hand_max_velocity * DT + 1e-9)
        if r.state in (State.LINK_LOST, State.TRACKING_FAULT, State.POSE_MISMATCH) and \
                prev.state is r.state and not causes:
            assert np.array_equal(r.q, prev.q), f"moved while {r.state.value}"
        # A far-off pose waiting to be accepted: nothing is sent.
        assert r.withhold or r.state is not State.POSE_MISMATCH
        assert not r.withhold or r.state in (State.POSE_MISMATCH, State.ESTOP,
                                             State.LINK_LOST), r.state
        prev, prev_fresh = r, fresh


@pytest.mark.socket
def test_zenoh_link_takes_a_drivers_own_joint_order_and_refuses_garbage():
    """A ROS 2 driver behind the bridge may list joints in its own order, with more of them,
    and the wire may carry anything: over a real Zenoh session on loopback."""
    import time

    from console.links.zenoh_link import ZenohLink, ZenohOptions, open_session
    from console.web.ports import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    link = ZenohLink(NAMES, ZenohOptions(listen=(endpoint,)))
    driver = open_session(ZenohOptions(connect=(endpoint,)))
    try:
        commands: list[bytes] = []
        driver.declare_subscriber("joint_commands",
                                  lambda s: commands.append(s.payload.to_bytes()))
        states = driver.declare_publisher("joint_states")
        deadline = time.monotonic() + 10
        while not link.connected and time.monotonic() < deadline:
            time.sleep(0.05)
        assert link.connected  # the driver listens to the commands
        link.send(JointState(0.0, NAMES, np.array([1.0, 2.0, 3.0]), np.zeros(3)))
        states.put(b"\x00\x01\x00\x00not a joint state")
        states.put(encode_joint_state(JointState(
            0.0, ("c", "extra", "a", "b"), np.array([3.0, 9.0, 1.0, 2.0]), np.zeros(4))))
        states.put(encode_joint_state(JointState(0.0, ("a", "b"), np.zeros(2), np.zeros(2))))
        while (link.state_count < 1 or sum(link.rejected.values()) < 2
               or not commands) and time.monotonic() < deadline:
            time.sleep(0.02)
        m = link.measured()
        assert m is not None and m.names == NAMES
        assert np.array_equal(m.position, [1.0, 2.0, 3.0]) and link.state_count == 1
        assert any("not a CDR" in r for r in link.rejected)
        assert any("lacks c" in r for r in link.rejected)
        assert decode_joint_state(commands[0]).names == NAMES
        assert "1 states" in link.describe()
        assert "2 refused (last: joint_states lacks c)" in link.describe()
    finally:
        driver.close()
        link.close()
    assert not link.connected


@pytest.mark.socket
def test_zenoh_link_commands_a_forward_position_controller_and_a_gripper_of_its_own():
    """The arm's joints as a bare array in the controller's order, the hand's on the
    gripper's topic; states from a driver that publishes every joint in its own order, and
    one that leaves the hand out (it holds where it started)."""
    import time

    from console.links.zenoh_link import ZenohLink, ZenohOptions, open_session
    from console.ros.commands import CommandChoice, Ros2Choices, command_plan
    from console.web.ports import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    names = ("a", "b", "hand")
    plan = command_plan(Ros2Choices(
        arm=CommandChoice("forward_position", joints=("b", "a")),
        gripper=CommandChoice("float32_array", "gripper/commands")), ("a", "b"), ("hand",))
    link = ZenohLink(names, ZenohOptions(listen=(endpoint,)), plan)
    driver = open_session(ZenohOptions(connect=(endpoint,)))
    arm_got: list[bytes] = []
    hand_got: list[bytes] = []
    try:
        driver.declare_subscriber("forward_position_controller/commands",
                                  lambda s: arm_got.append(s.payload.to_bytes()))
        driver.declare_subscriber("gripper/commands",
                                  lambda s: hand_got.append(s.payload.to_bytes()))
        states = driver.declare_publisher("joint_states")
        deadline = time.monotonic() + 10
        while not link.connected and time.monotonic() < deadline:
            time.sleep(0.05)
        while (not arm_got or not hand_got) and time.monotonic() < deadline:
            link.send(JointState(0.0, names, np.array([1.0, 2.0, 0.5]), np.zeros(3)))
            time.sleep(0.05)
        arm = plan.arm.interface.decode(arm_got[-1]).points[0].position
        assert list(arm) == [2.0, 1.0]  # b, a: the controller's order
        assert plan.gripper is not None
        assert list(plan.gripper.interface.decode(hand_got[-1]).points[0].position) == [0.5]
        states.put(encode_joint_state(JointState(
            0.0, ("hand", "extra", "b", "a"), np.array([0.4, 9.0, 2.0, 1.0]), np.zeros(0))))
        while link.state_count < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        m = link.measured()
        assert m is not None and np.array_equal(m.position, [1.0, 2.0, 0.4])
        states.put(encode_joint_state(JointState(0.0, ("b", "a"), np.array([3.0, 4.0]),
                                                 np.zeros(2))))
        # The gripper is commanded: a state without it is refused, never filled in.
        while not link.rejected and time.monotonic() < deadline:
            time.sleep(0.02)
        assert link.state_count == 1 and dict(link.rejected) == {"joint_states lacks hand": 1}
    finally:
        driver.close()
        link.close()
    held = ZenohLink(names, ZenohOptions(listen=(f"tcp/127.0.0.1:{free_port()}",)),
                     command_plan(Ros2Choices(arm=CommandChoice("forward_position")),
                                  ("a", "b"), ("hand",)), hold={"hand": 0.25})
    try:
        held._on_state(encode_joint_state(JointState(0.0, ("b", "a"), np.array([3.0, 4.0]),
                                                     np.zeros(2))))
        m = held.measured()
        assert m is not None and np.array_equal(m.position, [4.0, 3.0, 0.25])
    finally:
        held.close()
