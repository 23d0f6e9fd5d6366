"""Attack: web-input frames without the key of the tab in control drive the arm (issue 19,
finding 1). Frames are sent for real to the console's web port, as a page (or a script
claiming the page's origin) would."""

from __future__ import annotations

import contextlib
import json
import math
import re
import time

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from console.pipeline.states import State
from console.web.limits import FREE_TRIES, LOCKOUT_INIT_S
from console.web.ports import free_port
from tests.consoles import (
    TOKEN,
    counts,
    eventually,
    running_console,
    seen,
    settled_counts,
    signed_in,
    state,
    tab,
)
from tests.processes import Proc

LB_HELD = [1.0 if i == 4 else 0.0 for i in range(17)]  # the dead-man switch


def send_pad(host: str, port: int, key: str | None, seconds: float = 0.6) -> int | None:
    """A gamepad page's messages (LB held, stick still) for a while, with ?key= or none;
    the close code, when the console closed the socket (a key that is none of its own)."""
    query = "" if key is None else f"?key={key}"
    with connect(f"ws://{host}:{port}/hand{query}", origin=f"http://{host}:{port}") as ws:
        t0 = time.monotonic()
        try:
            while time.monotonic() - t0 < seconds:
                ws.send(json.dumps({"kind": "gamepad", "t": (time.monotonic() - t0) * 1e3,
                                    "axes": [0.0, 0.0, 0.0, 0.0], "buttons": LB_HELD}))
                time.sleep(1 / 60)
        except ConnectionClosed:
            return ws.close_code
    return None


def test_no_tab_in_control_means_no_page_drives_the_arm(tmp_path):
    host = "127.0.0.2"  # another loopback address, with a token, as the issue tried
    web_port = free_port(host)
    with running_console(tmp_path, "gamepad", host=host, token=TOKEN, auto_start=True,
                         web_port=web_port) as app:
        # Before anyone signed in: no key, an empty key, a made-up key.
        for key in (None, "", "0" * 16):
            send_pad(host, web_port, key)
        eventually(lambda: counts(app).get("not_in_control", 0) > 0)
        assert state(app) is State.WAITING and counts(app)["frames"] == 0

        holder = tab(app, TOKEN)
        assert signed_in(app, holder)
        eventually(lambda: seen(app))  # the holder's tab shows the arm
        cid = app.probe.holder
        key = app.probe.web_key(cid)
        send_pad(host, web_port, key)  # the holder's page: the arm starts following
        eventually(lambda: state(app) is State.RUNNING)

        # Released: nobody in control, and no page (not even the old holder's) drives it.
        assert holder.click("Release control")
        eventually(lambda: app.probe.holder is None)
        eventually(lambda: state(app) is State.PAUSED)
        settled = settled_counts(app)
        frames, refused = settled["frames"], settled["not_in_control"]
        for k in (key, None, ""):
            send_pad(host, web_port, k)
        eventually(lambda: counts(app)["not_in_control"] > refused)
        assert counts(app)["frames"] == frames and state(app) is State.PAUSED

        # Taken again, then the holder's tab closes: the same.
        assert holder.click("Take control")
        eventually(lambda: app.probe.holder == cid)
        holder.close()
        eventually(lambda: cid not in app.probe.tab_ids())
        # The key withdrawn reaches the loop through its inbox, a tick after the tab went:
        # settled (no count changing for 0.3 s), it has been applied.
        refused = settled_counts(app)["not_in_control"]
        send_pad(host, web_port, key)
        send_pad(host, web_port, None)
        eventually(lambda: counts(app)["not_in_control"] > refused)
        assert counts(app)["frames"] == frames


def test_a_headless_console_off_loopback_needs_its_page_key_not_its_token(tmp_path):
    """0.0.0.0: every interface, so not loopback; reached here on 127.0.0.1."""
    web_port = free_port()
    run = Proc(["--headless", "--input", "gamepad", "--host", "0.0.0.0", "--web-port",
                str(web_port), "--auto-start", "--duration", "20", "--token", TOKEN])
    try:
        run.wait_for("gamepad page:", 30)
        page = next(line for line in run.lines if "gamepad page:" in line)
        key = re.search(r"\?key=(\S+)", page)
        assert key is not None and len(key.group(1)) >= 16, page
        assert TOKEN not in page  # the access token is never in a page's address
        send_pad("127.0.0.1", web_port, None, 1.0)
        assert send_pad("127.0.0.1", web_port, TOKEN, 1.0) == 4001
        assert not any("-> running" in line for line in run.lines), run.lines
        send_pad("127.0.0.1", web_port, key.group(1), 1.0)
        run.wait_for("waiting -> running", 5)
    finally:
        run.kill()


def test_guessing_the_pages_key_locks_the_address_out(tmp_path):
    """The issue's 200 wrong keys in 5 s: three are judged, then the address is locked out
    (the right key too), and the page's socket never says a guess was right meanwhile."""
    host = "127.0.0.3"
    web_port = free_port(host)
    with running_console(tmp_path, "gamepad", host=host, token=TOKEN, auto_start=True,
                         web_port=web_port) as app:
        holder = tab(app, TOKEN)
        assert signed_in(app, holder)
        key = app.probe.web_key(app.probe.holder)
        origin = f"http://{host}:{web_port}"
        closed, locked = 0, 0
        t0 = time.monotonic()
        for k in range(200):
            try:
                with connect(f"ws://{host}:{web_port}/hand?key=guess{k:04d}",
                             origin=origin, open_timeout=5) as ws:
                    status = json.loads(ws.recv(timeout=5))
                    assert status["driving"] is False and "not one of this console" \
                        in status["why"]
                    with contextlib.suppress(ConnectionClosed):
                        ws.recv(timeout=5)
                    assert ws.close_code == 4001
                    closed += 1
            except InvalidStatus as exc:
                assert exc.response.status_code == 429
                locked += 1
        elapsed = time.monotonic() - t0
        assert elapsed < 60
        # Three free tries, then one more each time a lockout (2 s, doubling) ran out while
        # the guesses went on: none on a quick machine, one or two on a busy one.
        expired = math.floor(math.log2(elapsed / LOCKOUT_INIT_S + 1))
        assert FREE_TRIES <= closed <= FREE_TRIES + expired and closed + locked == 200, \
            (closed, locked, elapsed)
        with pytest.raises(InvalidStatus):  # locked out: the right key is not judged
            connect(f"ws://{host}:{web_port}/hand?key={key}", origin=origin, open_timeout=5)
        assert state(app) is State.WAITING and counts(app)["frames"] == 0


def test_every_page_the_console_serves_sends_no_referrer(tmp_path):
    import urllib.request

    web_port = free_port()
    with running_console(tmp_path, "gamepad", web_port=web_port, sim="mujoco") as app:
        pages = [app.url + "/", f"http://127.0.0.1:{web_port}/gamepad.html",
                 f"http://127.0.0.1:{app.config.web.camera_port}/camera.html"]
        for url in pages:
            with urllib.request.urlopen(url, timeout=10) as response:
                assert response.headers["Referrer-Policy"] == "no-referrer", url
