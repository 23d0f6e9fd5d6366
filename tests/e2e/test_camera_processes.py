"""The camera end to end with real processes: arm-sim renders the physics' camera and
publishes JPEGs over Zenoh; the console takes them and records them; the recording is
read back by independent readers (mcap's own reader and rosbags' CDR decoder)."""

from __future__ import annotations

import io
import json

import numpy as np
from mcap.reader import make_reader
from PIL import Image
from rosbags.typesys import Stores, get_typestore

from console.web.ports import free_port
from tests.processes import Proc


def test_arm_sim_camera_reaches_the_console_and_its_recording(tmp_path):
    port = free_port()
    sim = Proc(["arm-sim", "--sim", "mujoco", "--zenoh-listen", f"tcp/127.0.0.1:{port}",
                "--duration", "20", "--stats", str(tmp_path / "sim.json")])
    run = None
    try:
        # The console connects once the sim listens (a connect to nobody fails at once, as
        # it should: test_attack_zenoh); its ready line says it listens, camera and all.
        sim.wait_for("camera on 'camera/image/compressed'", 60)
        run = Proc(["--headless", "--input", "demo", "--auto-start", "--quiet", "--link",
                    "zenoh", "--zenoh-connect", f"tcp/127.0.0.1:{port}", "--duration", "9",
                    "--record", str(tmp_path / "run.mcap"), "--report",
                    str(tmp_path / "r.json")])
        assert run.finish(60) == 0, "\n".join(run.lines)
    finally:
        if run is not None:
            run.kill()
        sim.kill()
    counts = json.loads((tmp_path / "sim.json").read_text())
    assert counts["images_published"] > 50  # 15 a second
    store = get_typestore(Stores.ROS2_HUMBLE)
    images = []
    with (tmp_path / "run.mcap").open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(
                topics=["/camera/image/compressed"]):
            assert schema.name == "sensor_msgs/msg/CompressedImage"
            assert channel.message_encoding == "cdr"
            msg = store.deserialize_cdr(message.data, "sensor_msgs/msg/CompressedImage")
            assert msg.format == "jpeg"
            images.append(np.asarray(Image.open(io.BytesIO(bytes(msg.data))).convert("L"),
                                     dtype=float))
    assert len(images) > 0.8 * 15 * 8, len(images)
    assert all(im.shape == (240, 320) for im in images)
    # The demo moves the arm: the pictures change over the run.
    assert np.mean(np.abs(images[0] - images[-1]) > 25) > 0.005
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["states_refused"] == {}
    # The replay viewer reads them back in step with the rest.
    from console.recording.recorded_run import RecordedRun

    run_back = RecordedRun.load(tmp_path / "run.mcap")
    assert len(run_back.camera) == len(images)
    mid = run_back.at(run_back.duration_s / 2).camera
    assert mid is not None and (mid.width, mid.height) == (320, 240)
    assert run_back.at(-1.0).camera is None


def test_each_camera_frame_goes_to_the_tabs_without_waiting_for_the_next_draw(tmp_path):
    """The UI draws the scene and panels at ui_rate_hz; a new camera frame is sent between
    draws as soon as it is seen, on the camera's socket to the tab's iframe. At 2 draws a
    second the tab's page still gets most of the camera's 15 frames a second (without the
    fast path: two)."""
    import html
    import re
    import struct
    import time

    from websockets.sync.client import connect

    from tests.consoles import eventually, running_console, tab

    with running_console(tmp_path, "demo", sim="mujoco", web_port=free_port(),
                         ui_rate_hz=2.0) as app:
        wire = tab(app)
        try:
            def iframe_url() -> str | None:
                for g in list(wire.gui.values()):
                    m = re.search(r'<iframe title="camera" src="([^"]+)"',
                                  str(g["props"].get("content", "")))
                    if m:
                        return html.unescape(m.group(1))
                return None

            eventually(lambda: iframe_url() is not None, 30)
            url = iframe_url()
            origin = url.split("/camera.html")[0]
            assert origin == f"http://127.0.0.1:{app.config.web.camera_port}"
            key = url.split("key=")[1]
            seen: set[int] = set()
            with connect(f"ws://127.0.0.1:{app.config.web.camera_port}/frames?key={key}",
                         origin=origin) as ws:
                end = time.monotonic() + 3.0
                while time.monotonic() < end:
                    data = ws.recv(timeout=5)
                    (n,) = struct.unpack("<I", data[:4])
                    seen.add(json.loads(data[4:4 + n])["seq"])
            assert len(seen) >= 20, len(seen)  # 3 s of a 15 fps camera; 6 at the draw rate
        finally:
            wire.close()
