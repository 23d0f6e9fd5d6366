"""The vehicle's camera in a tab: the newest frame in the panel, with its age, or "no
camera"; optionally also behind the 3D view, full size (the operator swaps which is large).

The frame is the JPEG the control loop's snapshot carries, already checked whole. In the
console the panel holds an ``<iframe>`` whose worker draws the frames it takes on the
camera's own socket (``console.camera.server``: a page busy drawing the 3D view does not
hold them up); in the replay viewer each frame is an ``<img>`` of a base64 data URI
(viser's ``add_html`` runs no scripts and base64 needs no escaping). Nothing is decoded or
re-encoded for the panel either way.

Over the image, the overlay (``console.camera.overlay``): the commanded arm as a line
through its joints, and the target as a ring.
"""

from __future__ import annotations

import base64
import html
import io
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
from PIL import Image

from console.camera.frames import CameraFrame
from console.camera.overlay import CameraOverlay
from console.pipeline.controller import TickResult
from console.ui.alerts import set_content
from console.web.escape import md

if TYPE_CHECKING:
    from console.camera.server import TabCamera

AGE_EVERY_S = 0.25  # the age line is redrawn this often when no new frame comes
STALE_S = 1.0  # older than this, the frame is said to be old


class CameraView:
    def __init__(self, gui: viser.GuiApi,
                 set_background: Callable[[np.ndarray | None], Any] | None = None,
                 live: bool = True, overlay: CameraOverlay | None = None,
                 stream: TabCamera | None = None) -> None:
        self._set_background = set_background
        # With a stream, the frames go to the tab's iframe on the camera's own socket
        # (console.camera.server), which draws the arm over them as well; without one
        # (the replay viewer), each frame is sent through viser as an <img>.
        self._stream = stream
        self._iframe_size: tuple[int, int] | None = None
        self._live = live  # a replay's frames are as old as the recording: no age
        self._overlay = overlay
        self.folder = gui.add_folder("Camera")
        with self.folder:
            self.image = gui.add_html("")
            self.age = gui.add_markdown("No camera.")
            self.show_arm = gui.add_checkbox(
                "Commanded arm over it", overlay is not None, disabled=overlay is None,
                hint="the commanded arm (blue line) and the target (green ring), drawn "
                     "from the camera's pose in robot.toml")
            self.large = gui.add_checkbox("Camera large (behind the 3D view)", False,
                                          disabled=set_background is None)
        self.large.on_update(lambda _e: self._large_changed())
        self.show_arm.on_update(lambda _e: self._arm_changed())
        if stream is not None:  # a panel built anew (a switch) starts as its checkbox does
            stream.set_show_arm(bool(self.show_arm.value))
        self._overlay_note = ""
        self._shown_seq = -1
        self._counted_seq = -1
        self._age_at = 0.0
        self.frames_shown = 0
        # Each new frame's age when this tab was sent it as an <img> (no camera socket), the
        # newest thousand: bench camera reads them beside the browser's own.
        self.sent_ages_ms: list[float] = []

    def _large_changed(self) -> None:
        if not self.large.value and self._set_background is not None:
            self._set_background(None)
        self._redraw()

    def _arm_changed(self) -> None:
        if self._stream is not None:
            self._stream.set_show_arm(bool(self.show_arm.value))
        self._redraw()

    def _redraw(self) -> None:
        self._shown_seq = -1  # the next draw puts the frame where it now belongs

    def _arm_drawable(self, frame: CameraFrame, tick: TickResult | None) -> bool:
        """Whether the arm is drawn over this frame, and if the image does not fit the
        camera's model, why not (in the note)."""
        self._overlay_note = ""
        if self._overlay is None or tick is None or not self.show_arm.value:
            return False
        if not self._overlay.fits(frame.width, frame.height):
            c = self._overlay.camera
            self._overlay_note = (f"no arm drawn over it: the image is {frame.width}x"
                                  f"{frame.height}, robot.toml's camera {c.width}x{c.height}")
            return False
        return True

    def _over_image(self, frame: CameraFrame, tick: TickResult | None) -> str:
        """The SVG to lay over this frame ("" for none)."""
        if self._overlay is None or tick is None or not self._arm_drawable(frame, tick):
            return ""
        return self._overlay.svg(tick, frame.width, frame.height)

    def _show_img(self, frame: CameraFrame, tick: TickResult | None) -> None:
        data = base64.b64encode(frame.jpeg).decode("ascii")
        # data-stamp: when the image was taken (bench camera measures its way here).
        set_content(self.image, '<div style="position:relative;line-height:0">'
                                f'<img alt="camera" style="width:100%;height:auto" '
                                f'width="{int(frame.width)}" height="{int(frame.height)}" '
                                f'data-stamp="{float(frame.stamp_s):.6f}" '
                                f'src="data:image/jpeg;base64,{data}">'
                                f'{self._over_image(frame, tick)}</div>')

    def _show_stream(self, frame: CameraFrame, tick: TickResult | None) -> None:
        """The iframe, once for a frame size: the frames themselves go on its socket."""
        assert self._stream is not None
        self._arm_drawable(frame, tick)  # for the note: the socket draws the arm
        size = (int(frame.width), int(frame.height))
        if size == self._iframe_size:
            return
        self._iframe_size = size
        set_content(self.image, f'<iframe title="camera" src="{html.escape(self._stream.url)}"'
                                ' sandbox="allow-scripts allow-same-origin" '
                                f'style="display:block;width:100%;aspect-ratio:{size[0]}/'
                                f'{size[1]};border:0"></iframe>')

    def draw(self, frame: CameraFrame | None, status: str,
             tick: TickResult | None = None) -> None:
        now = time.monotonic()
        if frame is None:
            if self._shown_seq != 0:
                self._shown_seq = 0
                self._iframe_size = None
                set_content(self.image, "")
                set_content(self.age, md(status) if status else "No camera.")
            return
        if frame.seq != self._shown_seq:
            self._shown_seq = frame.seq
            if frame.seq != self._counted_seq:  # a redraw (a checkbox) is not a new frame
                self._counted_seq = frame.seq
                self.frames_shown += 1
                if self._stream is None:  # (the socket counts its own when it sends)
                    self.sent_ages_ms.append((time.time() - frame.stamp_s) * 1e3)
                    del self.sent_ages_ms[:-1000]
            if self._stream is not None:
                self._show_stream(frame, tick)
            else:
                self._show_img(frame, tick)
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
        text = f"**{text}: no new frame**" if age_s > STALE_S else text
        set_content(self.age, f"{text}; {self._overlay_note}" if self._overlay_note else text)
