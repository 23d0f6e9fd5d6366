"""Whether anyone can see the arm (``console.runtime.watch``), the states that hold it
(``State.DISPLAY_STOPPED``), and the watch socket's doors (``console.web.watch_socket``),
on a real socket on loopback."""

from __future__ import annotations

import json
import threading
import time

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from console.pipeline.states import OperatorStateMachine, State, Unseen
from console.runtime.watch import UI_TIMEOUT_S, VIEW_TIMEOUT_S, Watch
from console.web.ports import free_port
from console.web.watch_socket import KEY_REFUSED, LoopView, WatchSocket

GONE = Unseen("display_stopped", "The console's display stopped drawing")


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_the_arm_is_seen_only_while_the_ui_draws_and_the_tab_in_control_shows_it():
    clock = Clock()
    drawn = [clock.t]
    watch = Watch(lambda: drawn[0], clock=clock)
    assert watch.unseen().cause == "no_view"  # nobody in control
    watch.set_viewers(["a", "b"], "a")
    assert watch.unseen().cause == "not_shown_yet"
    assert watch.shown("b", clock.t)  # a watcher's page: not the one that counts
    assert watch.unseen().cause == "not_shown_yet"
    assert watch.shown("a", clock.t - 0.1)
    assert watch.unseen() is None and watch.view_age_s() == pytest.approx(0.1)
    clock.t += VIEW_TIMEOUT_S  # the tab stops reporting
    drawn[0] = clock.t
    assert watch.unseen().cause == "view_stale"
    assert watch.shown("a", clock.t)
    assert watch.unseen() is None
    clock.t += UI_TIMEOUT_S + 0.01  # the UI stops drawing: first, whatever the tab says
    assert watch.shown("a", clock.t)
    assert watch.unseen().cause == "display_stopped"


def test_reports_from_strangers_or_the_future_count_for_nothing():
    clock = Clock()
    watch = Watch(clock=clock)
    watch.set_viewers(["a"], "a")
    assert not watch.shown("x", clock.t)  # no such tab
    for lie in (clock.t + 10.0, float("nan"), float("inf"), "soon", True, None):
        assert not watch.shown("a", lie)
    assert watch.refused_reports == 6
    assert watch.unseen().cause == "not_shown_yet"
    # An older report after a newer one does not make the view older.
    assert watch.shown("a", clock.t) and watch.shown("a", clock.t - 5)
    assert watch.view_age_s() == 0.0
    # A tab that leaves takes its reports with it; a holder that is no viewer is nobody.
    watch.set_viewers(["b"], "a")
    assert watch.holder is None and not watch.knows("a")


def test_unseen_holds_every_moving_state_and_locks_it_when_seen_again():
    sm = OperatorStateMachine()
    assert sm.start(0.0, True, GONE).after is State.WAITING  # nobody sees it: not started
    assert "Not started" in sm.message
    assert sm.watch(0.1, GONE) is None  # waiting holds already
    assert sm.start(0.2, True).after is State.RUNNING
    t = sm.watch(0.3, GONE)
    assert t.after is State.DISPLAY_STOPPED and t.cause == "display_stopped"
    assert sm.watch(0.4, GONE) is None  # once, while the cause stays
    stale = Unseen("view_stale", "The tab in control stopped showing the arm")
    assert sm.watch(0.5, stale).cause == "view_stale"  # another cause: said
    assert sm.home(0.6) is None  # homing would move an arm nobody sees
    assert sm.lock_check(0.7, 0.0, 1.0) is None
    assert sm.watch(0.8, None).after is State.LOCKED  # seen again: locked
    assert sm.lock_check(0.9, 0.0, 1.0).after is State.RUNNING
    # From the hold, an e-stop and a pause still work; nobody in control pauses it.
    sm.watch(1.0, GONE)
    assert sm.hold_for_nobody(1.1).after is State.PAUSED
    assert sm.watch(1.2, GONE) is None  # paused stays paused (it needs the operator)
    assert sm.watch(1.3, None) is None
    assert sm.state is State.PAUSED


