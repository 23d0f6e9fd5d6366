"""viser's message buffers woken on their own event loop, whichever thread queues.

viser (1.1.1) queues a GUI or scene message from any thread (the console's UI thread draws
at 30 Hz) and then calls ``message_event.set()`` on an ``asyncio.Event`` right there, as
well as through ``call_soon_threadsafe``. ``asyncio.Event`` is not thread-safe: ``set``
walks the event's waiters while the loop's thread may be adding or removing one (a tab
connecting, reloading or leaving), and now and then it raised ``RuntimeError: deque mutated
during iteration`` in the middle of a draw (seen in CI, 2026-12-17: a draw lost, counted in
``ui_errors``). Here each buffer's event is a ``LoopEvent``: set from another thread, it is
set on its loop instead. viser's consumer only ever awaits the event (then clears it), and
viser already schedules the same ``set`` on the loop for every message, so nothing waits
longer than it did.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
from typing import Any

_installed = False


class LoopEvent(asyncio.Event):
    """An ``asyncio.Event`` of ``loop``'s that may be set from any thread."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        super().__init__()
        self._owner = loop

    def set(self) -> None:
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:  # no loop runs in this thread
            running = None
        if running is self._owner:
            super().set()
            return
        with contextlib.suppress(RuntimeError):  # the loop has closed: nobody left to wake
            self._owner.call_soon_threadsafe(super().set)


def install() -> None:
    """Give every viser message buffer made from now on a ``LoopEvent`` (once per process).
    RuntimeError on a viser whose buffer is not the one this was written for."""
    global _installed
    if _installed:
        return
    from viser.infra import _async_message_buffer as amb

    buffer = amb.AsyncMessageBuffer
    if not dataclasses.is_dataclass(buffer) or not {"event_loop", "message_event"} <= {
            f.name for f in dataclasses.fields(buffer)}:
        raise RuntimeError("viser's AsyncMessageBuffer is not the one the console knows "
                           "(event_loop, message_event); pin viser 1.1.1")
    real_init = buffer.__init__

    def init(self: Any, *args: Any, **kwargs: Any) -> None:
        real_init(self, *args, **kwargs)
        self.message_event = LoopEvent(self.event_loop)

    buffer.__init__ = init  # type: ignore[method-assign]
    _installed = True
