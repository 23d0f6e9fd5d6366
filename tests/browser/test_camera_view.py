"""The vehicle's camera in a real browser: the panel's iframe draws the newest frame as the
arm moves (its worker, from the camera's socket), with its age and the arm over it;
"Camera large" puts it behind the 3D view."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from console.bench.browser import WsRecorder
from console.robots import load_robot
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.browser_tabs import SOFTWARE_VIEW, VIEW, wait_for
from tests.consoles import config

pytest.importorskip("playwright.sync_api")


def camera_frame(page):
    """The camera's iframe in the panel, once it has loaded."""
    for f in page.frames:
        if "/camera.html?key=" in f.url:
            return f
    return None


def drawn(page) -> list:
    """[seq, taken, drawn, arm runs, target] of the frames the iframe's worker drew."""
    f = camera_frame(page)
    if f is None:
        return []
    try:
        return f.evaluate("() => window.cameraLog ? window.cameraLog() : []")
    except Exception:  # the frame navigating
        return []


def picture(page) -> np.ndarray:
    png = page.locator("iframe[title=camera]").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)


def test_the_camera_image_follows_the_arm_in_the_panel(browser, tmp_path):
    app = ConsoleApp(load_robot("hdt_adroit"), SOFTWARE_VIEW, config(
        input_spec="demo", port=free_port(), watch_port=free_port(), web_port=free_port(),
        auto_start=True, camera_port=free_port(), sessions=tmp_path, sim="mujoco"))
    page = browser.new_page(viewport=VIEW)
    recorder = WsRecorder(page)
    try:
        page.goto(app.url)
        wait_for(page, lambda: len(drawn(page)) > 3, 30)
        first_seq = drawn(page)[-1][0]
        first = picture(page)
        assert first.std() > 5  # a picture, not a blank
        width = page.locator("iframe[title=camera]").bounding_box()["width"]
        height = page.locator("iframe[title=camera]").bounding_box()["height"]
        assert width / height == pytest.approx(320 / 240, rel=0.02)
        assert page.get_by_text("Camera: 320x240").count() == 1
        # Over it, the commanded arm (a line through its joints) and, once the arm runs,
        # the target; off with its checkbox, back on.
        wait_for(page, lambda: drawn(page)[-1][3:] == [1, 1], 20)
        page.get_by_text("Commanded arm over it").click()
        wait_for(page, lambda: drawn(page)[-1][3:] == [0, 0])
        page.get_by_text("Commanded arm over it").click()
        wait_for(page, lambda: drawn(page)[-1][3] == 1)
        # The demo hand sweeps left from 3 s on: the picture changes with the arm.
        wait_for(page, lambda: app.probe.snapshot().tick.time_s > 6.0, 30)
        page.wait_for_timeout(500)
        log = drawn(page)
        assert log[-1][0] > first_seq
        now = picture(page)
        h, w = min(now.shape[0], first.shape[0]), min(now.shape[1], first.shape[1])
        assert np.mean(np.abs(now[:h, :w] - first[:h, :w]) > 25) > 0.005
        # Each frame drawn once, in order, none older than the one before.
        seqs = [e[0] for e in log]
        assert seqs == sorted(set(seqs))
        text = page.get_by_text("Camera: 320x240").inner_text()
        age_ms = float(text.split(",")[1].split("ms")[0])
        assert 0 <= age_ms < 1000, text
        # Nothing of the camera goes through viser's socket to the panel any more.
        assert not any("data:image/jpeg" in str(m) for _, msgs in recorder.take()
                       for m in msgs)
        # Large: the frames go behind the 3D view too, to this tab.
        recorder.take()
        page.get_by_text("Camera large").click()
        backgrounds: list = []
        wait_for(page, lambda: backgrounds.extend(
            m for _, msgs in recorder.take() for m in msgs
            if m.get("type") == "BackgroundImageMessage") or len(backgrounds) >= 3, 10)
        assert all(m.get("rgb_data") for m in backgrounds[:3])
        assert app.probe.ui_errors == 0
    finally:
        page.close()
        app.close()
