"""The console in a real browser: Debian's Chromium, headless, driven by Playwright.

Each test drives the page the way an operator would (clicks, keys, a slider, a drag)
and checks what the backend did, and for what is drawn, what the browser received or
shows.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from PIL import Image

from console.bench.browser import WsRecorder
from console.config import TrialOptions
from console.params import PRESETS, Params
from console.pipeline.controller import Command
from console.pipeline.states import State
from console.recording.trial_results import QUESTIONS, TrialResults
from console.robots import load_robot
from console.ui.app import ConsoleApp
from console.ui.tuning import RANGES, group_of
from console.web.ports import PortTaken, ensure_port_free, free_port
from tests.browser_tabs import SOFTWARE_VIEW, VIEW, drag_gizmo, wait_for, wait_seen
from tests.consoles import config

pytest.importorskip("playwright.sync_api")
PANEL_LEFT_PX = 1050  # the control panel covers the right of the page


@pytest.fixture
def console(browser, tmp_path) -> Iterator[tuple[ConsoleApp, object, WsRecorder]]:
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="gizmo", port=free_port(), watch_port=free_port(), auto_start=False,
        sessions=tmp_path))
    page = browser.new_page(viewport=VIEW)
    recorder = WsRecorder(page)
    page.goto(app.url)
    wait_for(page, lambda: len(app.server.get_clients()) > 0, 20)
    wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
    page.wait_for_timeout(1500)  # meshes in, first frames drawn
    wait_seen(page, app)
    try:
        yield app, page, recorder
    finally:
        page.close()
        app.close()


def state(app: ConsoleApp) -> State:
    return app.probe.snapshot().tick.state


def slider(page, name: str):
    """A parameter's slider thumb, its folder in the Tuning folder opened."""
    row = page.locator("div", has=page.get_by_text(RANGES[name].label, exact=True)).filter(
        has=page.locator('[role="slider"]')).last  # the innermost: the control's own row
    thumb = row.locator('[role="slider"]')
    group = group_of(name)
    if group is not None and not thumb.is_visible():
        page.get_by_text(group, exact=True).click()
        wait_for(page, thumb.is_visible)
    return thumb


def screenshot(page) -> np.ndarray:
    """The page's pixels, the pinned state (green, amber or red with the arm's state)
    masked black: the scene's colours are what these tests count."""
    shot = page.screenshot(mask=[page.locator("[data-console-pinned]")], mask_color="#000000")
    return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")).astype(int)


def test_the_page_connects_and_draws_the_arm(console):
    _, page, recorder = console
    img = screenshot(page)[:, :PANEL_LEFT_PX]
    # Not blank: the arm's greys and the hand's orange are on the canvas.
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 200
    orange = (img[..., 0] > 180) & (img[..., 1] > 90) & (img[..., 1] < 180) & (img[..., 2] < 90)
    assert orange.sum() > 50
    received = [(m["type"], m["name"]) for _, msgs in recorder.take() for m in msgs
                if isinstance(m.get("name"), str)]
    assert any(t == "GlbMessage" and n.startswith("/robot/") for t, n in received)
    assert any(n.startswith("/ghost/") for _, n in received)
    assert any(n == "/base/target" for _, n in received)


def test_buttons_change_the_backend_state(console):
    app, page, _ = console
    page.get_by_role("button", name="Start (S)").click()
    wait_for(page, lambda: state(app) is State.RUNNING)
    page.get_by_role("button", name="Pause / Resume (space)").click()
    wait_for(page, lambda: state(app) is State.PAUSED)
    page.get_by_role("button", name="Pause / Resume (space)").click()
    # Resumed: locked, and the gizmo (the "hand") is on the sphere, so it unlocks at once.
    wait_for(page, lambda: "resume" in [e.cause for e in app.probe.snapshot().events])
    page.get_by_role("button", name="EMERGENCY STOP (Esc)").click()
    wait_for(page, lambda: state(app) is State.ESTOP)
    page.get_by_role("button", name="Reset after emergency stop").click()
    wait_for(page, lambda: state(app) is State.WAITING)


