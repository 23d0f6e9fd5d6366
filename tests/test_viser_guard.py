"""The guard put into viser's WebSocket server (``console.web.viser_guard``): against the
installed viser, that it is scoped to viser, applies to a viser server started without a
guard of its own, caps message sizes, and refuses to run on a viser it does not know."""

from __future__ import annotations

import time

import pytest
import viser
import viser._messages as vm
import websockets.asyncio.server as ws_server
from websockets.exceptions import InvalidStatus

from console.bench.viser_wire import ViserWire
from console.web import viser_guard
from console.web.ports import free_port


def test_the_patch_is_viser_s_alone():
    viser_guard.install()
    from viser.infra import _infra

    assert ws_server.serve.__module__ == "websockets.asyncio.server"  # everyone else's
    assert _infra.websockets.asyncio.server.serve is not ws_server.serve
    assert _infra._message_consumer is viser_guard._guarded_consumer
    assert _infra.websockets.exceptions is __import__("websockets").exceptions


@pytest.mark.socket
def test_a_viser_server_without_a_guard_of_its_own_gets_the_strict_one():
    viser_guard.install()
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        with pytest.raises(InvalidStatus):
            ViserWire(f"http://127.0.0.1:{port}", origin="http://evil.example:1")
        wire = ViserWire(f"http://127.0.0.1:{port}")
        wire.send(vm.ShareUrlRequest())
        time.sleep(0.3)
        assert server._share_tunnel is None
        # A message over the size cap (viser's own is 50 MB) ends the connection.
        wire.send_raw(b"\x00" * (viser_guard.MAX_MESSAGE_BYTES + 1))
        assert wire.closed.wait(5)
        assert wire.ws.close_code == 1009  # message too big
        wire.close()
    finally:
        server.stop()


def test_an_unknown_viser_is_refused(monkeypatch):
    monkeypatch.setattr(viser_guard, "_installed", False)
    monkeypatch.setattr(viser, "__version__", "9.9.9")
    with pytest.raises(RuntimeError, match="pin that version"):
        viser_guard.install()


@pytest.mark.socket
def test_the_page_sets_the_browser_cookie_and_the_socket_is_known_by_it():
    guard = viser_guard.protect("127.0.0.1", port := free_port())
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    guard.attach(server, None)
    try:
        import urllib.request

        def get(path: str, cookie: str | None = None):
            request = urllib.request.Request(f"http://127.0.0.1:{port}{path}")
            if cookie is not None:
                request.add_header("Cookie", cookie)
            return urllib.request.urlopen(request, timeout=5)

        page = get("/")
        set_cookie = page.headers.get("Set-Cookie")
        assert set_cookie is not None and "HttpOnly" in set_cookie
        cookie = set_cookie.split(";", 1)[0]
        assert get("/", cookie).headers.get("Set-Cookie") is None  # already has one
        assert get("/", cookie.replace(".", ".0")).headers.get("Set-Cookie") is not None
        before = set(server.get_clients())
        wire = ViserWire(f"http://127.0.0.1:{port}", headers={"Cookie": cookie})
        anonymous = ViserWire(f"http://127.0.0.1:{port}")
        try:
            deadline = time.monotonic() + 5
            while len(set(server.get_clients()) - before) < 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            browsers = {guard.browser_of(cid) for cid in set(server.get_clients()) - before}
            assert guard.browsers is not None
            assert browsers == {None, guard.browsers.browser_of([cookie])}
        finally:
            wire.close()
            anonymous.close()
    finally:
        server.stop()
        viser_guard.release(guard)