@pytest.fixture
def socket_server():
    watch = Watch()
    watch.set_viewers(["key-a", "key-b"], "key-a")
    stops: list[float] = []
    port, console_port = free_port(), free_port()
    now = time.perf_counter()
    server = WatchSocket(watch, lambda: stops.append(time.perf_counter()),
                         lambda: LoopView("running", "Running", now, now), port=port,
                         console_port=console_port)
    yield server, watch, stops, port, f"http://127.0.0.1:{console_port}"
    server.close()


def _open(port: int, key: str, origin: str | None):
    return connect(f"ws://127.0.0.1:{port}/watch?key={key}", origin=origin,  # type: ignore
                   open_timeout=5)


@pytest.mark.socket
def test_the_tabs_page_reports_and_stops_the_arm_on_its_socket(socket_server):
    server, watch, stops, port, origin = socket_server
    with _open(port, "key-a", origin) as ws:
        told = json.loads(ws.recv(timeout=5))
        assert told["state"] == "running" and "tick" in told
        ws.send(json.dumps({"shown": time.perf_counter()}))
        ws.send(json.dumps({"estop": True}))
        deadline = time.monotonic() + 5
        while (not stops or watch.view_age_s() is None) and time.monotonic() < deadline:
            time.sleep(0.01)
    assert stops and watch.view_age_s() is not None and watch.unseen() is None
    assert server.counts()["estops"] == 1


@pytest.mark.socket
def test_other_origins_hosts_and_keys_are_refused_and_guessing_locks_out(socket_server):
    server, _watch, stops, port, origin = socket_server
    for bad_origin in ("http://evil.example", None, "null"):
        with pytest.raises(InvalidStatus) as refused:
            _open(port, "key-a", bad_origin)
        assert refused.value.response.status_code == 403
    # A wrong key: opened and closed at once with the code the page takes as final.
    for k in range(3):
        ws = _open(port, f"guess-{k}", origin)
        with pytest.raises(ConnectionClosed):
            ws.recv(timeout=5)
        assert ws.close_code == KEY_REFUSED
    # Then a lockout for the address: no key is judged, the right one neither.
    for key in ("guess-3", "key-a"):
        with pytest.raises(InvalidStatus) as locked:
            _open(port, key, origin)
        assert locked.value.response.status_code == 429
    assert not stops and server.counts()["locked_out"] == 2


@pytest.mark.socket
def test_a_page_whose_tab_closes_is_closed_and_a_flood_is_dropped(socket_server):
    server, watch, _stops, port, origin = socket_server
    ws = _open(port, "key-b", origin)
    ws.recv(timeout=5)
    sender = threading.Thread(target=lambda: [ws.send('{"shown": 1}') for _ in range(500)],
                              daemon=True)
    sender.start()
    sender.join(10)
    watch.set_viewers(["key-a"], "key-a")  # the tab is gone
    with pytest.raises(ConnectionClosed):
        while True:
            ws.recv(timeout=5)
    assert ws.close_code == KEY_REFUSED
    assert server.counts().get("flood", 0) > 0


def test_the_headset_page_is_the_operators_view_while_it_shows_frames():
    """In an immersive session the console's tab is hidden: the headset page, which sends a
    frame for each frame it shows (the console's state in it), is the view."""
    clock = Clock()
    shown_at: list[float | None] = [None]
    watch = Watch(clock=clock, headset_shown=lambda: shown_at[0])
    watch.set_viewers(["a"], "a")
    assert watch.unseen().cause == "not_shown_yet"
    shown_at[0] = clock.t - 0.2
    assert watch.unseen() is None
    clock.t += VIEW_TIMEOUT_S
    assert watch.unseen().cause == "not_shown_yet"  # the headset stopped too
    watch.set_viewers(["a"], None)
    shown_at[0] = clock.t
    assert watch.unseen().cause == "no_view"  # nobody in control: nobody's headset