def test_keys_s_space_and_escape(console):
    app, page, _ = console
    page.mouse.click(300, 700)  # focus the scene, not a text field
    page.keyboard.press("s")
    wait_for(page, lambda: state(app) is State.RUNNING)
    page.keyboard.press("Space")
    wait_for(page, lambda: state(app) is State.PAUSED)
    page.keyboard.press("Escape")
    wait_for(page, lambda: state(app) is State.ESTOP)


def test_a_slider_change_reaches_the_running_pipeline(console):
    app, page, _ = console
    thumb = slider(page, "velocity_limit_rad_s")
    assert thumb.get_attribute("aria-valuenow") == "0.5"
    thumb.focus()
    page.keyboard.press("ArrowRight")
    wait_for(page, lambda: math.isclose(app.probe.snapshot().params.velocity_limit_rad_s, 0.55))
    assert math.isclose(app.probe.snapshot().params.velocity_limit_rad_s, 0.55)
    # The preset the panel shows follows: a change makes the set "custom".
    wait_for(page, lambda: app.probe.tabs()[0].panel.preset.value
             == "custom")


def test_settings_save_reset_and_load_from_the_panel(console):
    app, page, _ = console
    thumb = slider(page, "velocity_limit_rad_s")
    thumb.focus()
    page.keyboard.press("ArrowRight")
    wait_for(page, lambda: math.isclose(app.probe.snapshot().params.velocity_limit_rad_s, 0.55))
    page.get_by_role("button", name="Save settings").click()
    path = app.config.run.sessions / "settings" / f"{app.config.run.settings_name}.json"
    wait_for(page, path.exists)
    assert '"velocity_limit_rad_s": 0.55' in path.read_text()
    page.get_by_role("button", name="Reset to defaults").click()
    wait_for(page, lambda: app.probe.snapshot().params == Params())
    wait_for(page, lambda: thumb.get_attribute("aria-valuenow") == "0.5")
    page.get_by_role("button", name="Load settings").click()
    wait_for(page, lambda: math.isclose(app.probe.snapshot().params.velocity_limit_rad_s, 0.55))
    wait_for(page, lambda: thumb.get_attribute("aria-valuenow") == "0.55")


def test_the_study_preset_is_one_click_away(console):
    app, page, _ = console
    page.get_by_role("combobox", name="Preset").click()
    page.get_by_role("option", name="study", exact=True).click()
    page.get_by_role("button", name="Apply preset").click()
    wait_for(page, lambda: app.probe.snapshot().params == PRESETS["study"])
    thumb = slider(page, "alpha")
    wait_for(page, lambda: thumb.get_attribute("aria-valuenow") == "0.4")  # the study's
    page.get_by_role("combobox", name="Preset").click()
    page.get_by_role("option", name="adaptive", exact=True).click()
    page.get_by_role("button", name="Apply preset").click()
    wait_for(page, lambda: app.probe.snapshot().params == Params())


def test_switching_robots_reloads_the_scene(console):
    app, page, recorder = console
    page.get_by_role("combobox", name="Robot").click()
    page.get_by_role("option", name="panda", exact=True).click()
    recorder.take()
    page.get_by_role("button", name="Switch").click()
    wait_for(page, lambda: app.probe.session.robot.name == "panda", 30)
    wait_for(page, lambda: app.probe.snapshot() is not None
             and app.probe.snapshot().joint_names[0] == "panda_joint1", 30)
    # Until the browser gets the new robot's links (waited for, not a fixed time: a
    # loaded machine delivers late).
    names: set[str] = set()

    def the_browser_got_pandas_links() -> bool:
        names.update(m["name"] for _, msgs in recorder.take() for m in msgs
                     if isinstance(m.get("name"), str))
        return any("panda_link" in n for n in names)

    wait_for(page, the_browser_got_pandas_links, 30)
    # The panel is built again for the new robot: one Start button, not none or two.
    start = page.get_by_role("button", name="Start (S)")
    wait_for(page, lambda: start.count() > 0, 30)
    page.wait_for_timeout(500)
    assert start.count() == 1
    # The open tab is reframed on the new robot (from where the operator sits), not left
    # where the old robot was.
    from console.ui.scene import operator_view

    position, look_at = operator_view(load_robot("panda"))
    client = next(iter(app.server.get_clients().values()))
    wait_for(page, lambda: np.allclose(client.camera.position, position, atol=0.02)
             and np.allclose(client.camera.look_at, look_at, atol=0.02), 10)


