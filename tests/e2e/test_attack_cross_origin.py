"""Attack: a page of another origin opens the console's sockets (issue 19, finding 2).

viser's WebSocket and the web-input socket accept only the console's own origins, and
every HTTP request must name the console in its Host header (a DNS name pointed at
127.0.0.1, "DNS rebinding", is not the console). Tried with a Python client claiming
other origins, and from a real page of another local origin in Chromium."""

from __future__ import annotations

import http.client
import socket
from urllib.parse import urlsplit, urlunsplit

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from console.bench.viser_wire import ViserWire
from console.inputs.web_input import BrowserHandSource
from console.web.origin import OriginPolicy
from console.web.ports import free_port
from tests.consoles import eventually, running_console

FOREIGN = ["http://evil.example:{port}", "http://127.0.0.1:{other}", "https://127.0.0.1:{other}",
           "http://localhost.evil.example:{port}", "null", "file://", None]


def test_the_policy_names_only_the_servers_own_origins():
    policy = OriginPolicy.for_server("127.0.0.1", 8080)
    for ok in ("http://127.0.0.1:8080", "http://localhost:8080", "http://[::1]:8080",
               "https://LOCALHOST:8080"):
        assert policy.refuse_origin(ok) is None, ok
    for bad in ("http://127.0.0.1:8081", "http://evil.example:8080", "http://127.0.0.1",
                "ws://127.0.0.1:8080", "http://user@127.0.0.1:8080", "http://127.0.0.1:8080/x",
                "", None, "null", "http://127.0.0.1:99999"):
        assert policy.refuse_origin(bad) is not None, bad
    assert policy.refuse_host("127.0.0.1:8080") is None
    assert policy.refuse_host("rebind.example:8080") is not None
    assert policy.refuse_host(None) is not None
    elsewhere = OriginPolicy.for_server("127.0.0.2", 9000, extra=("console.vehicle.lan",))
    assert elsewhere.refuse_origin("http://console.vehicle.lan:9000") is None
    assert elsewhere.refuse_origin("http://localhost:9000") is None  # loopback, as 127.0.0.2


def refused_handshake(url: str, origin: str | None, host: str | None = None) -> bool:
    """Whether the server answers this WebSocket handshake with 403. ``host``: the name
    in the URL (so in Host) while the socket goes to 127.0.0.1, as after DNS rebinding."""
    parts = urlsplit(url)
    sock = socket.create_connection(("127.0.0.1", parts.port or 80), timeout=5)
    if host is not None:
        url = urlunsplit(parts._replace(netloc=host))
    try:
        with connect(url, sock=sock, origin=origin, open_timeout=5):  # type: ignore[arg-type]
            return False
    except InvalidStatus as exc:
        return exc.response.status_code == 403


def test_the_consoles_websocket_refuses_other_origins_before_any_gui(tmp_path):
    with running_console(tmp_path) as app:
        port = app.config.web.port
        other = free_port()
        url = f"ws://127.0.0.1:{port}/"
        for origin in FOREIGN:
            o = origin.format(port=port, other=other) if origin else None
            assert refused_handshake(url, o), o
        # DNS rebinding: the attacker's name in both Origin and Host.
        assert refused_handshake(url, f"http://rebind.example:{port}",
                                 host=f"rebind.example:{port}")
        assert app.server.get_clients() == {} and not app.probe.tab_ids()
        assert sum(app.probe.refused_requests().values()) >= len(FOREIGN) + 1
        # The page itself is not served under another name either.
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        conn.request("GET", "/", headers={"Host": f"rebind.example:{port}"})
        assert conn.getresponse().status == 403
        conn.close()
        # The console's own page is.
        own = ViserWire(app.url)
        try:
            eventually(lambda: len(app.probe.tab_ids()) == 1)
        finally:
            own.close()


def test_the_web_input_socket_refuses_other_origins():
    port = free_port()
    source = BrowserHandSource("gamepad", port=port, open_access=True)
    try:
        url = f"ws://127.0.0.1:{port}/hand"
        for origin in FOREIGN:
            o = origin.format(port=port, other=free_port()) if origin else None
            assert refused_handshake(url, o), o
        assert refused_handshake(url, f"http://rebind.example:{port}",
                                 host=f"rebind.example:{port}")
        assert source.rejections["refused_origin"] == len(FOREIGN) + 1
        with connect(url, origin=f"http://127.0.0.1:{port}"):
            pass
    finally:
        source.close()


def test_a_page_on_another_local_port_cannot_open_the_console(browser, tmp_path):
    """A real page of another origin (here the web-input server's own page, on another
    port of this machine) tries to open the console's WebSocket in Chromium."""
    pytest.importorskip("playwright.sync_api")
    with running_console(tmp_path, "gamepad", web_port=free_port()) as app:
        page_url = app.probe.snapshot().web_page
        page = browser.new_page()
        try:
            page.goto(f"{page_url}")
            result = page.evaluate("""url => new Promise(done => {
                const ws = new WebSocket(url);
                ws.onopen = () => done("open");
                ws.onclose = e => done("closed " + e.code);
            })""", f"ws://127.0.0.1:{app.config.web.port}/")
            assert result.startswith("closed"), result
            assert app.server.get_clients() == {}
            assert any("Origin" in reason for reason in app.probe.refused_requests())
        finally:
            page.close()
