"""The headset input (issue 18) in headless Chromium with IWER, Meta's WebXR emulation
runtime (npm ``iwer``, put into the page by the test only: the console never serves it):
an emulated Quest 3 with hand tracking enters VR on the console's headset page, and the
scripted hand drives the arm through the whole pipeline."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from console.inputs.web_input import WEB_ASSETS
from console.inputs.xr_hands import to_leap_mm
from console.pipeline.states import State
from console.robots import load_robot
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.browser_tabs import SOFTWARE_VIEW, VIEW, wait_for, wait_seen
from tests.consoles import config

pytest.importorskip("playwright.sync_api")
IWER = WEB_ASSETS / "node_modules" / "iwer" / "build" / "iwer.min.js"
# Before the page's own scripts: a Quest 3 whose inputs are tracked hands.
EMULATED_QUEST_3 = """
const device = new IWER.XRDevice(IWER.metaQuest3);
device.installRuntime({ forceInstall: true });
device.primaryInputMode = 'hand';
window.xrDevice = device;
"""


def state(app: ConsoleApp) -> State:
    return app.probe.snapshot().tick.state


@pytest.fixture
def headset(browser, tmp_path):
    """A console with the headset input, its tab in control, and the headset page opened
    from that tab's link in an emulated Quest 3, in VR."""
    if not IWER.is_file():
        pytest.fail(f"{IWER} is missing: make setup installs it (web_assets/package.json)")
    # The emulated headset's frames come late on a busy machine (one stalled 0.25 s, the
    # default, and the arm holds as for a lost hand, then locks): 2 s here, as the software
    # view's timeout is raised. The lost hand's hold is tested with exact timing elsewhere.
    params = dataclasses.replace(SOFTWARE_VIEW, hand_lost_timeout_s=2.0)
    app = ConsoleApp(load_robot("hdt_adroit"), params, config(
        input_spec="xr", port=free_port(), watch_port=free_port(), auto_start=False,
        sessions=tmp_path, web_port=free_port()))
    context = browser.new_context(viewport=VIEW)
    tab = context.new_page()
    try:
        tab.goto(app.url)
        wait_for(tab, lambda: tab.get_by_text("Your xr page").count() > 0, 20)
        wait_seen(tab, app)
        link = tab.locator("a", has_text="xr.html").first.get_attribute("href")
        page = context.new_page()
        page.add_init_script(path=str(IWER))
        page.add_init_script(script=EMULATED_QUEST_3)
        page.goto(link)
        wait_for(page, lambda: page.locator("#enter-vr").is_enabled(), 10)
        page.locator("#enter-vr").click()
        wait_for(page, lambda: page.evaluate("window.consoleXr.session"), 10)
        yield app, tab, page
    finally:
        context.close()
        app.close()


def test_the_emulated_hand_drives_the_arm_and_its_grab_closes_the_hand(headset):
    app, tab, page = headset
    wait_for(page, lambda: "Driving the arm" in page.locator("#pairing").inner_text(), 10)
    wait_for(tab, lambda: app.probe.snapshot().tick.hand is not None, 10)
    tab.get_by_role("button", name="Start (S)").click()
    wait_for(tab, lambda: state(app) is State.RUNNING, 10)
    robot = app.probe.session.robot
    before = app.probe.snapshot().tick.ee_pose.translation.copy()
    hand_q0 = app.probe.snapshot().tick.q[len(robot.joint_names) - len(robot.hand_names):]
    # The palm 20 mm to the operator's right (the headset's +x: the sensor faces -z).
    page.evaluate("""() => { const p = window.xrDevice.hands.right.position;
                             p.set(p.x + 0.02, p.y, p.z); }""")
    axis = robot.settings.axis_map.position_from.index("x")
    sign = robot.settings.axis_map.position_sign[axis]
    want = 20.0 * app.actions.params.scale_m_per_mm  # metres of tool per mm of hand

    def moved() -> float:
        return float(app.probe.snapshot().tick.ee_pose.translation[axis] - before[axis]) * sign

    def said() -> str:  # (it failed once in a whole run: what the console and page saw)
        tick = app.probe.snapshot().tick
        return (f"moved {moved() * 1e3:.1f} of {want * 1e3:.1f} mm; {tick.state}: "
                f"{tick.message!r}; hand {tick.hand is not None}; page: "
                f"{page.locator('#pairing').inner_text()!r}")

    # (the page's frames come slowly on a busy machine: 30 s before it is a failure)
    wait_for(tab, lambda: moved() > 0.8 * want, 30, said)
    assert moved() < 1.3 * want
    # Curling three fingers (IWER's "point" pose) is a grab: the robot's hand closes.
    page.evaluate("window.xrDevice.hands.right.poseId = 'point'")
    def grab() -> float:  # the hand of the newest tick that took a frame
        hand = app.probe.snapshot().tick.hand
        return hand.grab_strength if hand is not None else -1.0

    wait_for(tab, lambda: grab() > 0.5, 30)
    hand_q = app.probe.snapshot().tick.q[len(robot.joint_names) - len(robot.hand_names):]
    wait_for(tab, lambda: np.abs(app.probe.snapshot().tick.q[
        len(robot.joint_names) - len(robot.hand_names):] - hand_q0).max() > 0.2, 30)
    assert hand_q.shape == hand_q0.shape
    # The console's words are on the panel in front of the operator.
    wait_for(page, lambda: "Driving the arm" in page.evaluate("window.consoleXr.panel"))