def test_dragging_the_gizmo_moves_the_arm(console):
    app, page, _ = console
    page.get_by_role("button", name="Start (S)").click()
    wait_for(page, lambda: state(app) is State.RUNNING)
    start = app.probe.snapshot().tick.ee_pose.translation.copy()
    g = app.scene.gizmo
    centre = np.asarray(g.position)
    (cid,) = app.server.get_clients()
    moved = drag_gizmo(page, app, cid,
                       lambda: np.linalg.norm(np.asarray(g.position) - centre) > 0.02)
    assert moved, "the drag did not move the gizmo"
    wait_for(page, lambda: np.linalg.norm(
        app.probe.snapshot().tick.ee_pose.translation - start) > 0.02, 10)


def _greens(page) -> int:
    img = screenshot(page)[:, :PANEL_LEFT_PX]
    return int(((img[..., 1] > img[..., 0] + 50) & (img[..., 1] > img[..., 2] + 30)).sum())


def test_the_lock_sphere_shows_while_locked_and_hides_after_unlocking(console):
    app, page, _ = console
    page.get_by_role("button", name="Start (S)").click()
    wait_for(page, lambda: state(app) is State.RUNNING)
    page.wait_for_timeout(500)
    before = _greens(page)
    page.get_by_role("button", name="Pause / Resume (space)").click()
    wait_for(page, lambda: state(app) is State.PAUSED)
    here = app.probe.gizmo_target
    # While paused the operator's "hand" wanders off: on resume the arm stays locked.
    away = pin.SE3(here.rotation, here.translation + np.array([0.0, 0.15, 0.05]))
    app.actions.move_gizmo(away)
    page.get_by_role("button", name="Pause / Resume (space)").click()
    wait_for(page, lambda: state(app) is State.LOCKED)
    wait_for(page, lambda: app.scene.lock_sphere.visible)
    # Waited for in the picture, not a fixed time (a loaded machine draws late).
    wait_for(page, lambda: _greens(page) > before + 300, 10)
    page.wait_for_timeout(300)
    locked = _greens(page)
    app.actions.move_gizmo(here)  # back over the sphere
    wait_for(page, lambda: state(app) is State.RUNNING)
    wait_for(page, lambda: not app.scene.lock_sphere.visible)
    wait_for(page, lambda: _greens(page) < locked - 300, 10)


def test_a_taken_port_is_an_error_not_a_drift():
    port = free_port()
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="gizmo", port=port, watch_port=free_port(), auto_start=False))
    try:
        with pytest.raises(PortTaken, match=str(port)):
            ensure_port_free("127.0.0.1", port)
        with pytest.raises(PortTaken):
            ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
                input_spec="gizmo", port=port, watch_port=free_port()))
    finally:
        app.close()


def test_the_measured_arm_shows_as_a_ghost_while_it_lags_the_command(browser):
    # Not started: the arm stays where it is whatever the demo hand does (a page slow to
    # load on a busy machine would otherwise meet the hand's first sweep, and a ghost).
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="demo", port=free_port(), watch_port=free_port(), auto_start=False))
    page = browser.new_page(viewport=VIEW)
    recorder = WsRecorder(page)
    try:
        page.goto(app.url)
        wait_for(page, lambda: len(app.server.get_clients()) > 0, 20)
        page.wait_for_timeout(1000)
        assert not app.scene._ghost_shown  # the arm is still: no ghost
        wait_seen(page, app)  # (S is refused until the tab shows the arm)
        recorder.take()
        app.actions.command(Command.START)
        # The demo hand sweeps between the buoys (holding at each for up to 10 s); the
        # simulated servos trail the command while it moves.
        wait_for(page, lambda: app.scene._ghost_shown, 30)
        # Then the browser gets it, waited for: in one CI run it had not within a fixed
        # half second (late on a loaded machine, or shown and hidden again before viser's
        # flush, which then sends it hidden only; the next move shows it again).
        shown: list[dict] = []

        def the_browser_got_the_ghost_made_visible() -> bool:
            shown.extend(m for _, msgs in recorder.take() for m in msgs
                         if m.get("type") == "SetSceneNodeVisibilityMessage"
                         and str(m.get("name", "")).startswith("/ghost") and m.get("visible"))
            return bool(shown)

        wait_for(page, the_browser_got_the_ghost_made_visible, 30)
    finally:
        page.close()
        app.close()


