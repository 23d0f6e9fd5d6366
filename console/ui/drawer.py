"""The UI thread: the newest snapshot drawn at 30 Hz in the scene and every tab's panels.

It only reads snapshots, so neither drawing nor viser's work can delay a tick. Between
draws it sends each new camera frame at once (the pilot works from it). Each pass first
lets the supervisor watch the loop and the tabs redraw a take-over countdown. A drawing
failure is counted and logged, and the thread goes on: a bug must not leave a dead page.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from typing import Any

from console.camera.relay import CameraRelay
from console.runtime.loop import Snapshot
from console.ui.alerts import set_content
from console.ui.supervisor import Supervisor
from console.ui.tab_registry import TabRegistry
from console.ui.tabs import shown_stamp
from console.web.escape import md

log = logging.getLogger("console.ui")
CAMERA_POLL_S = 0.005  # between draws, how often the UI looks for a new camera frame
UI_ERRORS_LOGGED = 5  # a drawing failure repeating at 30 Hz is logged this often, then counted


class Drawer:
    def __init__(self, supervisor: Supervisor, tabs: TabRegistry, camera: CameraRelay | None,
                 lock: Any, rate_hz: float, show_link_status: bool) -> None:
        self._supervisor = supervisor
        self._tabs = tabs
        self._camera = camera
        self._lock = lock
        self._period_s = 1.0 / rate_hz
        self._show_link_status = show_link_status  # not for the plain embedded servo arm
        self.draw_count = 0
        self.drawn_tick_s = -1.0  # the loop time of the newest snapshot drawn
        self.ui_errors = 0  # drawing failures caught and gone on from
        self._camera_seq = -1  # the newest camera frame every tab has been sent
        self._camera_down_said = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ui", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _failed(self, what: str, exc: Exception) -> None:
        self.ui_errors += 1
        if self.ui_errors <= UI_ERRORS_LOGGED:
            log.exception("the UI thread failed %s (it goes on): %s", what, exc)

    def _run(self) -> None:
        next_t = time.perf_counter()
        while not self._stop.is_set():
            try:
                with self._lock:
                    self._supervisor.watch()
                    self._draw()
                    self._tabs.show_countdown()
            except Exception as exc:  # a drawing bug must not leave a dead page
                self._failed("drawing", exc)
            next_t += self._period_s
            delay = next_t - time.perf_counter()
            if delay <= 0:
                next_t = time.perf_counter()
            while delay > 0:
                # Between draws a new camera frame goes out at once, not up to a draw
                # (33 ms) later.
                time.sleep(min(delay, CAMERA_POLL_S))
                self._draw_new_camera_frame()
                delay = next_t - time.perf_counter()

    def _camera_checked(self, snap: Snapshot | None) -> Snapshot | None:
        """The snapshot, with no camera frame (and why) when the relay that sends the
        frames to the tabs is gone: a tab never shows a frozen frame as live."""
        if snap is None or self._camera is None:
            return snap
        reason = self._camera.down()
        if reason is None:
            return snap
        if not self._camera_down_said:
            self._camera_down_said = True
            log.error("%s: no camera in the tabs", reason)
        return dataclasses.replace(snap, camera=None, camera_status=reason)

    def _draw_new_camera_frame(self) -> None:
        try:
            with self._lock:
                snap = self._camera_checked(self._supervisor.session.loop.snapshot())
                if snap is None or snap.camera is None or snap.camera.seq == self._camera_seq:
                    return
                for console in self._tabs:
                    console.panel.camera_view.draw(snap.camera, snap.camera_status, snap.tick)
                self._camera_seq = snap.camera.seq
        except Exception as exc:  # as for a draw: counted, logged, the UI thread goes on
            self._failed("drawing the camera", exc)

    def _draw(self) -> None:
        """Draw the newest snapshot in the scene and every tab's panels."""
        session = self._supervisor.session
        snap = self._camera_checked(session.loop.snapshot())
        if snap is None:
            return
        measured = snap.measured.position if snap.measured is not None else None
        p = snap.params
        # Red from a quarter of the way into the slow-down distance.
        too_close_m = p.collision_stop_distance_m + 0.25 * (
            p.collision_slow_distance_m - p.collision_stop_distance_m)
        dragging = session.gizmo is not None and session.gizmo.dragging
        session.scene.draw(snap.tick, measured, p.lock_radius_m, dragging, too_close_m)
        link_said = snap.link_status if self._show_link_status else ""
        stamp = shown_stamp(snap)
        for console in self._tabs:
            console.panel.input_status = snap.input_status  # escaped by the panel
            console.panel.link_status = link_said
            console.panel.draw(snap)
            console.trial_panel.draw(snap.trial)
            set_content(console.shown, stamp)  # after the rest: what the tab now shows
        session.loop.drawn()
        self._camera_seq = snap.camera.seq if snap.camera is not None else -1
        session.scene.draw_trial(snap.trial)
        if self._supervisor.loop_down is None:
            self._keep_finished_trial(snap)
        self.draw_count += 1
        self.drawn_tick_s = snap.tick.time_s

    def _keep_finished_trial(self, snap: Snapshot) -> None:
        """Start the command line's trial once the arm runs; keep each trial once, when it
        ends."""
        try:
            record = self._supervisor.session.trials.observe(snap)
        except OSError as exc:
            self._tabs.trial_not_kept(md(exc))
            return
        if record is not None:
            self._tabs.trial_recorded(record)
