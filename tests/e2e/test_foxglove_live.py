"""The console served live to Foxglove, read by a client written against the published
protocol (tests/foxglove_client.py): what is advertised, that each message decodes with
the schema advertised for it alone, read-only parameters, assets, loopback only."""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from console.foxglove_live import TOPICS, asset_path, robot_asset_roots
from console.params import Params
from console.robots.config import load_robot
from console.robots.paths import example_robot_data_dir
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.consoles import config
from tests.foxglove_client import FoxgloveClient
from tests.processes import Proc


def listening_addresses(port: int) -> set[str]:
    """The local addresses listening on ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, hex_port = local.rsplit(":", 1)
            if state == "0A" and int(hex_port, 16) == port:
                found.add(addr)
    return found


@pytest.fixture
def headless_with_foxglove(tmp_path):
    port = free_port()
    run = Proc(["--headless", "--input", "demo", "--auto-start", "--quiet", "--duration", "60",
                "--sim", "mujoco", "--foxglove", str(port)])
    run.wait_for("foxglove at ws://127.0.0.1:", 30)
    run.wait_for("-> running", 30)
    yield port
    run.kill()


def test_every_topic_is_advertised_with_a_ros2_schema_and_decodes_with_it(
        headless_with_foxglove):
    port = headless_with_foxglove
    hdt = load_robot("hdt_adroit")
    client = FoxgloveClient.open(port)
    try:
        assert "parameters" in client.info["capabilities"]
        client.wait_for(lambda: {c["topic"] for c in client.channels.values()} == set(TOPICS))
        for ch in client.channels.values():
            assert ch["schemaName"] == TOPICS[ch["topic"]] and ch["encoding"] == "cdr"
        got = client.collect(list(TOPICS))
        cmd = client.decode("/joint_commands", got["/joint_commands"][-1])
        assert tuple(cmd.name) == hdt.joint_names and np.all(np.isfinite(cmd.position))
        measured = client.decode("/joint_states", got["/joint_states"][-1])
        assert tuple(measured.name) == hdt.joint_names
        urdf = client.decode("/robot_description", got["/robot_description"][-1]).data
        assert urdf == hdt.settings.urdf.read_text()
        tf = client.decode("/tf", got["/tf"][-1])
        assert hdt.settings.tip_frame in {t.child_frame_id for t in tf.transforms}
        for t in tf.transforms:
            q = t.transform.rotation
            assert abs(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2 - 1) < 1e-9
        ee = client.decode("/ee_pose", got["/ee_pose"][-1])
        assert ee.header.frame_id == hdt.kinematics.base_frame
        state = client.decode("/console/state", got["/console/state"][-1]).data
        assert '"state": "running"' in state
        assert '"to": "running"' in " ".join(
            client.decode("/console/events", p).data for p in got["/console/events"])
        image = client.decode("/camera/image/compressed", got["/camera/image/compressed"][-1])
        assert image.format == "jpeg"
        assert Image.open(io.BytesIO(bytes(image.data))).size == (320, 240)
    finally:
        client.close()


def test_the_tf_of_the_command_puts_the_tip_where_the_console_says(headless_with_foxglove):
    """Composing /tf's transforms from the base to the tip gives /ee_pose: the 3D panel
    draws the arm where the console commands it."""
    import pinocchio as pin

    hdt = load_robot("hdt_adroit")
    client = FoxgloveClient.open(headless_with_foxglove)
    try:
        subs = client.subscribe(["/tf", "/ee_pose"])
        by_time: dict[int, dict[str, bytes]] = {}
        deadline = time.monotonic() + 10
        while not any(len(v) == 2 for v in by_time.values()):
            assert time.monotonic() < deadline
            for sub, t_ns, payload in client.pump(0.1):
                by_time.setdefault(t_ns, {})[subs[sub]] = payload
        pair = next(v for v in by_time.values() if len(v) == 2)
        tf = client.decode("/tf", pair["/tf"])
        parent_of = {t.child_frame_id: (t.header.frame_id, t.transform) for t in tf.transforms}
        M = pin.SE3.Identity()
        frame = hdt.settings.tip_frame
        while frame in parent_of:
            parent, tr = parent_of[frame]
            r, p = tr.rotation, tr.translation
            M = pin.SE3(pin.Quaternion(r.w, r.x, r.y, r.z).matrix(),
                        np.array([p.x, p.y, p.z])) * M
            if parent == hdt.kinematics.base_frame:
                break
            frame = parent
        ee = client.decode("/ee_pose", pair["/ee_pose"]).pose.position
        assert np.allclose(M.translation, [ee.x, ee.y, ee.z], atol=1e-6)
    finally:
        client.close()


def test_parameters_are_read_only_from_foxglove(headless_with_foxglove):
    client = FoxgloveClient.open(headless_with_foxglove)
    try:
        reply = client.request({"op": "getParameters", "parameterNames": [], "id": "a"},
                               "parameterValues")
        values = {p["name"]: p["value"] for p in reply["parameters"]}
        assert values["alpha"] == Params().alpha and values["scale_m_per_mm"] == pytest.approx(
            Params().scale_m_per_mm)
        reply = client.request({"op": "setParameters", "id": "b", "parameters": [
            {"name": "alpha", "value": 0.05}, {"name": "scale_m_per_mm", "value": 10.0}]},
            "parameterValues")
        after = {p["name"]: p["value"] for p in reply["parameters"]}
        assert after["alpha"] == values["alpha"]
        assert after["scale_m_per_mm"] == values["scale_m_per_mm"]
        client.wait_for(lambda: any(t["op"] == "status" and "read-only" in t["message"]
                                    for t in client.texts))
        again = client.request({"op": "getParameters", "parameterNames": ["alpha"],
                                "id": "c"}, "parameterValues")
        assert again["parameters"][0]["value"] == values["alpha"]
    finally:
        client.close()


def test_assets_are_the_robots_meshes_and_nothing_else(headless_with_foxglove):
    client = FoxgloveClient.open(headless_with_foxglove)
    try:
        for i, uri in enumerate(["file:///etc/passwd", "../../../../etc/passwd",
                                 "package://example-robot-data/../../../../../etc/passwd",
                                 "hdt_adroit.urdf", "https://example.com/x.stl"]):
            reply = client.request({"op": "fetchAsset", "uri": uri, "requestId": i},
                                   "fetchAssetResponse")
            assert reply["status"] == 1 and not reply["data"], uri
    finally:
        client.close()
    panda = load_robot("panda")
    roots = [panda.settings.urdf.parent.resolve(), example_robot_data_dir().resolve()]
    mesh = asset_path("package://example-robot-data/robots/panda_description/meshes/"
                      "visual/link0.dae", roots)
    assert mesh is not None and mesh.suffix == ".dae"
    assert asset_path("package://example-robot-data/robots/panda_description/urdf/panda.urdf",
                      roots) is None  # a URDF is no mesh


def test_other_web_sites_and_rebinding_hosts_are_refused_before_anything_is_sent(
        headless_with_foxglove):
    import socket

    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    port = headless_with_foxglove
    # Any web page the operator's browser visits (a sandboxed frame's "null" too).
    for origin in ("http://evil.example", "https://app.foxglove.dev", "null"):
        with pytest.raises(InvalidStatus) as refused:
            connect(f"ws://127.0.0.1:{port}", origin=origin,  # type: ignore[arg-type]
                    subprotocols=["foxglove.websocket.v1"], open_timeout=10)
        assert refused.value.response.status_code == 403, origin
    # A DNS name an attacker points at 127.0.0.1 (the Host it sends names it).
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    with pytest.raises(InvalidStatus) as rebound:
        connect(f"ws://rebind.example:{port}", sock=sock,
                subprotocols=["foxglove.sdk.v1"], open_timeout=10)
    assert rebound.value.response.status_code == 403
    # A native client offering only the older name of the protocol (Lichtblick's) is served.
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.websocket.v1"],
                 open_timeout=10) as ws:
        assert ws.subprotocol == "foxglove.websocket.v1"
        assert '"op":"serverInfo"' in str(ws.recv(timeout=10)).replace(" ", "")


def test_assets_are_the_running_robots_only(headless_with_foxglove):
    """Another robot's meshes, from the same package, are not the running robot's."""
    client = FoxgloveClient.open(headless_with_foxglove)
    try:
        uri = "package://example-robot-data/robots/panda_description/meshes/visual/link0.dae"
        assert (example_robot_data_dir() / "robots/panda_description/meshes/visual/"
                "link0.dae").is_file()
        reply = client.request({"op": "fetchAsset", "uri": uri, "requestId": 7},
                               "fetchAssetResponse")
        assert reply["status"] == 1 and not reply["data"]  # the robot is hdt_adroit
    finally:
        client.close()
    panda, ur5 = load_robot("panda"), load_robot("ur5")
    roots = robot_asset_roots(panda.settings.urdf)
    assert asset_path(uri, roots) is not None
    assert example_robot_data_dir().resolve() not in roots
    assert all(asset_path(f"package://example-robot-data/robots/ur_description/meshes/ur5/"
                          f"visual/{name}", roots) is None
               for name in ("base.dae", "shoulder.dae"))
    assert robot_asset_roots(ur5.settings.urdf) != roots


def test_served_on_loopback_only(headless_with_foxglove):
    assert listening_addresses(headless_with_foxglove) == {"0100007F"}  # 127.0.0.1


def test_the_browser_console_serves_foxglove_and_follows_a_robot_switch(tmp_path):
    hdt, port = load_robot("hdt_adroit"), free_port()
    app = ConsoleApp(hdt, Params(), config(
        input_spec="demo", auto_start=True, port=free_port(), web_port=free_port(),
        sessions=tmp_path, foxglove_port=port, watch_port=free_port()))
    client = FoxgloveClient.open(port)
    try:
        got = client.collect(["/joint_commands", "/robot_description"])
        assert tuple(client.decode("/joint_commands", got["/joint_commands"][-1]).name) == \
            hdt.joint_names
        app.actions.switch("panda", "demo")
        panda = load_robot("panda")
        deadline = time.monotonic() + 30
        seen_urdf = seen_names = False
        while not (seen_urdf and seen_names):
            assert time.monotonic() < deadline, (seen_urdf, seen_names)
            for sub, _, payload in client.pump(0.2):
                topic = {1: "/joint_commands", 2: "/robot_description"}[sub]
                msg = client.decode(topic, payload)
                if topic == "/robot_description":
                    seen_urdf |= msg.data == panda.settings.urdf.read_text()
                else:
                    seen_names |= tuple(msg.name) == panda.joint_names
    finally:
        client.close()
        app.close()