def test_keep_out_volumes_are_drawn_and_the_operator_can_add_and_remove_one(console):
    app, page, recorder = console
    received = {(m["type"], m.get("name")) for _, msgs in recorder.take() for m in msgs}
    assert ("BoxMessage", "/base/keep_out/vehicle") in received
    page.get_by_text("Keep-out volumes").click()
    # (viser's labels point at another id than their inputs: find the field by its value.)
    field_id = page.locator('input[value="obstacle 1"]').get_attribute("id")
    name = page.locator(f'[id="{field_id}"]')
    name.fill("rock")
    name.press("Enter")
    page.get_by_role("button", name="Add box").click()
    wait_for(page, lambda: [b.name for b in app.probe.snapshot().keep_out] == ["vehicle", "rock"])
    rock = app.probe.snapshot().keep_out[1]
    assert rock.added_by_operator and rock.size_m == (0.2, 0.2, 0.2)
    wait_for(page, lambda: ("BoxMessage", "/base/keep_out/rock") in {
        (m["type"], m.get("name")) for _, msgs in recorder.take() for m in msgs})
    # The vehicle came with the robot: the operator can only remove what they added.
    page.get_by_role("button", name="Remove selected").click()
    wait_for(page, lambda: [b.name for b in app.probe.snapshot().keep_out] == ["vehicle"])


def test_driving_the_arm_into_the_vehicle_holds_it_and_shows_the_parts_in_red(console):
    app, page, recorder = console
    # The vehicle drawn as its hull's belly, its whole box only when the arm nears it.
    edges, faces = app.scene._keep_out["vehicle"]
    assert not edges.visible and not faces.visible and "vehicle" in app.scene._hulls
    page.get_by_role("button", name="Start (S)").click()
    wait_for(page, lambda: state(app) is State.RUNNING)
    # The state's name (its message is in the panel), at the next draw.
    wait_for(page, lambda: app.scene.label.text == "RUNNING")
    here = app.probe.gizmo_target
    recorder.take()
    app.actions.move_gizmo(pin.SE3(here.rotation, here.translation + np.array([0.0, 0.0, 0.75])))
    wait_for(page, lambda: app.probe.snapshot().tick.collision_held, 30)
    wait_for(page, lambda: len(app.scene.links_shown_too_close()) > 0, 5)
    wait_for(page, lambda: page.get_by_text("Holding:").count() > 0, 5)
    msgs = [m for _, ms in recorder.take() for m in ms]
    shown = {m["name"] for m in msgs if str(m.get("name", "")).startswith("/too_close/")
             and m.get("visible") is True}
    assert shown, "no collision geometry was shown in red"
    assert any(m.get("name") == "/base/keep_out/vehicle" and "color" in str(m) for m in msgs)
    assert edges.visible and faces.visible
    # Back down: the hold ends and the red goes.
    app.actions.move_gizmo(here)
    wait_for(page, lambda: not app.probe.snapshot().tick.collision_held, 10)
    # (It failed once with a CPU burner beside make test: what was left, said.)
    def left() -> str:
        tick = app.probe.snapshot().tick
        return (f"{app.scene.links_shown_too_close()} still red; {tick.state}: "
                f"{tick.message!r}, tool at {tick.ee_pose.translation}")

    wait_for(page, lambda: not app.scene.links_shown_too_close(), 30, left)
    wait_for(page, lambda: not edges.visible, 10)


