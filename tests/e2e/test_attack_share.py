"""Attack: a client asks the console to open viser's public share tunnel (issue 19,
finding 3). The console runs as its own process with a trap proxy as its HTTPS proxy: the
tunnel's first step is an HTTPS request to share.viser.studio, which would reach the trap."""

from __future__ import annotations

import contextlib
import os
import socket
import threading
import time

import requests
import viser._messages as vm

from console.bench.viser_wire import ViserWire
from console.web.ports import free_port, spare_port_args
from tests.consoles import eventually
from tests.processes import Proc


class Trap:
    """A TCP server that keeps the first line of whatever connects to it."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        self.seen: list[str] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            with conn:
                conn.settimeout(2)
                try:
                    self.seen.append(conn.recv(200).decode(errors="replace").split("\r\n")[0])
                except OSError:
                    self.seen.append("(nothing)")

    def close(self) -> None:
        self.sock.close()


def test_no_client_can_make_the_console_publish_itself():
    trap = Trap()
    proxy = f"http://127.0.0.1:{trap.port}"
    try:
        # The trap works: an HTTPS request through it is seen.
        with contextlib.suppress(requests.RequestException):
            requests.get("https://share.viser.studio/?request_forward", timeout=3,
                         proxies={"https": proxy})
        eventually(lambda: any("CONNECT share.viser.studio:443" in s for s in trap.seen), 5)
        trap.seen.clear()

        port = free_port()
        env = {**os.environ, "HTTPS_PROXY": proxy, "https_proxy": proxy}
        console = Proc(["--input", "gizmo", "--port", str(port), *spare_port_args()], env=env)
        try:
            console.wait_for("console at", 60)
            wire = ViserWire(f"http://127.0.0.1:{port}")
            try:
                assert wire.find("EMERGENCY STOP (Esc)") is not None  # signed in, in control
                assert wire.theme.get("show_share_button") is False  # the button is hidden
                wire.send(vm.ShareUrlRequest())
                wire.send(vm.ShareUrlRequest())
                console.wait_for("refused ShareUrlRequest", 10)
                wire.click("Home")  # the connection is still served
                eventually(lambda: wire.received > 5)
            finally:
                wire.close()
            time.sleep(2.0)  # time for a tunnel request to go out, were one made
            assert trap.seen == []
            assert not any("Share URL" in line for line in console.lines), console.lines
        finally:
            console.kill()
    finally:
        trap.close()
