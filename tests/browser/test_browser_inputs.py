"""Webcam landmarks and the gamepad as hand sources: the conversions on synthetic hands with
known poses, the console's own web server on a real socket, and the pages in headless
Chromium: the hand model loads offline, a (scripted) gamepad jogs the arm (issue 4)."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pinocchio as pin
import pytest
from websockets.sync.client import connect

from console.bench.browser import CHROMIUM_ARGS, chromium_path
from console.inputs.gamepad import DEADZONE, ENABLE, GRIP, SPEED_MM_S, GamepadJog
from console.inputs.landmarks import CAMERA_TO_LEAP, PALM_HEIGHT_MM, CameraModel, landmarks_to_frame
from console.inputs.web_input import WEB_ASSETS, BrowserHandSource, static_file
from console.params import Params
from console.pipeline.fingers import finger_angles
from console.pipeline.hand import HandFrame
from console.pipeline.leap import parse_frame
from console.pipeline.states import State
from console.runner import make_loop
from console.web.ports import free_port
from tests.consoles import config

# A right hand, palm down, fingers away from the operator (Leap axes, mm from the palm):
# the wrist behind the palm, knuckles in a row, each finger straight or curled.
KNUCKLES = {1: (-30.0, -5.0, 10.0), 5: (-22.0, 0.0, -40.0), 9: (-3.0, 0.0, -45.0),
            13: (14.0, 0.0, -42.0), 17: (30.0, 0.0, -36.0)}
WRIST = (0.0, 0.0, 45.0)


def canonical_hand(curl_rad: float = 0.0) -> np.ndarray:
    pts = np.zeros((21, 3))
    pts[0] = WRIST
    for base, knuckle in KNUCKLES.items():
        p = np.array(knuckle)
        pts[base] = p
        angle = 0.0
        for k, length in enumerate((40.0, 28.0, 22.0)):
            angle += curl_rad
            if base == 1:  # the thumb points forward and in, and does not curl here
                d = np.array([0.45, 0.0, -0.9]) / np.linalg.norm([0.45, 0.0, -0.9])
            else:
                d = np.array([0.0, -math.sin(angle), -math.cos(angle)])
            p = p + d * length
            pts[base + k + 1] = p
    return pts


def observe(hand_leap_mm: np.ndarray, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """What MediaPipe would report for a hand at these tracker-frame points: world
    landmarks (camera axes, m, about the hand's centre) and the image (normalised)."""
    cam = (CAMERA_TO_LEAP.T @ ((hand_leap_mm - np.array([0.0, PALM_HEIGHT_MM,
                                                         -camera.depth_m * 1000.0])) / 1000).T).T
    world = cam - cam.mean(axis=0)
    tx, ty = camera.tan_half
    image = np.column_stack([0.5 + cam[:, 0] / cam[:, 2] / (2 * tx),
                             0.5 + cam[:, 1] / cam[:, 2] / (2 * ty), np.zeros(21)])
    return world, image


def posed(rpy: tuple[float, float, float], palm_mm: tuple[float, float, float],
          curl: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    rotation = pin.rpy.rpyToMatrix(*rpy)
    return rotation, (rotation @ canonical_hand(curl).T).T + np.array(palm_mm)


CAMERA = CameraModel()


@pytest.mark.parametrize("rpy, palm", [((0.0, 0.0, 0.0), (0.0, 200.0, 0.0)),
                                       ((0.3, -0.2, 0.4), (60.0, 260.0, -50.0)),
                                       ((-0.5, 0.4, -0.3), (-80.0, 150.0, 90.0))])
def test_a_known_pose_comes_back_as_the_same_palm_and_orientation(rpy, palm):
    rotation, hand = posed(rpy, palm)
    world, image = observe(hand, CAMERA)
    # MediaPipe calls a right hand "Left" in an unmirrored camera image.
    frame = landmarks_to_frame(world, image, "Left", 0.93, 1.5, 7, CAMERA)
    parsed = parse_frame(json.dumps(frame))
    assert isinstance(parsed, HandFrame)  # the pipeline takes right hands only
    palm_true = hand[[0, 5, 9, 13, 17]].mean(axis=0)
    assert np.allclose(frame["hands"][0]["palmPosition"], palm_true, atol=0.5)
    normal_true = rotation @ np.array([0.0, -1.0, 0.0])
    assert np.dot(parsed.palm_normal, normal_true) > 0.999
    d_true = rotation @ (hand_dir := (np.array([-3.0, 0.0, -45.0]) - np.array(WRIST)))
    d_true -= normal_true * (d_true @ normal_true)
    assert np.dot(parsed.direction, d_true / np.linalg.norm(d_true)) > 0.999
    assert hand_dir[2] < 0 and parsed.confidence == pytest.approx(0.93)


def test_moving_the_hand_moves_the_palm_by_as_much_as_a_leap_would_see():
    _, a = posed((0.0, 0.0, 0.0), (0.0, 200.0, 0.0))
    _, b = posed((0.0, 0.0, 0.0), (50.0, 230.0, -40.0))
    fa = landmarks_to_frame(*observe(a, CAMERA), "Left", 1.0, 0.0, 1, CAMERA)
    fb = landmarks_to_frame(*observe(b, CAMERA), "Left", 1.0, 0.1, 2, CAMERA)
    moved = np.subtract(fb["hands"][0]["palmPosition"], fa["hands"][0]["palmPosition"])
    assert np.allclose(moved, [50.0, 30.0, -40.0], atol=0.5)


def test_finger_joints_and_grab_follow_a_curl():
    flat = landmarks_to_frame(*observe(posed((0, 0, 0), (0, 200, 0))[1], CAMERA), "Left",
                              1.0, 0.0, 1, CAMERA)
    fist = landmarks_to_frame(*observe(posed((0, 0, 0), (0, 200, 0), curl=0.8)[1], CAMERA),
                              "Left", 1.0, 0.0, 2, CAMERA)
    assert flat["hands"][0]["grabStrength"] < 0.05 < 0.6 < fist["hands"][0]["grabStrength"]
    open_angles = finger_angles(parse_frame(json.dumps(flat)))
    closed_angles = finger_angles(parse_frame(json.dumps(fist)))
    assert closed_angles["index_prox"] > open_angles["index_prox"] + 0.5
    assert closed_angles["middle_prox"] > open_angles["middle_prox"] + 0.5
    assert [p["type"] for p in flat["pointables"]] == [0, 1, 2, 3, 4]


def test_handedness_is_swapped_back_unless_the_image_was_mirrored():
    world, image = observe(posed((0, 0, 0), (0, 200, 0))[1], CAMERA)
    assert landmarks_to_frame(world, image, "Left", 1, 0, 1)["hands"][0]["type"] == "right"
    assert landmarks_to_frame(world, image, "Left", 1, 0, 1,
                              mirrored=True)["hands"][0]["type"] == "left"


def test_bad_landmarks_are_refused_with_a_reason():
    world, image = observe(posed((0, 0, 0), (0, 200, 0))[1], CAMERA)
    with pytest.raises(ValueError, match="21 landmarks"):
        landmarks_to_frame(world[:20], image[:20], "Left", 1, 0, 1)
    bad = world.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        landmarks_to_frame(bad, image, "Left", 1, 0, 1)
    with pytest.raises(ValueError, match="handedness"):
        landmarks_to_frame(world, image, "Both", 1, 0, 1)
    with pytest.raises(ValueError, match="behind or at the camera"):
        landmarks_to_frame(np.zeros((21, 3)), image, "Left", 1, 0, 1)  # no shape, no depth
    flat = world.copy()
    flat[[5, 17]] = flat[0]
    with pytest.raises(ValueError, match="degenerate"):
        landmarks_to_frame(flat, image, "Left", 1, 0, 1)


# Gamepad -----------------------------------------------------------------------------------

def pad(x: float = 0.0, lift: float = 0.0, enable: bool = True, grip: float = 0.0):
    axes = [x, 0.0, 0.0, -lift]
    buttons = [0.0] * 17
    buttons[ENABLE] = 1.0 if enable else 0.0
    buttons[GRIP] = grip
    return axes, buttons


def test_the_sticks_jog_the_palm_at_a_rate_and_letting_go_keeps_it_there():
    jog = GamepadJog()
    assert jog.update(*pad(enable=False), 0.0) is None  # dead-man not held: no hand
    t = 0.0
    frame = None
    for _ in range(100):  # 1 s, full right
        t += 0.01
        frame = jog.update(*pad(x=1.0), t)
    assert frame["hands"][0]["palmPosition"][0] == pytest.approx(SPEED_MM_S * 0.99, abs=2)
    for _ in range(50):  # stick centred (inside the dead zone): stays
        t += 0.01
        frame = jog.update(*pad(x=DEADZONE * 0.9), t)
    assert frame["hands"][0]["palmPosition"][0] == pytest.approx(SPEED_MM_S * 0.99, abs=2)
    assert jog.update(*pad(x=1.0, enable=False), t + 0.5) is None  # released: nothing moves
    frame = jog.update(*pad(lift=1.0, grip=0.8), t + 0.51)
    assert frame["hands"][0]["palmPosition"][0] == pytest.approx(SPEED_MM_S * 0.99, abs=2)
    assert frame["hands"][0]["grabStrength"] == 0.8
    assert isinstance(parse_frame(json.dumps(frame)), HandFrame)


def test_garbage_from_the_pad_cannot_fling_the_palm():
    jog = GamepadJog()
    jog.update(*pad(), 0.0)
    frame = jog.update([float("nan"), 1e9, -1e9, float("inf")], [1.0] * 17, 100.0)
    palm = np.array(frame["hands"][0]["palmPosition"])
    assert np.all(np.isfinite(palm)) and np.linalg.norm(palm - [0, 200, 0]) <= 0.1 * 150 * 2


# The web server and pages ------------------------------------------------------------------

def test_only_the_pages_assets_are_served(tmp_path):
    assert static_file(WEB_ASSETS, "/webcam.html") == (WEB_ASSETS / "webcam.html").resolve()
    assert static_file(WEB_ASSETS, "/../pyproject.toml") is None
    assert static_file(WEB_ASSETS, "/build_vendor.py") is None
    assert static_file(WEB_ASSETS, "/.hidden.html") is None
    assert static_file(WEB_ASSETS, "/vendor/hand_landmarker.task") is not None


def send(port: int, messages: list[dict | str]) -> None:
    with connect(f"ws://127.0.0.1:{port}/hand", origin=f"http://127.0.0.1:{port}") as ws:
        for m in messages:
            ws.send(m if isinstance(m, str) else json.dumps(m))
        time.sleep(0.2)


def test_page_messages_become_frames_and_bad_ones_are_counted():
    port = free_port()
    source = BrowserHandSource("gamepad", port=port, open_access=True)
    try:
        axes, buttons = pad(x=1.0)
        send(port, [{"kind": "gamepad", "t": 1000.0 + 10 * k, "axes": axes, "buttons": buttons}
                    for k in range(5)]
             + ["{not json", {"kind": "landmarks", "t": 1.0, "hands": []},
                {"kind": "gamepad", "t": 2000.0, "axes": "x", "buttons": []},
                {"kind": "joystick", "t": 1.0}])
        frames = source.poll(0.0)
        assert len(frames) == 5 and all(isinstance(parse_frame(f), HandFrame) for f in frames)
        assert source.rejections == {"malformed_json": 1, "ignored_landmarks": 1,
                                     "bad_gamepad": 1, "bad_message": 1}
    finally:
        source.close()


def test_only_a_page_that_drives_is_told_the_arms_state():
    source = BrowserHandSource("xr", port=free_port(), accept_key="the-holders-key")
    try:
        lock = {"offset_mm": [1.0, 2.0, 3.0], "radius_mm": 14.0}
        source.tell_state("locked", "Program is locked", lock)
        mine = source.page_status("the-holders-key")
        assert mine["driving"] and mine["state"] == "locked" and mine["lock"] == lock
        assert mine["hand"] == "right"
        for key in ("", "someone-else"):
            other = source.page_status(key)
            assert not other["driving"] and other["why"]
            assert other["state"] == other["message"] == "" and other["lock"] is None
    finally:
        source.close()


def test_a_taken_port_is_an_error():
    port = free_port()
    first = BrowserHandSource("webcam", port=port)
    try:
        with pytest.raises(OSError, match=str(port)):
            BrowserHandSource("gamepad", port=port)
    finally:
        first.close()


playwright = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=chromium_path(), headless=True,
                               args=[*CHROMIUM_ARGS, "--use-fake-ui-for-media-stream",
                                     "--use-fake-device-for-media-stream"])
        yield b
        b.close()


def test_the_webcam_page_loads_the_hand_model_offline_and_streams(browser):
    port = free_port()
    source = BrowserHandSource("webcam", port=port, open_access=True)
    page = browser.new_page()
    outside: list[str] = []
    page.on("request", lambda r: outside.append(r.url)
            if not r.url.startswith(f"http://127.0.0.1:{port}/")
            and not r.url.startswith(("ws://127.0.0.1", "blob:", "data:")) else None)
    try:
        page.goto(f"http://127.0.0.1:{port}/webcam.html")
        page.wait_for_function("window.consoleWebcam && (window.consoleWebcam.modelLoaded"
                               " || window.consoleWebcam.error)", timeout=60_000)
        state = page.evaluate("window.consoleWebcam")
        assert state["modelLoaded"], state["error"]
        # Chromium's fake camera shows no hand: messages arrive, with no hands in them.
        page.wait_for_function("window.consoleWebcam.sent > 3", timeout=30_000)
        assert "webcam page connected" in source.describe()
        assert outside == []  # nothing from the internet
    finally:
        page.close()
        source.close()


def test_a_gamepad_in_the_page_jogs_the_arm(browser, hdt):
    port = free_port()
    source = BrowserHandSource("gamepad", port=port, open_access=True)  # as headless
    loop = make_loop(hdt, Params(), config(input_spec="gamepad", auto_start=True), source)
    page = browser.new_page()
    # Headless Chromium has no gamepad: the page meets a scripted one, LB held, the stick
    # a third of the way right from 1 s to 2 s (about 30 mm of palm: 0.15 m of tool).
    page.add_init_script("""
      const start = performance.now();
      navigator.getGamepads = () => {
        const t = performance.now() - start;
        const right = t > 1000 && t < 2000 ? 0.3 : 0.0;
        const buttons = Array.from({length: 17}, (_, i) => ({value: i === 4 ? 1 : 0,
                                                              pressed: i === 4}));
        return [{id: "scripted pad", mapping: "standard", connected: true,
                 axes: [right, 0, 0, 0], buttons}];
      };
    """)
    loop.start()
    try:
        page.goto(f"http://127.0.0.1:{port}/gamepad.html")
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            snap = loop.snapshot()
            if snap is not None and snap.tick.state is State.RUNNING and \
                    snap.tick.ee_pose.translation[1] > hdt.initial_pose.translation[1] + 0.05:
                break
            page.wait_for_timeout(100)
        snap = loop.snapshot()
        assert snap.tick.state is State.RUNNING
        # Stick right: the palm moves +x, which the HDT arm's axis map sends to robot +y.
        assert snap.tick.ee_pose.translation[1] > hdt.initial_pose.translation[1] + 0.05
        assert "scripted pad" in page.inner_text("#status")
    finally:
        page.close()
        loop.stop()
