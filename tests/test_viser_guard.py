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
from console.ui.ports import free_port
from console.web import viser_guard


def test_the_patch_is_viser_s_alone():
    viser_guard.install()
    from viser.infra import _infra

    assert ws_server.serve.__module__ == "websockets.asyncio.server"  # everyone else's
    assert _infra.websockets.asyncio.server.serve is not ws_server.serve
    assert _infra._message_consumer is viser_guard._guarded_consumer
    assert _infra.websockets.exceptions is __import__("websockets").exceptions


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
