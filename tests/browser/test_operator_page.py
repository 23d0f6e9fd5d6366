"""What an operator stumbles on (issue 17), in a real browser: a switch that cannot start,
and a refused tuning value typed into its field."""

from __future__ import annotations

import socket

import pytest

from console.params import Params
from console.robots import load_robot
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.browser_tabs import SOFTWARE_VIEW, VIEW, wait_for, wait_seen
from tests.consoles import config

pytest.importorskip("playwright.sync_api")


def open_console(browser, app: ConsoleApp):
    page = browser.new_page(viewport=VIEW)
    page.goto(app.url)
    wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
    wait_seen(page, app)
    return page


def test_a_switch_that_cannot_start_is_said_and_the_page_lives_on(browser, tmp_path):
    """The webcam page's port is taken: Switch says why in the page, the console goes on
    with the gizmo (its panel back, locked or waiting), and a reload still gets a panel."""
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="gizmo", port=free_port(), watch_port=free_port(), auto_start=False,
        sessions=tmp_path, web_port=blocker.getsockname()[1]))
    page = open_console(browser, app)
    try:
        page.get_by_role("combobox", name="Input").click()
        page.get_by_role("option", name="webcam", exact=True).click()
        page.get_by_role("button", name="Switch").click()
        wait_for(page, lambda: page.get_by_text("Switch failed").count() > 0, 30)
        assert page.get_by_text("address already in use").count() > 0
        wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
        assert app.probe.session.input_spec == "gizmo" and app.probe.loop_down is None
        wait_for(page, lambda: page.get_by_role("combobox", name="Input").input_value()
                 == "gizmo")
        page.reload()
        wait_for(page, lambda: page.get_by_role("button", name="Start (S)").count() == 1, 20)
        assert app.probe.ui_errors == 0
    finally:
        page.close()
        app.close()
        blocker.close()


def test_a_refused_value_typed_into_a_field_goes_back_to_what_is_in_force(browser,
                                                                          tmp_path):
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="gizmo", port=free_port(), watch_port=free_port(), auto_start=False,
        sessions=tmp_path))
    page = open_console(browser, app)
    try:
        page.get_by_text("Output smoothing", exact=True).click()
        row = page.locator("div", has=page.get_by_text("Alpha", exact=True)).filter(
            has=page.locator('[role="slider"]')).last
        field = row.locator("input").last
        wait_for(page, field.is_visible)
        field.fill("5")
        field.press("Enter")
        wait_for(page, lambda: page.get_by_text("Not applied").count() > 0, 10)
        in_force = Params().alpha
        wait_for(page, lambda: float(field.input_value()) == in_force, 10)
        assert app.probe.snapshot().params.alpha == in_force
    finally:
        page.close()
        app.close()
