"""The camera's socket to the tabs (console/camera/server.py), on 127.0.0.1: who gets
frames, what a frame message carries, and that a late or slow page gets the newest."""

from __future__ import annotations

import json
import ssl
import struct
import time
import urllib.error
import urllib.request
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from console.camera.frames import CameraFrame, encode_jpeg
from console.camera.overlay import camera_overlay
from console.camera.server import PAGES_PER_KEY, CameraSocket
from console.robots.config import load_robot
from console.web.ports import free_port

# The camera's socket server on 127.0.0.1 (the few pure checks here come along).
pytestmark = pytest.mark.socket

CONSOLE_PORT = 8080


@pytest.fixture(scope="module")
def hdt():
    return load_robot("hdt_adroit")


@pytest.fixture
def sock(hdt):
    s = CameraSocket("127.0.0.1", free_port(), camera_overlay(hdt), console_port=CONSOLE_PORT)
    yield s
    s.close()


def frame(seq: int, width: int = 320, height: int = 240) -> CameraFrame:
    rgb = np.full((height, width, 3), seq % 256, np.uint8)
    return CameraFrame(encode_jpeg(rgb), width, height, time.time(), seq)


def tick(hdt):
    q = np.concatenate([hdt.initial_joints, hdt.hand_initial])
    target = pin.SE3(np.eye(3), hdt.kinematics.fk(hdt.initial_joints).translation)
    return SimpleNamespace(q=q, target_pose=target)


def page(s: CameraSocket, key: str, origin: str | None = None):
    origin = origin if origin is not None else f"http://127.0.0.1:{s.port}"
    return connect(f"ws://127.0.0.1:{s.port}/frames?key={key}", origin=origin,
                   open_timeout=5)


def receive(ws) -> tuple[dict, bytes]:
    data = ws.recv(timeout=5)
    (n,) = struct.unpack("<I", data[:4])
    return json.loads(data[4:4 + n]), data[4 + n:]


def test_a_tabs_page_gets_each_frame_with_the_arm_drawn_where_the_overlay_says(sock, hdt):
    stream = sock.stream_for()
    assert stream.url == f"http://127.0.0.1:{sock.port}/camera.html?key={stream.key}"
    with page(sock, stream.key) as ws:
        f = frame(1)
        sock.publish(f, tick(hdt))
        header, jpeg = receive(ws)
        assert jpeg == f.jpeg
        assert (header["seq"], header["width"], header["height"]) == (1, 320, 240)
        assert header["stamp"] == pytest.approx(f.stamp_s)
        shapes = camera_overlay(hdt).shapes(tick(hdt), 320, 240)
        assert [[tuple(p) for p in r] for r in header["arm"]] == shapes.runs
        assert tuple(header["target"]) == shapes.target
        # The tab's checkbox off: the frames alone.
        stream.show_arm = False
        sock.publish(frame(2), tick(hdt))
        header, _ = receive(ws)
        assert header["seq"] == 2 and header["arm"] is None and header["target"] is None
        sock.publish(frame(2), tick(hdt))  # the same frame again is nothing new
        # An image of another shape than the camera's: no arm drawn over it.
        stream.show_arm = True
        sock.publish(frame(3, 400, 240), tick(hdt))
        header, _ = receive(ws)
        assert header["seq"] == 3 and header["arm"] is None
    assert sock.frames_sent == 3 and len(sock.sent_ages_ms) == 3


def test_a_page_that_comes_late_gets_the_newest_frame_not_a_queue(sock, hdt):
    stream = sock.stream_for()
    for seq in range(1, 51):
        sock.publish(frame(seq), tick(hdt))
    with page(sock, stream.key) as ws:
        header, _ = receive(ws)
        assert header["seq"] == 50
        with pytest.raises(TimeoutError):
            ws.recv(timeout=0.3)  # nothing more until a new frame


@pytest.mark.parametrize("how", ["no key", "a made-up key", "another site", "no origin"])
def test_strangers_get_no_frames(sock, how):
    stream = sock.stream_for()
    key = {"no key": "", "a made-up key": "x" * len(stream.key)}.get(how, stream.key)
    origin = {"another site": "http://evil.example", "no origin": ""}.get(how)
    with pytest.raises(InvalidStatus) as err:
        page(sock, key, origin).close()
    assert err.value.response.status_code == 403
    assert sum(sock.refused.values()) == 1