def test_a_trial_from_the_panel_is_timed_kept_rated_and_exported(browser, tmp_path):
    """The operator starts a trial, drives the gizmo to the left buoy, holds, then to the
    right one; the result lands in the table and the sessions file, the questionnaire is
    saved with it, and the CSV downloads. (A 2 s hold keeps the test short.)"""
    robot = load_robot("hdt_adroit")
    spec = replace(robot.settings.trial, hold_s=2.0)
    app = ConsoleApp(robot, SOFTWARE_VIEW, config(input_spec="gizmo", port=free_port(),
        watch_port=free_port(), auto_start=False, sessions=tmp_path,
        trial=TrialOptions(spec, operator="ann")))
    page = browser.new_page(viewport=VIEW)
    try:
        page.goto(app.url)
        wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
        wait_seen(page, app)
        page.get_by_role("button", name="Start (S)").click()
        wait_for(page, lambda: state(app) is State.RUNNING)
        # Started by itself once the arm ran (the command-line trial), shown in the panel.
        wait_for(page, lambda: app.probe.snapshot().trial is not None, 5)
        page.get_by_text("Buoy trial").click()
        wait_for(page, lambda: page.get_by_text("to left buoy").count() > 0, 5)
        here = app.probe.gizmo_target
        app.actions.move_gizmo(pin.SE3(here.rotation, np.array(spec.left.centre_m)))
        wait_for(page, lambda: page.get_by_text("Holding the left buoy").count() > 0, 20)
        assert "left" in app.scene.buoys_touched()
        wait_for(page, lambda: app.probe.snapshot().trial.phase.value == "to right buoy", 10)
        app.actions.move_gizmo(pin.SE3(here.rotation, np.array(spec.right.centre_m)))
        wait_for(page, lambda: len(app.results.records) == 1, 30)
        kept = app.results.records[0]
        assert kept.outcome == "completed" and kept.operator == "ann" and kept.input == "gizmo"
        assert kept.total_s > kept.left_buoy_s + 2.0
        wait_for(page, lambda: page.get_by_text("Completed in").count() > 0, 5)
        page.get_by_text("Questionnaire").click()
        page.get_by_role("button", name="Save answers").click()
        wait_for(page, lambda: app.results.records[0].questionnaire is not None, 5)
        assert TrialResults(tmp_path).records[0].questionnaire == dict.fromkeys(QUESTIONS, 3)
        with page.expect_download() as download:
            page.get_by_role("button", name="Export CSV").click()
        text = Path(download.value.path()).read_text()
        assert text.splitlines()[0].startswith("id,started_at,operator")
        assert ",ann,gizmo,hdt_adroit," in text
        # A second trial, aborted from the panel, is kept as aborted.
        page.get_by_role("button", name="Start trial").click()
        wait_for(page, lambda: page.get_by_role("button", name="Abort trial").is_enabled(), 5)
        page.get_by_role("button", name="Abort trial").click()
        wait_for(page, lambda: len(app.results.records) == 2, 10)
        assert app.results.records[1].outcome == "aborted"
    finally:
        page.close()
        app.close()


