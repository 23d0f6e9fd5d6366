"""Small holes (issue 19, finding 8): an empty or short access token, and web-port
messages that are not UTF-8 or nest too deep (counted and dropped; the socket stays up)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from websockets.sync.client import connect

from console.inputs.web_input import BrowserHandSource
from console.params import Params
from console.robots import load_robot
from console.robots.paths import REPO_ROOT
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.consoles import config, eventually


@pytest.mark.parametrize("token", ["", "short", "eleven-char"])
def test_a_short_token_is_refused(token):
    for args in (["--host", "127.0.0.2", "--token", token],
                 ["--headless", "--input", "demo", "--duration", "1", "--token", token]):
        out = subprocess.run([sys.executable, "-m", "console", *args], cwd=REPO_ROOT,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 2 and "at least 12 characters" in out.stderr, out.stderr
    with pytest.raises(ValueError, match="at least 12"):
        ConsoleApp(load_robot("hdt_adroit"), Params(), config(
            input_spec="gizmo", port=free_port(), watch_port=free_port(), token=token))


def test_garbage_on_the_web_port_is_counted_and_the_socket_lives():
    port = free_port()
    source = BrowserHandSource("gamepad", port=port, open_access=True)
    try:
        with connect(f"ws://127.0.0.1:{port}/hand", origin=f"http://127.0.0.1:{port}") as ws:
            ws.send(b"\xff\xfe\x00not utf-8")
            ws.send("[" * 200_000 + "]" * 200_000)
            ws.send('{"kind": "gamepad", "t": 1, "axes": ' + "[" * 50_000 + "]" * 50_000
                    + ', "buttons": []}')
            ws.send(json.dumps({"kind": "gamepad", "t": 1.0, "axes": [{"x": 1}],
                                "buttons": [[]]}))
            ws.send(json.dumps({"kind": "gamepad", "t": 2.0, "axes": [0, 0, 0, 0],
                                "buttons": [1.0 if i == 4 else 0.0 for i in range(17)]}))
            ws.ping().wait(5)  # still connected
        eventually(lambda: source.frames >= 1, 5)
        assert source.rejections["not_utf8"] == 1
        assert source.rejections["malformed_json"] == 2
        assert source.rejections["bad_gamepad"] == 1
        assert source.frames == 1  # and a good message after all that still works
    finally:
        source.close()