def test_a_closed_tabs_key_opens_nothing_and_its_pages_are_closed(sock, hdt):
    stream = sock.stream_for()
    with page(sock, stream.key) as ws:
        sock.publish(frame(1), tick(hdt))
        receive(ws)
        sock.drop(stream)
        with pytest.raises(ConnectionClosed):
            while True:
                ws.recv(timeout=5)
        assert ws.close_code == 1008
    with pytest.raises(InvalidStatus):
        page(sock, stream.key).close()


def test_one_key_opens_only_a_few_pages(sock):
    stream = sock.stream_for()
    pages = [page(sock, stream.key) for _ in range(PAGES_PER_KEY)]
    try:
        deadline = time.monotonic() + 5
        while stream.pages < PAGES_PER_KEY and time.monotonic() < deadline:
            time.sleep(0.01)
        with pytest.raises(InvalidStatus) as err:
            page(sock, stream.key).close()
        assert err.value.response.status_code == 429
    finally:
        for p in pages:
            p.close()


def get(url: str, host: str | None = None) -> tuple[int, dict, bytes]:
    request = urllib.request.Request(url, headers={"Host": host} if host else {})
    try:
        with urllib.request.urlopen(request, timeout=5) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def test_the_page_is_served_to_be_embedded_by_the_console_alone(sock):
    base = f"http://127.0.0.1:{sock.port}"
    status, headers, body = get(f"{base}/camera.html?key=whatever")
    assert status == 200 and b"camera.js" in body
    csp = headers["Content-Security-Policy"]
    assert f"frame-ancestors http://127.0.0.1:{CONSOLE_PORT} " in csp
    assert "https://localhost:8080" in csp and "script-src 'self'" in csp
    assert f":{sock.port}" not in csp.split("frame-ancestors")[1]
    for path in ("/camera.js", "/camera_worker.js"):
        status, headers, _ = get(base + path)
        assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    for path in ("/", "/webcam.html", "/../pyproject.toml", "/vendor/three/three.module.js"):
        assert get(base + path)[0] == 404, path
    # A name pointed at this machine by someone else's DNS (rebinding): refused.
    assert get(f"{base}/camera.html", host=f"evil.example:{sock.port}")[0] == 403


def test_over_tls_the_page_and_its_frames_are_https_and_wss(tmp_path, hdt):
    from console.web.tls import make_self_signed

    files = make_self_signed(tmp_path / "tls", ("127.0.0.1",))
    s = CameraSocket("127.0.0.1", free_port(), camera_overlay(hdt), console_port=CONSOLE_PORT,
                     tls=files)
    try:
        stream = s.stream_for()
        assert stream.url.startswith(f"https://127.0.0.1:{s.port}/camera.html?key=")
        trust = ssl.create_default_context(cafile=str(files.cert))
        with connect(f"wss://127.0.0.1:{s.port}/frames?key={stream.key}",
                     origin=f"https://127.0.0.1:{s.port}", ssl=trust, open_timeout=5) as ws:
            s.publish(frame(7), tick(hdt))
            header, _ = receive(ws)
            assert header["seq"] == 7
        with pytest.raises(Exception):  # noqa: B017 (plain TCP to a TLS port: any failure)
            page(s, stream.key).close()
    finally:
        s.close()


def test_a_tabs_iframe_names_the_server_as_the_tab_reached_the_console(sock):
    """By the name the tab used (a console on 0.0.0.0 is reached by some name of the
    machine's); the bound address for a name that is not the server's own."""
    port = sock.port
    assert sock.stream_for("localhost").url.startswith(f"http://localhost:{port}/camera.html")
    assert sock.stream_for("::1").url.startswith(f"http://[::1]:{port}/")
    assert sock.stream_for("LOCALHOST").url.startswith(f"http://localhost:{port}/")
    assert sock.stream_for("evil.example").url.startswith(f"http://127.0.0.1:{port}/")
    assert sock.stream_for(None).url.startswith(f"http://127.0.0.1:{port}/")
