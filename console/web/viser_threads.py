"""viser's message buffers woken on their own event loop, whichever thread queues.

viser (1.1.1) queues a GUI or scene message from any thread (the console's UI thread draws
at 30 Hz) and then calls ``message_event.set()`` on an ``asyncio.Event`` right there, as
well as through ``call_soon_threadsafe`` (in an ``atomic()`` block, once, at its end).
``asyncio.Event`` is not thread-safe: ``set`` walks the event's waiters while the loop's
thread may be adding or removing one (a tab connecting, reloading or leaving), and now and
then it raised ``RuntimeError: deque mutated during iteration`` in the middle of a draw
(seen in CI, 2026-12-17: a draw lost, counted in ``ui_errors``). Here each buffer's event is
a ``LoopEvent``, whose ``set`` from another thread does nothing: the ``set`` viser schedules
on the loop for the same message wakes the consumer there (viser's consumer only awaits the
event, then clears it; nothing reads ``is_set``).

Not scheduling a ``set`` of its own matters: the first version of this did, one
``call_soon_threadsafe`` per message, even inside a draw's ``atomic()`` block where viser
schedules none; each is a write to the loop's wake-up socket, so a release and re-take of
the interpreter lock, and with one other busy Python thread a draw of the arm
(``ViserUrdf.update_cfg``) took 52 ms at the median instead of 12 (README, *The vehicle's
camera*).
"""

from __future__ import annotations

import asyncio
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
            on_loop = asyncio.get_running_loop() is self._owner
        except RuntimeError:  # no loop runs in this thread
            on_loop = False
        if on_loop:
            super().set()
        # From another thread: nothing. viser schedules this same set() on the loop for
        # every message it queues (at the end of an atomic() block for those in it).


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
