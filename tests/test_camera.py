"""The vehicle's camera: frames checked whole before anyone sees them, ROS 2
CompressedImage on the wire, rendered from the physics as the arm moves."""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from console.camera import frames as cam
from console.links.base import JointState
from console.links.mujoco_arm import MujocoCamera, arm_in_scene
from console.robots.config import load_robot


def jpeg(width=64, height=48, seed=0) -> bytes:
    rgb = np.random.default_rng(seed).integers(0, 255, (height, width, 3), dtype=np.uint8)
    return cam.encode_jpeg(rgb)


def test_a_whole_jpeg_passes_with_its_size():
    assert cam.check_jpeg(jpeg(64, 48)) == (64, 48)


@pytest.mark.parametrize("data, why", [
    (jpeg()[:-200], "not a whole JPEG"),  # truncated
    (b"\x89PNG\r\n\x1a\n" + b"\x00" * 100, "not a whole JPEG"),
    (b"", "not a whole JPEG"),
    (jpeg()[:300] + b"\x00" * 400 + b"\xff\xd9", "does not decode"),  # a corrupt middle
    (b"\xff\xd8" + b"\x00" * (cam.MAX_JPEG_BYTES + 1) + b"\xff\xd9", r"bytes \(at most"),
])
def test_broken_images_are_refused_with_the_reason(data, why):
    with pytest.raises(cam.BadImage, match=why):
        cam.check_jpeg(data)


def test_huge_dimensions_are_refused_before_decoding():
    out = io.BytesIO()
    Image.new("RGB", (cam.MAX_SIDE + 8, 8)).save(out, format="JPEG")
    with pytest.raises(cam.BadImage, match="at most 1920 a side"):
        cam.check_jpeg(out.getvalue())


def test_compressed_image_round_trip_and_format_checks():
    data = jpeg()
    payload = cam.compressed_image_cdr(data, 1700000000.25)
    stamp, back = cam.decode_compressed_image(payload)
    assert back == data and stamp == pytest.approx(1700000000.25)
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    for fmt, ok in [("png", False), ("rgb8; jpeg compressed bgr8", True), ("raw", False)]:
        msg = T[cam.COMPRESSED_IMAGE](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                sec=1, nanosec=0), frame_id=""), format=fmt,
            data=np.frombuffer(data, dtype=np.uint8))
        raw = bytes(store.serialize_cdr(msg, cam.COMPRESSED_IMAGE))
        if ok:
            assert cam.decode_compressed_image(raw)[1] == data
        else:
            with pytest.raises(cam.BadImage, match="not JPEG"):
                cam.decode_compressed_image(raw)
    with pytest.raises(cam.BadImage, match="not a CDR CompressedImage"):
        cam.decode_compressed_image(b"\x00\x01\x00\x00garbage")


def test_the_stream_keeps_the_newest_good_frame_and_counts_the_rest():
    got = []
    stream = cam.CameraStream(got.append)
    assert stream.latest() is None and "no frames yet" in stream.describe()
    assert stream.offer(jpeg(seed=1), time.time())
    assert not stream.offer(jpeg()[:-100], time.time())
    assert stream.offer(jpeg(seed=2), time.time())
    assert stream.latest().seq == 2 and len(got) == 2 and stream.accepted == 2
    assert sum(stream.dropped.values()) == 1
    assert "2 frames" in stream.describe() and "1 dropped" in stream.describe()


def test_the_rendered_camera_sees_the_arm_move():
    hdt = load_robot("hdt_adroit")
    q0 = np.concatenate([hdt.initial_joints, hdt.hand_initial])
    arm = arm_in_scene(hdt, q0)
    # No multisampling, a buffer the image's size: on llvmpipe 4x MSAA tripled the render.
    assert arm.model.vis.quality.offsamples == 0
    assert (arm.model.vis.global_.offwidth, arm.model.vis.global_.offheight) == (320, 240)
    stream = cam.CameraStream()
    camera = MujocoCamera(arm, stream, fps=30)
    try:
        deadline = time.monotonic() + 10
        while stream.latest() is None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        before = stream.latest()
        assert (before.width, before.height) == (320, 240)
        if os.environ.get("LP_NUM_THREADS", "0") == "0":  # ours, unless the user set another
            # llvmpipe rasterizes on the camera's own thread: no pool of its own
            names = [Path(f"/proc/self/task/{t}/comm").read_text().strip()
                     for t in os.listdir("/proc/self/task")]
            assert not [n for n in names if n.startswith("llvmpipe")], names
        goal = q0.copy()
        goal[3] += 0.6  # the elbow
        t = 0.0
        arm.advance(t)
        for _ in range(240):
            t += 1 / 120
            arm.command(JointState(t, hdt.joint_names, goal, np.zeros(len(goal))))
            arm.advance(t)
        seq = stream.latest().seq
        while stream.latest().seq < seq + 2:  # a frame rendered after the move
            assert time.monotonic() < deadline + 10
            time.sleep(0.05)
        after = stream.latest()
    finally:
        camera.close()

    def pixels(frame):
        return np.asarray(Image.open(io.BytesIO(frame.jpeg)).convert("L"), dtype=float)

    a, b = pixels(before), pixels(after)
    assert a.std() > 5  # a picture, not a blank
    changed = np.mean(np.abs(a - b) > 25)
    assert changed > 0.01, changed  # the arm moved in the picture


@pytest.mark.socket
def test_bad_images_over_zenoh_are_counted_and_dropped_never_shown():
    import zenoh

    from console.links.zenoh_link import ZenohLink, ZenohOptions, open_session
    from console.web.ports import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    link = ZenohLink(("a", "b"), ZenohOptions(listen=(endpoint,)))
    driver = open_session(ZenohOptions(connect=(endpoint,)))
    try:
        good = jpeg(seed=3)
        key = cam.CAMERA_KEY
        deadline = time.monotonic() + 10
        while link.camera_frame() is None:  # until the route is up: then exactly one
            assert time.monotonic() < deadline
            driver.put(key, cam.compressed_image_cdr(good, time.time()))
            time.sleep(0.1)
        # Let the good frames still in flight land, then count.
        while True:
            accepted = link.camera.accepted
            time.sleep(0.5)
            if link.camera.accepted == accepted:
                break
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE)
        T = store.types
        png = T[cam.COMPRESSED_IMAGE](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                sec=1, nanosec=0), frame_id=""), format="png",
            data=np.frombuffer(good, dtype=np.uint8))
        bad = [cam.compressed_image_cdr(good[:-150], time.time()),  # truncated
               bytes(store.serialize_cdr(png, cam.COMPRESSED_IMAGE)),  # wrong format
               b"\x00" * (cam.MAX_JPEG_BYTES + 10_000),  # huge
               b"\x00\x01\x00\x00not an image"]
        # Blocking, not dropped when Zenoh's queue is full: on a loaded machine a dropped
        # sample would never be counted (seen in CI), and this counts every one.
        for payload in bad:
            driver.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + 10
        while sum(link.camera.dropped.values()) < len(bad):
            assert time.monotonic() < deadline
            time.sleep(0.02)
        frame = link.camera_frame()
        assert frame.jpeg == good and frame.seq == accepted  # only good ones, whole
        assert "4 dropped" in link.camera_status()
        assert link.state_count == 0 and not link.rejected  # the arm's link untouched
    finally:
        driver.close()
        link.close()
