"""One operator in control, everyone else watching (issue 8): the lease's rules, and
several real browser tabs (headless Chromium contexts) against one console."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from console.bench.viser_wire import ViserWire
from console.pipeline.states import State
from console.robots import load_robot
from console.runtime.control_lease import ControlLease
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.browser_tabs import SOFTWARE_VIEW, VIEW, drag_gizmo, wait_seen
from tests.browser_tabs import wait_for as wait_until
from tests.consoles import config, counts

pytest.importorskip("playwright.sync_api")


# The rules -----------------------------------------------------------------------------------

def test_the_first_tab_gets_control_and_others_cannot_take_it_while_it_is_there():
    lease = ControlLease(takeover_after_s=10.0)
    first = lease.connect(1, 0.0)
    assert first is not None and first.after == 1 and first.cause == "first"
    assert lease.connect(2, 1.0) is None and lease.holder == 1
    assert "ask them to release" in lease.why_not(2, 2.0)
    assert lease.take(2, 2.0) is None and lease.holder == 1
    released = lease.release(1, 3.0)
    assert released.before == 1 and released.after is None
    taken = lease.take(2, 4.0)
    assert taken.after == 2 and lease.is_holder(2) and not lease.is_holder(1)
    assert [e.cause for e in lease.events] == ["first", "released", "taken"]


def test_a_gone_holder_can_be_replaced_only_after_the_timeout():
    lease = ControlLease(takeover_after_s=10.0)
    lease.connect(1, 0.0)
    lease.connect(2, 0.0)
    lease.disconnect(1, 5.0)
    assert "in 5 s" in lease.why_not(2, 10.0)
    assert lease.take(2, 10.0) is None
    lease.connect(1, 12.0)  # back in time: still theirs
    assert lease.why_not(2, 100.0) is not None
    lease.disconnect(1, 20.0)
    ev = lease.take(2, 30.5)
    assert ev is not None and ev.cause == "taken_after_disconnect" and lease.holder == 2
    assert lease.why_not(3, 40.0) == "this tab is not signed in"


# Several tabs ----------------------------------------------------------------------------------

def wait_for(page, predicate: Callable[[], bool], timeout_s: float = 10.0,
             said: Callable[[], str] | None = None) -> None:
    wait_until(page, predicate, timeout_s, said)  # several tabs: a longer default


@pytest.fixture
def make_console(tmp_path) -> Iterator[Callable[..., ConsoleApp]]:
    apps: list[ConsoleApp] = []

    def make(input_spec: str = "gizmo", **kw) -> ConsoleApp:
        app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
            input_spec=input_spec, port=free_port(), watch_port=free_port(), auto_start=False,
            sessions=tmp_path, **kw))
        apps.append(app)
        return app

    yield make
    for app in apps:
        app.close()


def open_tab(browser, app: ConsoleApp, signed_in: bool = True):
    context = browser.new_context(viewport=VIEW)
    page = context.new_page()
    before = set(app.server.get_clients())
    page.goto(app.url)
    wait_for(page, lambda: len(set(app.server.get_clients()) - before) == 1, 20)
    (cid,) = set(app.server.get_clients()) - before
    if signed_in:
        wait_for(page, lambda: cid in app.probe.tab_ids(), 20)
        wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
        if app.probe.holder == cid:
            wait_seen(page, app)
    return context, page, cid


def state(app: ConsoleApp) -> State:
    return app.probe.snapshot().tick.state


def test_a_second_tab_watches_and_cannot_drive(browser, make_console):
    app = make_console()
    ctx_a, a, cid_a = open_tab(browser, app)
    ctx_b, b, cid_b = open_tab(browser, app)
    try:
        assert app.probe.holder == cid_a
        wait_for(b, lambda: b.get_by_text("Watching: another tab is in control").count() > 0)
        assert b.get_by_role("button", name="Start (S)").is_disabled()
        assert a.get_by_role("button", name="Start (S)").is_enabled()
        # Even a click that reaches the backend is refused: a script speaking viser's
        # protocol as a third, watching tab presses Start.
        script = ViserWire(app.url)
        try:
            assert script.click("Start (S)")
            # (It failed once beside a CPU burner: what the script's tab showed, said.)
            wait_for(b, lambda: any("Not in control" in t for t in script.texts()),
                     said=lambda: f"{state(app)}; holder {app.probe.holder}, tabs "
                     f"{sorted(app.probe.tab_ids())}; the script was shown "
                     f"{[t[:60] for t in script.texts() if t.strip()]}")
            assert state(app) is State.WAITING
        finally:
            script.close()
        # The gizmo: a real drag in the watching tab is put back, not followed.
        target = app.probe.gizmo_target
        drag_gizmo(b, app, cid_b, lambda: app.probe.ignored_gizmo_moves > 0)
        wait_for(b, lambda: app.probe.ignored_gizmo_moves > 0, 5)
        b.wait_for_timeout(300)
        assert np.allclose(app.probe.gizmo_target.translation, target.translation)
        assert np.allclose(app.scene.gizmo.position, target.translation, atol=1e-6)
        # Take control would be refused while the holder is there: it is disabled, and a
        # click that reaches the backend anyway (a forged one) is refused, with the reason.
        assert b.get_by_role("button", name="Take control").is_disabled()
        app.take_control(cid_b)
        wait_for(b, lambda: b.get_by_text("Cannot take control").count() > 0)
        assert app.probe.holder == cid_a
        # Emergency stop works from every signed-in tab.
        b.get_by_role("button", name="EMERGENCY STOP (Esc)").click()
        wait_for(b, lambda: state(app) is State.ESTOP)
    finally:
        ctx_a.close()
        ctx_b.close()


def test_control_passes_on_release_and_after_a_closed_tab_times_out_and_locks(browser,
                                                                                make_console):
    app = make_console(takeover_after_s=3.0)
    ctx_a, a, cid_a = open_tab(browser, app)
    ctx_b, b, cid_b = open_tab(browser, app)
    try:
        a.get_by_role("button", name="Start (S)").click()
        wait_for(a, lambda: state(app) is State.RUNNING)
        # A releases: nobody in control, the arm pauses. The next operator's hand is
        # elsewhere (the gizmo moved off); B takes control: locked, not running, until B
        # brings the hand to the sphere.
        a.get_by_role("button", name="Release control").click()
        wait_for(a, lambda: app.probe.holder is None)
        wait_for(a, lambda: state(app) is State.PAUSED)
        here = app.probe.gizmo_target
        app.actions.move_gizmo(pin.SE3(here.rotation, here.translation + np.array([0, 0.1, 0])))
        b.get_by_role("button", name="Take control").click()
        wait_for(b, lambda: app.probe.holder == cid_b)
        # Everyone is told (a notification that closes itself after 6 s: look at once).
        wait_for(a, lambda: a.get_by_text("control: nobody -> tab").count() > 0)
        wait_for(b, lambda: state(app) is State.LOCKED)
        b.wait_for_timeout(500)
        assert state(app) is State.LOCKED
        app.actions.move_gizmo(here)
        wait_for(b, lambda: state(app) is State.RUNNING)
        # B's panel acts (Pause is what acts while running; Start only while waiting).
        pause = "Pause / Resume (space)"
        wait_for(b, lambda: b.get_by_role("button", name=pause).is_enabled())
        wait_for(a, lambda: a.get_by_role("button", name=pause).is_disabled())
        assert b.get_by_role("button", name="Start (S)").is_disabled()
        # B's tab closes: the arm holds; A can take over only once the timeout has passed.
        ctx_b.close()
        wait_for(a, lambda: cid_b not in app.probe.tab_ids())
        wait_for(a, lambda: state(app) is State.PAUSED)
        take = a.get_by_role("button", name="Take control")
        wait_for(a, lambda: a.get_by_text("you can take over in").count() > 0)
        assert take.is_disabled() and app.probe.holder == cid_b  # it would be refused
        assert a.get_by_text("another tab is in control").count() == 0  # one story told
        # The note counts down, then Take becomes usable: every text it shows is kept by
        # the page itself (polling from here misses a second's text on a busy machine).
        a.evaluate("""() => {
            window.takeoverNotes = new Set();
            const note = () => (document.body.innerText.match(
                /The operator in control has left[^\\n]*/g) || []).forEach(
                (text) => window.takeoverNotes.add(text));
            note();
            new MutationObserver(note).observe(document.body,
                {subtree: true, childList: true, characterData: true});
        }""")
        wait_for(a, take.is_enabled, 10)
        counts = set(a.evaluate("() => [...window.takeoverNotes]"))
        assert len([c for c in counts if "take over in" in c]) >= 2, counts
        assert a.get_by_text("take control to drive the arm").count() > 0
        take.click()
        wait_for(a, lambda: app.probe.holder == cid_a)
        assert [e.cause for e in app.probe.control_events] == ["first", "released", "taken",
                                                       "taken_after_disconnect"]
    finally:
        ctx_a.close()


def test_without_the_token_a_tab_sees_no_controls(browser, make_console):
    app = make_console(token="s3cret-token")
    ctx, page, cid = open_tab(browser, app, signed_in=False)
    try:
        wait_for(page, lambda: page.get_by_role("button", name="Sign in").count() == 1, 20)
        assert page.get_by_role("button", name="Start (S)").count() == 0
        assert page.get_by_role("button", name="EMERGENCY STOP (Esc)").count() == 0
        # (viser's labels name other ids than their inputs: the prompt's only visible text
        # field; viser keeps hidden ones, its server's address among them. A locator, found
        # again at each use.)
        field = page.get_by_role("textbox").filter(visible=True).first
        field.fill("guess")
        field.press("Enter")
        page.wait_for_timeout(300)
        page.get_by_role("button", name="Sign in").click()
        wait_for(page, lambda: page.get_by_text("Wrong token").count() > 0)
        assert cid not in app.probe.tab_ids() and app.probe.holder is None
        assert page.get_by_role("button", name="Start (S)").count() == 0
        field.fill("s3cret-token")
        field.press("Enter")
        page.wait_for_timeout(300)
        page.get_by_role("button", name="Sign in").click()
        wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 10)
        assert app.probe.holder == cid
    finally:
        ctx.close()


def test_only_the_page_of_the_tab_in_control_drives_the_arm(browser, make_console):
    """The webcam and gamepad pages carry their tab's key; the source takes frames only
    from the page of the tab in control and counts the others."""
    app = make_console("gamepad", web_port=free_port())
    ctx_a, a, cid_a = open_tab(browser, app)
    ctx_b, b, cid_b = open_tab(browser, app)
    port = app.config.web.web_port
    key_a, key_b = app.probe.web_key(cid_a), app.probe.web_key(cid_b)
    assert key_a != key_b
    wait_for(a, lambda: a.get_by_text(f"key={key_a}").count() > 0)
    message = json.dumps({"kind": "gamepad", "t": 1.0, "axes": [0, 0, 0, 0],
                          "buttons": [1.0] * 17})

    def send(*keys: str) -> None:
        for key in keys:
            with connect(f"ws://127.0.0.1:{port}/hand?key={key}",
                         origin=f"http://127.0.0.1:{port}") as ws:
                # (a key that is no tab's is closed at once, its message unread)
                with contextlib.suppress(ConnectionClosed):
                    ws.send(message)
                a.wait_for_timeout(200)

    send(key_a, key_b, "forged")
    # The watching tab's page is counted; a forged key is refused as a wrong key.
    wait_for(a, lambda: counts(app).get("not_in_control") == 1
             and counts(app).get("wrong_key") == 1)
    assert counts(app)["frames"] == 1  # the holder's page only (the running loop took it)
    a.get_by_role("button", name="Release control").click()
    wait_for(a, lambda: app.probe.holder is None)
    send(key_a)  # nobody in control: no page drives the arm
    wait_for(a, lambda: counts(app)["not_in_control"] == 2)
    b.get_by_role("button", name="Take control").click()
    wait_for(b, lambda: app.probe.holder == cid_b)
    # The new holder's page drives the arm (sent until the key has reached the loop).
    wait_for(b, lambda: send(key_b) or counts(app)["frames"] >= 2)
    ctx_a.close()
    ctx_b.close()


def test_the_operators_reload_keeps_control_and_another_browser_still_waits(browser,
                                                                            make_console):
    """A reload in the holder's browser (same cookies) gets control back at once, with
    the same webcam key; another browser's tab waits out the take-over time as before."""
    app = make_console(takeover_after_s=30.0)
    ctx_a, a, cid_a = open_tab(browser, app)
    ctx_b, b, _ = open_tab(browser, app)
    try:
        assert app.probe.holder == cid_a
        key_a = app.probe.web_key(cid_a)
        before = set(app.server.get_clients())
        a.reload()
        wait_for(a, lambda: len(set(app.server.get_clients()) - before) == 1, 20)
        (cid_new,) = set(app.server.get_clients()) - before
        wait_for(a, lambda: app.probe.holder == cid_new, 20)
        assert app.probe.control_events[-1].cause == "resumed"
        wait_for(a, lambda: a.get_by_text("You are in control").count() > 0, 20)
        assert app.probe.web_key(cid_new) == key_a
        assert b.get_by_role("button", name="Take control").is_disabled()
        # The watcher's browser is another one: its reload gives it nothing.
        b.reload()
        wait_for(b, lambda: b.get_by_text("Watching: another tab is in control").count() > 0,
                 20)
        assert app.probe.holder == cid_new
        # The state was held across the reload: nothing moved the arm meanwhile.
        assert state(app) is State.WAITING
    finally:
        ctx_a.close()
        ctx_b.close()


