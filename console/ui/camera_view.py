"""The vehicle's camera in a tab: the newest frame in the panel, with its age, or "no
camera"; optionally also behind the 3D view, full size (the operator swaps which is large).

The frame is the JPEG the control loop's snapshot carries, already checked whole; the
panel shows it as an ``<img>`` of a base64 data URI (viser's ``add_html`` runs no scripts
and base64 needs no escaping), so nothing is decoded or re-encoded for the panel.
"""

from __future__ import annotations

import base64
import io
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import viser
from PIL import Image

from console.links.camera import CameraFrame
from console.ui.alerts import set_content
from console.web.escape import md

AGE_EVERY_S = 0.25  # the age line is redrawn this often when no new frame comes
STALE_S = 1.0  # older than this, the frame is said to be old


class CameraView:
    def __init__(self, gui: viser.GuiApi,
                 set_background: Callable[[np.ndarray | None], Any] | None = None,
                 live: bool = True) -> None:
        self._set_background = set_background
        self._live = live  # a replay's frames are as old as the recording: no age
        self.folder = gui.add_folder("Camera")
        with self.folder:
            self.image = gui.add_html("")
            self.age = gui.add_markdown("No camera.")
            self.large = gui.add_checkbox("Camera large (behind the 3D view)", False,
                                          disabled=set_background is None)
        self.large.on_update(lambda _e: self._large_changed())
        self._shown_seq = -1
        self._age_at = 0.0
        self.frames_shown = 0
        # Each new frame's age when this tab was sent it (render to UI process), the
        # newest thousand: bench camera reads them beside the browser's own.
        self.sent_ages_ms: list[float] = []

    def _large_changed(self) -> None:
        if not self.large.value and self._set_background is not None:
            self._set_background(None)
        self._shown_seq = -1  # the next draw puts the frame where it now belongs

    def draw(self, frame: CameraFrame | None, status: str) -> None:
        now = time.monotonic()
        if frame is None:
            if self._shown_seq != 0:
                self._shown_seq = 0
                set_content(self.image, "")
                set_content(self.age, md(status) if status else "No camera.")
            return
        if frame.seq != self._shown_seq:
            self._shown_seq = frame.seq
            self.frames_shown += 1
            self.sent_ages_ms.append((time.time() - frame.stamp_s) * 1e3)
            del self.sent_ages_ms[:-1000]
            data = base64.b64encode(frame.jpeg).decode("ascii")
            # data-stamp: when the image was taken (bench camera measures its way here).
            set_content(self.image, f'<img alt="camera" style="width:100%" '
                                    f'width="{int(frame.width)}" height="{int(frame.height)}" '
                                    f'data-stamp="{float(frame.stamp_s):.6f}" '
                                    f'src="data:image/jpeg;base64,{data}">')
            if self.large.value and self._set_background is not None:
                rgb = np.asarray(Image.open(io.BytesIO(frame.jpeg)).convert("RGB"))
                self._set_background(rgb)
        if frame.seq == self._shown_seq and now < self._age_at:
            return
        self._age_at = now + AGE_EVERY_S
        if not self._live:
            taken = time.strftime("%H:%M:%S", time.localtime(frame.stamp_s))
            set_content(self.age, f"Camera: {frame.width}x{frame.height}, taken {taken}")
            return
        age_s = max(0.0, time.time() - frame.stamp_s)
        text = f"Camera: {frame.width}x{frame.height}, {age_s * 1e3:.0f} ms old"
        set_content(self.age, f"**{text}: no new frame**" if age_s > STALE_S else text)
