"""Helpers for tests that drive the console in real browser tabs (Playwright pages)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from console.params import Params
from console.ui.app import ConsoleApp

VIEW = {"width": 1400, "height": 850}
# This machine draws each page's 3D view in software (no GPU): busy, a page shows the
# console's state up to about a second old (measured with a CPU burner beside it). The
# browser tests that are not about the tab's watch give it longer, so that a slow frame
# does not hold the arm under them; tests/browser/test_watch.py keeps the default.
SOFTWARE_VIEW = Params(view_timeout_s=5.0)
GIZMO_SCALE = 0.25  # the scene's transform-controls scale


def wait_for(page, predicate: Callable[[], bool], timeout_s: float = 5.0,
             said: Callable[[], str] | None = None) -> None:
    """Poll predicate while the page keeps running (Playwright's own wait pumps events);
    ``said``: what the failure should tell besides."""
    for _ in range(int(timeout_s / 0.05)):
        if predicate():
            return
        page.wait_for_timeout(50)
    assert predicate(), "condition not met in time" + (f": {said()}" if said else "")


def wait_seen(page, app: ConsoleApp, timeout_s: float = 30.0) -> None:
    """Until the tab in control has shown the arm (its watch reported it): before that the
    arm does not start (S is refused, the demo waits)."""
    wait_for(page, lambda: (snap := app.probe.snapshot()) is not None and snap.unseen is None,
             timeout_s)


def rotation(wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def drag_gizmo(page, app: ConsoleApp, cid: int, done: Callable[[], bool]) -> bool:
    """Grab one of the gizmo's arrows near its tip in this tab and pull along it, as an
    operator would, trying each arrow and grip point until done(); whether it was."""
    cam = app.server.get_clients()[cid].camera
    r_cam = rotation(cam.wxyz)
    f = VIEW["height"] / 2 / math.tan(cam.fov / 2)

    def pixel(point: np.ndarray) -> np.ndarray:  # OpenCV convention: z forward
        p = r_cam.T @ (point - np.asarray(cam.position))
        return np.array([VIEW["width"] / 2 + f * p[0] / p[2],
                         VIEW["height"] / 2 + f * p[1] / p[2]])

    g = app.scene.gizmo
    r_g = rotation(g.wxyz)
    centre = np.asarray(g.position)
    for axis_index in (1, 2, 0):
        axis = r_g[:, axis_index]
        for along in (0.9, 0.7, 1.0):
            a = pixel(centre + axis * GIZMO_SCALE * along)
            b = pixel(centre + axis * GIZMO_SCALE * (along + 0.4))
            page.mouse.move(*a)
            page.mouse.down()
            for k in range(1, 11):
                page.mouse.move(*(a + (b - a) * k / 10))
                page.wait_for_timeout(30)
            page.mouse.up()
            page.wait_for_timeout(300)
            if done():
                return True
    return False
