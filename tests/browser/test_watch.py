"""The tab's watch in a real browser (web_assets/watch.js): the arm holds while the tab in
control shows nothing fresh, and the emergency stop reaches the loop from the tab whatever
the console's UI process does, Escape in a text field included."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from console.params import Params
from console.pipeline.states import State
from console.robots import load_robot
from console.ui.app import ConsoleApp
from console.web.ports import free_port, spare_port_args
from tests.browser_tabs import VIEW, wait_for
from tests.consoles import config
from tests.processes import Proc

pytest.importorskip("playwright.sync_api")


def _state(app: ConsoleApp) -> State:
    snap = app.probe.snapshot()
    assert snap is not None
    return snap.tick.state


def _until(predicate, timeout_s: float) -> None:
    """Wait without the page (it may be frozen): the test's own clock."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.02)


def _renderers() -> list[int]:
    """The page processes of the Chromium Playwright runs (where a page's scripts and DOM
    live): stopping them is a browser that froze."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if b"--type=renderer" in cmd and b"playwright_chromiumdev_profile" in cmd \
                and b"--top-chrome-webui" not in cmd:
            out.append(int(d.name))
    return out


def test_a_frozen_tab_holds_the_arm_and_escape_in_a_text_field_stops_it(browser, tmp_path):
    app = ConsoleApp(load_robot("hdt_adroit"), Params(), config(
        input_spec="demo", port=free_port(), watch_port=free_port(), auto_start=True,
        sessions=tmp_path))
    page = browser.new_page(viewport=VIEW)
    try:
        page.goto(app.url)
        # The demo starts once the tab in control shows the arm.
        wait_for(page, lambda: _state(app) is State.RUNNING, 60)
        snap = app.probe.snapshot()
        assert snap is not None and snap.view_age_s is not None and snap.view_age_s < 1.0
        # The browser freezes (its page processes stopped): the page reports nothing more.
        # (Headless Chromium keeps every page "visible", so a hidden tab, which the
        # script stops reporting from, cannot be made here; a frozen one can.)
        frozen = _renderers()
        assert frozen
        for pid in frozen:
            os.kill(pid, signal.SIGSTOP)
        try:
            _until(lambda: _state(app) is State.DISPLAY_STOPPED, 10)
            snap = app.probe.snapshot()
            assert snap is not None and snap.unseen is not None
            assert snap.unseen.cause == "view_stale"
            assert "stopped showing the arm" in snap.tick.message
            held = snap.tick.q.copy()
            time.sleep(0.5)
            after = app.probe.snapshot()
            assert after is not None and (after.tick.q == held).all()  # it holds
        finally:
            for pid in frozen:
                os.kill(pid, signal.SIGCONT)
        # Back in view: locked (the demo's hand finds the sphere), never straight to running.
        wait_for(page, lambda: _state(app) is not State.DISPLAY_STOPPED, 20)
        events = [e.after for e in app.probe.snapshot().events]  # type: ignore[union-attr]
        back = events[events.index(State.DISPLAY_STOPPED) + 1:]
        assert back[0] is State.LOCKED
        # Escape while typing in a text field (viser's own hotkey does not fire there):
        # the tab's watch sends the stop straight to the loop.
        # (viser's labels name other ids than their inputs: the field by its value.)
        field_id = page.locator('input[value="console_settings"]').get_attribute("id")
        field = page.locator(f'[id="{field_id}"]')
        field.click()
        page.keyboard.press("Escape")
        wait_for(page, lambda: _state(app) is State.ESTOP, 10)
        assert page.evaluate("window.consoleWatch.log.estops") >= 1
    finally:
        page.close()
        app.close()


def test_the_stop_button_reaches_the_loop_while_the_ui_process_is_frozen(browser, tmp_path):
    port = free_port()
    proc = Proc(["--input", "demo", "--port", str(port), *spare_port_args(),
                 "--sessions", str(tmp_path)])
    page = browser.new_page(viewport=VIEW)
    stopped = False
    try:
        proc.wait_for("console at http://", 120)
        page.goto(f"http://127.0.0.1:{port}")

        def loop_state() -> str | None:
            return page.evaluate("window.consoleWatch && window.consoleWatch.loop() && "
                                 "window.consoleWatch.loop().state")

        wait_for(page, lambda: loop_state() == "running", 60)
        os.kill(proc.p.pid, signal.SIGSTOP)  # the UI process: its loop process runs on
        stopped = True
        wait_for(page, lambda: loop_state() == "display_stopped", 10)
        banner = page.get_by_role("alert").filter(has_text="stopped updating")
        wait_for(page, lambda: banner.is_visible(), 10)
        # The panel's own button: its click goes to the frozen process, and, from the
        # tab's watch, straight to the loop.
        page.get_by_role("button", name="EMERGENCY STOP (Esc)").click()
        wait_for(page, lambda: loop_state() == "estop", 10)
        os.kill(proc.p.pid, signal.SIGCONT)
        stopped = False
        # The console, back, shows the stop and its reset, as after any e-stop.
        page.get_by_role("button", name="Reset after emergency stop").wait_for(
            timeout=30_000)
        wait_for(page, lambda: not banner.is_visible(), 10)
    finally:
        if stopped:
            os.kill(proc.p.pid, signal.SIGCONT)
        page.close()
        proc.p.send_signal(signal.SIGINT)
        proc.finish(30)


def test_the_state_and_a_stop_stay_pinned_on_the_view_whatever_the_panel_shows(
        browser, tmp_path):
    app = ConsoleApp(load_robot("hdt_adroit"), Params(), config(
        input_spec="demo", port=free_port(), watch_port=free_port(), auto_start=True,
        sessions=tmp_path))
    page = browser.new_page(viewport=VIEW)
    try:
        page.goto(app.url)
        wait_for(page, lambda: _state(app) is State.RUNNING, 60)
        pinned = page.locator("[data-console-pinned]")
        wait_for(page, lambda: pinned.get_attribute("data-state") == "running", 10)
        assert pinned.inner_text().startswith("Running")
        # The panel scrolled to its far end (the tuning, the plots): its own E-stop goes
        # out of sight; the pinned state and stop do not.
        panel_stop = page.get_by_role("button", name="EMERGENCY STOP (Esc)")
        box = panel_stop.bounding_box()
        assert box is not None
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        for _ in range(10):
            page.mouse.wheel(0, 2000)
        wait_for(page, lambda: (panel_stop.bounding_box() or {"y": 0})["y"] < 0, 10)
        stop = page.get_by_role("button", name="STOP (Esc)", exact=True)
        at = stop.bounding_box()
        assert at is not None and at["y"] >= 0 and at["y"] + at["height"] <= VIEW["height"]
        stop.click()
        wait_for(page, lambda: _state(app) is State.ESTOP, 10)
        wait_for(page, lambda: pinned.get_attribute("data-state") == "estop", 10)
        assert pinned.inner_text().startswith("Emergency stop")
        # In the stop's red, from the console's own colours.
        colour = pinned.evaluate("e => getComputedStyle(e).backgroundColor")
        assert colour == "rgb(198, 40, 40)", colour
    finally:
        page.close()
        app.close()
