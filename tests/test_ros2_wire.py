"""The console's link speaking rmw_zenoh over real Zenoh sessions on loopback: states of
either CDR endianness taken, everything else on the topic refused with its reason."""

from __future__ import annotations

import time

import numpy as np
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from console.links import rmw_zenoh as rz
from console.links.base import JointState
from console.links.ros2_wire import MAX_GRAPH_ENTITIES
from console.links.zenoh_link import ZenohLink, ZenohOptions, open_session
from console.web.ports import free_port

# Real Zenoh sessions on loopback.
pytestmark = pytest.mark.socket

NAMES = ("a", "b", "c")
DOMAIN = 7
JS = "sensor_msgs/msg/JointState"
STATE_KEY = rz.topic_key(DOMAIN, "joint_states", JS, rz.type_hash(JS))


def wait(cond, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.02)
    return cond()


def cdr(position, little_endian=True) -> bytes:
    store = get_typestore(Stores.ROS2_HUMBLE)
    msg = store.types[JS](
        header=store.types["std_msgs/msg/Header"](
            stamp=store.types["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id=""),
        name=list(NAMES), position=np.asarray(position, float), velocity=np.zeros(3),
        effort=np.zeros(0))
    return bytes(store.serialize_cdr(msg, JS, little_endian=little_endian))


@pytest.fixture
def link_and_driver():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    link = ZenohLink(NAMES, ZenohOptions(listen=(endpoint,), ros2="rmw_zenoh",
                                         ros_domain=DOMAIN))
    driver = open_session(ZenohOptions(connect=(endpoint,)))
    yield link, driver
    driver.close()
    link.close()


def attachment(seq: int, gid: bytes = b"\x07" * 16) -> bytes:
    return rz.Attachment(seq, time.time_ns(), gid).encode()


def test_states_of_either_endianness_are_taken_and_commands_carry_attachments(
        link_and_driver):
    link, driver = link_and_driver
    commands: list[zenoh.Sample] = []
    driver.declare_subscriber(f"{DOMAIN}/joint_commands/**", commands.append)
    assert wait(lambda: link.connected)
    for _ in range(3):
        link.send(JointState(0.0, NAMES, np.array([1.0, 2.0, 3.0]), np.zeros(3)))
    driver.put(STATE_KEY, cdr([0.1, 0.2, 0.3], little_endian=False), attachment=attachment(1))
    assert wait(lambda: link.state_count == 1)
    assert np.allclose(link.measured().position, [0.1, 0.2, 0.3])
    driver.put(STATE_KEY, cdr([0.4, 0.5, 0.6]), attachment=attachment(2))
    assert wait(lambda: link.state_count == 2 and len(commands) == 3)
    assert np.allclose(link.measured().position, [0.4, 0.5, 0.6])
    assert {str(s.key_expr) for s in commands} == {
        rz.topic_key(DOMAIN, "joint_commands", JS, rz.type_hash(JS))}
    atts = [rz.Attachment.decode(s.attachment.to_bytes()) for s in commands]
    assert [a.sequence for a in atts] == [1, 2, 3]
    assert len({a.gid for a in atts}) == 1
    assert all(abs(a.source_time_ns - time.time_ns()) < 10e9 for a in atts)
    assert not link.rejected


def test_everything_else_on_the_topic_is_refused_and_never_moves_the_arm(link_and_driver):
    link, driver = link_and_driver
    driver.put(STATE_KEY, cdr([0.1, 0.2, 0.3]), attachment=attachment(10))
    assert wait(lambda: link.state_count == 1)
    other_hash = "RIHS01_" + "0" * 64
    string_key = rz.topic_key(DOMAIN, "joint_states", "std_msgs/msg/String",
                              rz.type_hash("std_msgs/msg/String"))
    bad = [
        (STATE_KEY, None, "no rmw_zenoh attachment"),
        (STATE_KEY, attachment(11)[:20], "attachment of 20 bytes"),
        (STATE_KEY, attachment(11)[:16] + b"\x08" + b"\x00" * 16, "GID length 8"),
        (STATE_KEY, attachment(10), "older than the publisher's last"),  # a replay
        (STATE_KEY, attachment(3), "older than the publisher's last"),
        (rz.topic_key(DOMAIN, "joint_states", JS, other_hash), attachment(12),
         "JointState of another definition"),
        (string_key, attachment(13), "a std_msgs::msg::dds_::String_ on /joint_states"),
        (f"{DOMAIN}/joint_states/x/y/z", attachment(14), "not in rmw_zenoh's layout"),
    ]
    for key, att, _ in bad:
        driver.put(key, cdr([9.0, 9.0, 9.0]), attachment=att)
    # Another domain is another network: never even delivered.
    driver.put(rz.topic_key(DOMAIN + 1, "joint_states", JS, rz.type_hash(JS)),
               cdr([9.0, 9.0, 9.0]), attachment=attachment(15))
    assert wait(lambda: sum(link.rejected.values()) >= len(bad))
    time.sleep(0.3)
    assert sum(link.rejected.values()) == len(bad)
    for _, _, why in bad:
        assert any(why in reason for reason in link.rejected), (why, link.rejected)
    assert link.state_count == 1
    assert np.allclose(link.measured().position, [0.1, 0.2, 0.3])
    # A good one after all that is still taken.
    driver.put(STATE_KEY, cdr([0.7, 0.8, 0.9]), attachment=attachment(16))
    assert wait(lambda: link.state_count == 2)


def test_the_ros_graph_is_read_and_a_liveliness_flood_is_counted_not_kept(link_and_driver):
    link, driver = link_and_driver
    zid = str(driver.info.zid())
    node = rz.NodeTokens(DOMAIN, zid, "arm_driver")
    hash_ = rz.type_hash(JS)
    liveliness = driver.liveliness()
    tokens = [liveliness.declare_token(node.node_token()),
              liveliness.declare_token(node.endpoint_token(1, "MP", "joint_states", JS, hash_)),
              liveliness.declare_token(node.endpoint_token(2, "MS", "joint_commands", JS,
                                                           hash_))]
    assert wait(lambda: "/joint_states from arm_driver; /joint_commands to arm_driver"
                in link.describe())
    time.sleep(0.3)
    before = len(link._wire._graph)  # our node's tokens and the driver's
    tokens.append(liveliness.declare_token(f"{rz.ADMIN_SPACE}/{DOMAIN}/junk"))
    flood = [liveliness.declare_token(
        rz.NodeTokens(DOMAIN, zid, f"n{i}").node_token()) for i in range(MAX_GRAPH_ENTITIES)]
    refused = link._wire.graph_refused
    assert wait(lambda: refused["liveliness flood"] > 0, 20)
    assert refused["malformed liveliness token"] == 1
    assert "liveliness tokens refused" in link.describe()
    assert len(link._wire._graph) == MAX_GRAPH_ENTITIES
    for t in flood:
        t.undeclare()
    # The flood gone, the graph is what is really there again.
    assert wait(lambda: len(link._wire._graph) == before, 20)
    # Dropping the driver's tokens takes it out of the graph.
    for t in tokens:
        t.undeclare()
    assert wait(lambda: "/joint_states from no publisher" in link.describe())