def test_the_trial_tables_fit_the_panel_and_the_comparison_plot_is_labelled(browser,
                                                                             tmp_path):
    """Kept trials of two inputs, with a long operator name: the results and comparison
    tables fit inside the panel (nothing cut off), ratings have words for headers, and
    the plot has one tick per input and its axes named."""
    from console.recording.trial_results import TrialRecord

    results = TrialResults(tmp_path)
    for k, (who, inp, total) in enumerate([("Ann Longname-Operator", "demo", 21.0),
                                           ("bo", "demo", 23.5), ("cy", "gizmo", 30.0)]):
        results.add(TrialRecord(id=f"t{k}", started_at="2026-12-15T10:00:00Z", operator=who,
                                input=inp, robot="hdt_adroit", preset="study",
                                outcome="completed", left_buoy_s=5.0, right_buoy_s=total - 15,
                                total_s=total, elapsed_s=total,
                                questionnaire=dict.fromkeys(QUESTIONS, 4)))
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="gizmo", port=free_port(), watch_port=free_port(), auto_start=False,
        sessions=tmp_path))
    page = browser.new_page(viewport=VIEW)
    try:
        page.goto(app.url)
        wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
        page.get_by_text("Buoy trial").click()
        page.get_by_text("Compare inputs").click()
        wait_for(page, lambda: page.locator("table").count() >= 3, 10)
        wait_for(page, lambda: page.get_by_text("#2: gizmo").count() > 0, 10)
        page.wait_for_timeout(500)
        # Each table against the panel's column it sits in.
        overflow = page.evaluate("""() => [...document.querySelectorAll('table')].map(t => {
            let box = t.parentElement;
            while (box && box.clientWidth >= t.scrollWidth && box.parentElement
                   && !box.matches('.mantine-Paper-root')) box = box.parentElement;
            const panel = t.closest('.mantine-Paper-root') || document.body;
            return [t.getBoundingClientRect().right,
                    panel.getBoundingClientRect().right, t.innerText.slice(0, 40)];
        })""")
        for right, panel_right, text in overflow:
            assert right <= panel_right + 1, (text, right, panel_right)
        assert page.locator("abbr[title='How easy was it to take a break?']").count() > 0
        assert page.get_by_text("easy_break").count() == 0
        # The plot as sent: a tick per input, named, and the top point inside the range.
        (console,) = app.probe.tabs()
        plot = console.trial_panel.plot
        assert plot.axes[0]["values"] == ("#1", "#2") and plot.axes[0]["label"] == "input"
        assert plot.scales["x"]["range"] == (0.5, 2.5)
        assert plot.scales["y"]["range"][1] > max(np.nanmax(plot.data[3]), 30.0)
        page.get_by_text("Mean ratings").scroll_into_view_if_needed()
        page.wait_for_timeout(300)
        page.screenshot(path=str(tmp_path / "trial_panel.png"))
    finally:
        page.close()
        app.close()


def test_the_panel_speaks_of_the_gizmo_and_says_an_emergency_stop_once(console):
    """With the gizmo as input nothing speaks of a hand over a sensor; in an e-stop its
    sentence is in the page once (the red banner), and the scene's label names the state."""
    app, page, _ = console
    wait_for(page, lambda: page.get_by_text("drag the gizmo: the arm follows it").count() > 0)
    for words in ("over the sensor", "your right hand", "Hand confidence"):
        assert page.get_by_text(words).count() == 0, words
    page.get_by_role("button", name="EMERGENCY STOP (Esc)").click()
    wait_for(page, lambda: state(app) is State.ESTOP)
    sentence = "the arm is stopped; reset to continue"
    wait_for(page, lambda: page.get_by_text(sentence).count() == 1)
    page.wait_for_timeout(500)
    assert page.locator("body").inner_text().count(sentence) == 1
    assert app.scene.label.text == "EMERGENCY STOP"
    page.get_by_role("button", name="Reset after emergency stop").click()
    wait_for(page, lambda: page.get_by_role("heading", name="Waiting").count() == 1)


def test_the_panel_puts_what_an_operator_needs_first(console):
    """Status, camera and trial above the tuning; the tuning's preset and scale in view,
    its stages in folders that start closed; the input's note under its picker."""
    _, page, _ = console

    def top(text: str) -> float:
        return page.get_by_text(text, exact=True).first.bounding_box()["y"]

    assert top("Camera") < top("Buoy trial") < top("Robot and input") < top("Tuning")
    assert top("Tuning") < top("Hand input filters") < top("Inverse kinematics") \
        < top("Output smoothing") < top("Safety")
    assert page.get_by_text("Scale (m per mm)", exact=True).is_visible()
    for label in ("Alpha", "Lock radius (m)", "IK time budget (s)", "Mean window"):
        assert not page.get_by_text(label, exact=True).is_visible(), label
    assert page.get_by_text("Drag the gizmo in the scene").count() == 1
    page.get_by_text("Safety", exact=True).click()
    wait_for(page, lambda: page.get_by_text("Lock radius (m)", exact=True).is_visible())
    assert page.locator("body").inner_text().count("Gesture teleoperation console") == 1
