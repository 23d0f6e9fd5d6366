"""The target gizmo as the arm's input: the tab in control drags it, the loop's gizmo
input follows it (``inbox.GizmoTarget``); a drag from any other tab is put back."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from console.runtime import inbox


def put(handle: Any, pose: pin.SE3) -> None:
    """Show a transform control at a pose."""
    q = pin.Quaternion(pose.rotation)
    handle.position = pose.translation
    handle.wxyz = (q.w, q.x, q.y, q.z)


def pose_of(handle: Any) -> pin.SE3:
    w, x, y, z = (float(v) for v in handle.wxyz)
    rotation = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    return pin.SE3(rotation, np.array(handle.position, dtype=float))


class GizmoDrive:
    """``post``: the loop's inbox; ``may_drive(client_id)``: the tab is in control."""

    def __init__(self, handle: Any, target: pin.SE3, post: Callable[[object], str | None],
                 may_drive: Callable[[int], bool]) -> None:
        self._handle = handle
        self._post = post
        self._may_drive = may_drive
        self.target = target.copy()
        self.dragging = False
        self.ignored_moves = 0  # drags from tabs not in control, put back
        handle.on_update(self._moved)

    def move(self, pose: pin.SE3) -> None:
        """Put the gizmo there, as if the operator had dragged it."""
        put(self._handle, pose)
        self._drive(pose)

    def _drive(self, pose: pin.SE3) -> None:
        self.target = pose.copy()
        self._post(inbox.GizmoTarget.of(pose.rotation, pose.translation))

    def _moved(self, event: Any) -> None:
        if event.client_id is not None and not self._may_drive(event.client_id):
            self.ignored_moves += 1
            self.dragging = False
            self.move(self.target)
            return
        self.dragging = event.phase != "end"
        self._drive(pose_of(self._handle))