def test_hand_tracking_lost_in_the_headset_is_hand_lost_and_the_sphere_shows_the_way_back(
        headset):
    app, tab, page = headset
    wait_for(tab, lambda: app.probe.snapshot().tick.hand is not None, 10)
    tab.get_by_role("button", name="Start (S)").click()
    wait_for(tab, lambda: state(app) is State.RUNNING, 10)
    page.evaluate("""() => { window.xrDevice.hands.right.connected = false;
                             window.xrDevice.hands.left.connected = false; }""")
    wait_for(tab, lambda: state(app) is State.HAND_LOST, 10)
    wait_for(page, lambda: "Hand lost" in page.locator("#pairing").inner_text(), 10)
    # Back a little off where it was: locked, and the page draws the sphere to reach.
    page.evaluate("""() => { const r = window.xrDevice.hands.right;
                             r.position.set(r.position.x, r.position.y + 0.03, r.position.z);
                             r.connected = true; }""")
    wait_for(tab, lambda: state(app) is State.LOCKED, 10)
    wait_for(page, lambda: page.evaluate("window.consoleXr.lockShown"), 10)
    # Into the sphere the page draws (its centre, from the palm as the console takes it):
    # the arm unlocks. A sphere drawn off by more than its radius would leave it locked.
    page.wait_for_timeout(500)  # the page's hint refreshed for the still hand
    # The sphere is drawn from the palm the console itself reads (in the Leap's frame).
    xr = page.evaluate("window.consoleXr")
    palm_leap_mm = to_leap_mm(np.array([xr["palm"]]), np.array(xr["sensor"]["origin"]),
                              xr["sensor"]["yaw"])[0]
    seen: list[np.ndarray] = []

    def console_palm() -> bool:
        hand = app.probe.snapshot().tick.hand
        if hand is not None:
            seen.append(hand.palm_position_m * 1000.0)
        return bool(seen)

    wait_for(tab, console_palm, 5)
    assert np.allclose(seen[-1], palm_leap_mm, atol=3.0), (seen[-1], palm_leap_mm)
    page.evaluate("""() => { const r = window.xrDevice.hands.right;
                             const c = window.consoleXr.lockCentre, p = window.consoleXr.palm;
                             r.position.set(r.position.x + c[0] - p[0], r.position.y + c[1] - p[1],
                                            r.position.z + c[2] - p[2]); }""")
    wait_for(tab, lambda: state(app) is State.RUNNING, 10)
    wait_for(page, lambda: not page.evaluate("window.consoleXr.lockShown"), 10)


def test_over_https_the_page_is_a_secure_context_and_offers_vr(browser, tmp_path):
    """Served with --tls, the page and its socket work over HTTPS and WSS (the
    certificate trusted once: here the browser is told to accept it). Over plain http
    only loopback is a secure context, so a headset on the network needs this."""
    from console.inputs.web_input import BrowserHandSource
    from console.web.tls import make_self_signed

    files = make_self_signed(tmp_path, ("127.0.0.1",))
    port = free_port()
    source = BrowserHandSource("xr", "127.0.0.1", port, open_access=True, tls=files)
    context = browser.new_context(ignore_https_errors=True)
    try:
        page = context.new_page()
        page.add_init_script(path=str(IWER))
        page.add_init_script(script=EMULATED_QUEST_3)
        page.goto(source.page_url)
        assert page.evaluate("window.isSecureContext")
        wait_for(page, lambda: page.locator("#enter-vr").is_enabled(), 10)
        wait_for(page, lambda: "Driving the arm" in page.locator("#pairing").inner_text(), 10)
    finally:
        context.close()
        source.close()


def test_with_tls_the_console_tab_itself_is_served_over_https(browser, tmp_path):
    """--tls covers the console's own page too: viser's server speaks HTTPS and WSS only
    (a plain http:// request gets no page), the browser cookie is Secure, and the panel
    works."""
    import ssl
    import urllib.error
    import urllib.request

    from console.web.tls import make_self_signed

    files = make_self_signed(tmp_path / "tls", ("127.0.0.1",))
    # The emulated headset's frames come late on a busy machine (one stalled 0.25 s, the
    # default, and the arm holds as for a lost hand, then locks): 2 s here, as the software
    # view's timeout is raised. The lost hand's hold is tested with exact timing elsewhere.
    params = dataclasses.replace(SOFTWARE_VIEW, hand_lost_timeout_s=2.0)
    app = ConsoleApp(load_robot("hdt_adroit"), params, config(
        input_spec="xr", port=free_port(), watch_port=free_port(), auto_start=False,
        sessions=tmp_path, web_port=free_port(), tls=files))
    context = browser.new_context(ignore_https_errors=True, viewport=VIEW)
    try:
        assert app.url.startswith("https://")
        trust = ssl.create_default_context(cafile=str(files.cert))
        with urllib.request.urlopen(app.url, context=trust, timeout=5) as page:
            assert "Secure" in page.headers["Set-Cookie"]
        with pytest.raises((urllib.error.URLError, ConnectionError)):
            urllib.request.urlopen(app.url.replace("https://", "http://"), timeout=5)
        tab = context.new_page()
        tab.goto(app.url)
        wait_for(tab, lambda: tab.get_by_role("button", name="Start (S)").count() == 1, 20)
        wait_for(tab, lambda: tab.get_by_text("You are in control").count() > 0, 10)
        wait_seen(tab, app)
        link = tab.locator("a", has_text="xr.html").first.get_attribute("href")
        assert link.startswith("https://")
    finally:
        context.close()
        app.close()
