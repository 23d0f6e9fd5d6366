"""The camera's relay process (console/camera/relay.py), real, on 127.0.0.1: frames
posted to its shared memory reach a tab's page holding an open key, with the arm drawn as
the robot told says; a closed tab's key opens nothing; a taken port is said; it stops when
its UI goes."""

from __future__ import annotations

import socket
import time

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus

from console.camera.channel import CAMERA_SLOT_BYTES, CameraPost
from console.camera.overlay import camera_overlay
from console.camera.relay import CameraRelay
from console.camera.server import CameraSocketError
from console.config import WebConfig
from console.robots.config import load_robot
from console.runtime.snapshot_channel import SnapshotWriter
from console.web.ports import free_port
from tests.consoles import config
from tests.test_camera_server import frame, receive, tick

pytestmark = pytest.mark.process


@pytest.fixture(scope="module")
def hdt():
    return load_robot("hdt_adroit")


@pytest.fixture
def relay():
    r = CameraRelay(WebConfig(camera_port=free_port()))
    r.serve()
    yield r
    r.close()


def page(r: CameraRelay, key: str, tries_s: float = 5.0):
    """A page of the relay's own origin, connected with ``key`` (the relay may take a
    moment to be told of a new key, as a tab's worker retries)."""
    from websockets.sync.client import connect

    port = r.config.camera_port
    deadline = time.monotonic() + tries_s
    while True:
        try:
            return connect(f"ws://127.0.0.1:{port}/frames?key={key}",
                           origin=f"http://127.0.0.1:{port}", open_timeout=5)
        except InvalidStatus:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def test_a_posted_frame_reaches_the_tab_with_the_told_robots_arm_over_it(relay, hdt):
    relay.set_robot(hdt.settings)
    writer = SnapshotWriter(relay.slot, CAMERA_SLOT_BYTES)
    stream = relay.stream_for()
    assert stream.url == f"http://127.0.0.1:{relay.config.camera_port}/camera.html?key={stream.key}"
    expected = camera_overlay(hdt).shapes(tick(hdt), 320, 240)
    with page(relay, stream.key) as ws:
        # The robot is built in the relay while frames go: once it is, the arm is drawn.
        deadline = time.monotonic() + 20.0
        seq = 0
        while True:
            seq += 1
            f = frame(seq)
            writer.publish(CameraPost(f, tick(hdt)))
            header, jpeg = receive(ws)
            if header["arm"] is not None or time.monotonic() > deadline:
                break
        assert jpeg == f.jpeg and header["seq"] == seq
        assert [[tuple(p) for p in r] for r in header["arm"]] == expected.runs
        assert tuple(header["target"]) == expected.target
        stream.set_show_arm(False)  # the tab's checkbox, told to the relay
        time.sleep(0.2)
        writer.publish(CameraPost(frame(seq + 1), tick(hdt)))
        header, _ = receive(ws)
        assert header["seq"] == seq + 1 and header["arm"] is None
    relay.close()
    assert len(relay.sent_ages_ms) == seq + 1  # what it sent, told when it stopped


def test_a_closed_tabs_key_opens_nothing_and_its_page_is_closed(relay, hdt):
    writer = SnapshotWriter(relay.slot, CAMERA_SLOT_BYTES)
    stream = relay.stream_for()
    with page(relay, stream.key) as ws:
        writer.publish(CameraPost(frame(1), tick(hdt)))
        receive(ws)
        relay.drop(stream)
        with pytest.raises(ConnectionClosed):
            while True:
                ws.recv(timeout=5)
    with pytest.raises(InvalidStatus) as err:
        page(relay, stream.key, tries_s=0.0)
    assert err.value.response.status_code == 403
    with pytest.raises(InvalidStatus):  # nor a key nobody was given
        page(relay, "x" * len(stream.key), tries_s=0.0)


def test_a_taken_port_is_said_and_nothing_is_left_running():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        r = CameraRelay(WebConfig(camera_port=taken.getsockname()[1]))
        with pytest.raises(CameraSocketError, match="cannot serve the camera"):
            r.serve()
        r.close()
        assert not r.process.is_alive()


def test_it_stops_when_its_ui_is_gone(relay):
    relay._commands.close()  # as when the UI process dies: the pipe's other end closes
    relay.process.join(timeout=10)
    assert not relay.process.is_alive()
    assert relay.down() is not None  # and the UI, were it there, would say so


def test_a_console_that_cannot_start_its_guard_leaves_no_loop_or_relay_running(tmp_path):
    """TLS files that do not load fail the console, which leaves nothing running: no loop
    holding the arm, no relay holding the camera's port (the files are checked before
    either starts, as the loop's watch socket and the guard both use them)."""
    import multiprocessing as mp

    from console.params import Params
    from console.ui.app import ConsoleApp
    from console.web.tls import TlsError, TlsFiles

    (tmp_path / "cert.pem").write_text("not a certificate")
    (tmp_path / "key.pem").write_text("not a key")
    (tmp_path / "key.pem").chmod(0o600)  # private, as a key must be: it does not load
    before = {p.pid for p in mp.active_children()}
    with pytest.raises(TlsError, match="cannot use the certificate"):
        ConsoleApp(load_robot("hdt_adroit"), Params(), config(
            input_spec="gizmo", port=free_port(), watch_port=free_port(), camera_port=free_port(),
            sim="mujoco", sessions=tmp_path / "sessions", auto_start=False,
            tls=TlsFiles(tmp_path / "cert.pem", tmp_path / "key.pem")))
    left = [p for p in mp.active_children() if p.pid not in before and p.is_alive()]
    assert left == [], left
