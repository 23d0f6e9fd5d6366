"""rmw_zenoh's wire format, byte for byte against its design document (rmw_zenoh
docs/design.md) and the type hashes rosidl generates."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.links import rmw_zenoh as rz

# From rmw_zenoh's docs/design.md (its examples use demo_nodes_cpp's chatter).
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
# From rosidl_generator_c's output for sensor_msgs (joint_state__description.c,
# compressed_image__description.c): the 32 bytes of each type's RIHS01 hash.
JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
COMPRESSED_IMAGE_HASH_START = "RIHS01_1564077153157118" "5e2efc8a100baf923961a4d15d556965"


def test_type_hashes_computed_from_the_definitions_are_rosidls():
    assert rz.type_hash("std_msgs/msg/String") == STRING_HASH
    assert rz.type_hash("sensor_msgs/msg/JointState") == JOINT_STATE_HASH
    assert rz.type_hash("sensor_msgs/msg/CompressedImage").startswith(
        COMPRESSED_IMAGE_HASH_START)


def test_the_description_lists_every_referenced_type_once_sorted():
    d = rz.type_description("sensor_msgs/msg/JointState")
    assert [t["type_name"] for t in d["referenced_type_descriptions"]] == [
        "builtin_interfaces/msg/Time", "std_msgs/msg/Header"]
    fields = {f["name"]: f["type"] for f in d["type_description"]["fields"]}
    assert fields["header"] == {"type_id": 1, "capacity": 0, "string_capacity": 0,
                                "nested_type_name": "std_msgs/msg/Header"}
    assert fields["name"]["type_id"] == 17 + 144  # an unbounded sequence of strings
    assert fields["position"]["type_id"] == 11 + 144  # of float64


def test_a_changed_definition_changes_the_hash():
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.msg import get_types_from_msg

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg("string data\nint32 extra", "test_msgs/msg/String"))
    assert rz.type_hash("test_msgs/msg/String", store) != STRING_HASH


def test_topic_keys_as_the_design_document_gives_them():
    assert rz.topic_key(0, "chatter", "std_msgs/msg/String", STRING_HASH) == (
        "0/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)
    assert rz.topic_key(0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH) == (
        "0/robot1/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)
    assert rz.dds_type_name("sensor_msgs/msg/JointState") == (
        "sensor_msgs::msg::dds_::JointState_")


@pytest.mark.parametrize("topic", ["", "/", "a//b", "9lives", "joint states", "a/*", "a/**"])
def test_a_topic_that_is_no_ros_name_is_refused(topic):
    with pytest.raises(ValueError, match="not a ROS 2 topic name"):
        rz.topic_key(0, topic, "std_msgs/msg/String", STRING_HASH)


def test_liveliness_tokens_as_the_design_document_gives_them():
    listener = rz.NodeTokens(2, "aac3178e146ba6f1fc6e6a4085e77f21", "listener")
    assert listener.node_token() == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener")
    assert listener.endpoint_token(10, "MS", "chatter", "std_msgs/msg/String",
                                   STRING_HASH) == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
        "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,10:,:,:,,")
    talker = rz.NodeTokens(2, "8b20917502ee955ac4476e0266340d5c", "talker")
    assert talker.endpoint_token(10, "MP", "/chatter", "std_msgs/msg/String", STRING_HASH,
                                 "::,7:,:,:,,") == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,7:,:,:,,")
    ns = rz.NodeTokens(0, "ab", "arm", namespace="/vehicle/arm")
    assert ns.node_token() == "@ros2_lv/0/ab/0/0/NN/%/%vehicle%arm/arm"


def test_tokens_read_back():
    t = rz.NodeTokens(3, "ab12", "gesture_console")
    key = t.endpoint_token(1, "MP", "joint_commands", "sensor_msgs/msg/JointState",
                           JOINT_STATE_HASH)
    e = rz.parse_token(key, 3)
    assert (e.zid, e.kind, e.node, e.topic, e.type_name) == (
        "ab12", "MP", "gesture_console", "/joint_commands",
        "sensor_msgs::msg::dds_::JointState_")
    assert rz.parse_token(t.node_token(), 3).kind == "NN"
    for bad in ["@ros2_lv/3/ab", "x/3/ab12/0/0/NN/%/%/n", key.replace("/MP/", "/XX/"),
                t.node_token() + "/extra"]:
        with pytest.raises(ValueError):
            rz.parse_token(bad, 3)
    with pytest.raises(ValueError, match="domain 3"):
        rz.parse_token(key, 4)


def test_the_attachment_layout_byte_for_byte():
    gid = bytes(range(16))
    data = rz.Attachment(5, 1_700_000_000_123_456_789, gid).encode()
    assert len(data) == 33
    assert data[:8] == (5).to_bytes(8, "little")
    assert data[8:16] == struct.pack("<q", 1_700_000_000_123_456_789)
    assert data[16] == 16 and data[17:] == gid


@given(st.integers(0, 2**63 - 1), st.integers(0, 2**63 - 1), st.binary(min_size=16,
                                                                        max_size=16))
def test_attachments_round_trip(seq, stamp, gid):
    a = rz.Attachment(seq, stamp, gid)
    assert rz.Attachment.decode(a.encode()) == a


@given(st.binary(max_size=64))
def test_any_bytes_decode_or_are_refused_with_a_reason(data):
    try:
        a = rz.Attachment.decode(data)
    except rz.BadAttachment as exc:
        assert str(exc)
    else:
        assert len(data) == 33 and len(a.gid) == 16


def test_bad_attachments_say_why():
    good = rz.Attachment(1, 2, b"\x01" * 16).encode()
    for data, why in [(None, "no rmw_zenoh attachment"), (good[:20], "20 bytes"),
                      (good + b"\x00", "34 bytes"),
                      (good[:16] + b"\x0f" + good[17:], "GID length 15"),
                      (struct.pack("<qqB", -1, 2, 16) + b"\x01" * 16, "negative")]:
        with pytest.raises(rz.BadAttachment, match=why):
            rz.Attachment.decode(data)


def test_gids_are_stable_per_entity_and_distinct_between_them():
    a = rz.gid_of("@ros2_lv/0/ab/0/1/MP/%/%/n/%t/T_/H/q")
    assert a == rz.gid_of("@ros2_lv/0/ab/0/1/MP/%/%/n/%t/T_/H/q") and len(a) == 16
    assert a != rz.gid_of("@ros2_lv/0/ab/0/2/MS/%/%/n/%t/T_/H/q")
