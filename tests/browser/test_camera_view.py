"""The vehicle's camera in a real browser: the panel shows the newest frame as the arm
moves, with its age; "Camera large" puts it behind the 3D view."""

from __future__ import annotations

import base64
import io

import numpy as np
import pytest
from PIL import Image

from console.bench.browser import WsRecorder
from console.params import Params
from console.robots import load_robot
from console.ui.app import ConsoleApp, UiOptions
from console.ui.ports import free_port
from tests.browser_tabs import VIEW, wait_for

pytest.importorskip("playwright.sync_api")


def shown_image(page) -> tuple[float, np.ndarray] | None:
    src = page.evaluate("() => { const i = document.querySelector('img[alt=camera]');"
                        " return i ? [i.dataset.stamp, i.src] : null; }")
    if src is None:
        return None
    data = base64.b64decode(src[1].split(",", 1)[1])
    return float(src[0]), np.asarray(Image.open(io.BytesIO(data)).convert("L"), dtype=float)


def test_the_camera_image_follows_the_arm_in_the_panel(browser, tmp_path):
    app = ConsoleApp(load_robot("hdt_adroit"), Params(), "demo",
                     UiOptions(port=free_port(), web_port=free_port(), auto_start=True,
                               sessions=tmp_path, sim="mujoco"))
    page = browser.new_page(viewport=VIEW)
    recorder = WsRecorder(page)
    try:
        page.goto(app.url)
        wait_for(page, lambda: shown_image(page) is not None, 30)
        first_stamp, first = shown_image(page)
        assert first.shape == (240, 320) and first.std() > 5
        assert page.get_by_text("Camera: 320x240").count() == 1
        # Over it, the commanded arm (a line through its joints) and, once the arm runs,
        # the target; off with its checkbox, back on.
        wait_for(page, lambda: page.locator("img[alt=camera] + svg polyline").count() == 1)
        wait_for(page, lambda: page.locator("img[alt=camera] + svg circle[r='7']").count()
                 == 1, 20)
        page.get_by_text("Commanded arm over it").click()
        wait_for(page, lambda: page.locator("img[alt=camera] + svg").count() == 0)
        page.get_by_text("Commanded arm over it").click()
        wait_for(page, lambda: page.locator("img[alt=camera] + svg polyline").count() == 1)
        # The demo hand sweeps left from 3 s on: the picture changes with the arm.
        wait_for(page, lambda: app.loop.snapshot().tick.time_s > 6.0, 30)
        page.wait_for_timeout(500)
        stamp, now = shown_image(page)
        assert stamp > first_stamp
        assert np.mean(np.abs(now - first) > 25) > 0.005
        text = page.get_by_text("Camera: 320x240").inner_text()
        age_ms = float(text.split(",")[1].split("ms")[0])
        assert 0 <= age_ms < 1000, text
        # Large: the frames go behind the 3D view too, to this tab.
        recorder.take()
        page.get_by_text("Camera large").click()
        backgrounds: list = []
        wait_for(page, lambda: backgrounds.extend(
            m for _, msgs in recorder.take() for m in msgs
            if m.get("type") == "BackgroundImageMessage") or len(backgrounds) >= 3, 10)
        assert all(m.get("rgb_data") for m in backgrounds[:3])
        assert app.ui_errors == 0
    finally:
        page.close()
        app.close()