def test_the_web_page_says_whether_it_drives_and_why_not(browser, make_console):
    """The gamepad page opened from the link in the holder's tab says it drives the arm;
    the watcher's says why it does not, and changes when control changes hands; a page
    with no key says where to open it from."""
    app = make_console("gamepad", web_port=free_port())
    ctx_a, a, _ = open_tab(browser, app)
    ctx_b, b, _ = open_tab(browser, app)
    for tab in (a, b):
        wait_for(tab, lambda tab=tab: tab.get_by_text("Your gamepad page").count() > 0)
    links = [tab.locator("a", has_text="key=").first.get_attribute("href")
             for tab in (a, b)]
    pages = [ctx.new_page() for ctx in (ctx_a, ctx_b)]
    for page, link in zip(pages, links, strict=True):
        page.goto(link)
    pairing_a, pairing_b = (p.locator("#pairing") for p in pages)
    wait_for(a, lambda: "Driving the arm" in pairing_a.inner_text())
    wait_for(b, lambda: "Not driving: the console tab this page was opened from is not "
             "in control" in pairing_b.inner_text())
    a.get_by_role("button", name="Release control").click()
    wait_for(a, lambda: "Not driving: nobody is in control" in pairing_a.inner_text())
    b.get_by_role("button", name="Take control").click()
    wait_for(b, lambda: "Driving the arm" in pairing_b.inner_text())
    wait_for(a, lambda: "Not driving" in pairing_a.inner_text())
    keyless = ctx_b.new_page()
    keyless.goto(f"http://127.0.0.1:{app.config.web.web_port}/gamepad.html")
    wait_for(b, lambda: "this page has no key" in keyless.locator("#pairing").inner_text())
    # The panel's input line never offers the keyless address.
    assert app.probe.snapshot().input_status.startswith("gamepad page connected")
    ctx_a.close()
    ctx_b.close()
