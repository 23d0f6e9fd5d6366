"""Stopping on SIGTERM as on Ctrl-C.

systemd and ``docker stop`` end a program with SIGTERM, which Python does not turn into
an exception: without this the console would die where it stands, its recording without
the summary that MCAP readers look for. ``stop_on_terminate`` makes the first SIGTERM
raise KeyboardInterrupt in the main thread, so the same ``finally`` blocks that run on
Ctrl-C close the loop, the link and the recording; a second signal during that clean-up
is ignored rather than cutting it short.

The request is also kept (``stop_requested``), and the console's waiting loops look at it:
an interrupt that lands where some library swallows it (seen once under load, during a
browser console's start) must not leave a console running with SIGTERM ignored.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

_REQUESTED = threading.Event()


def stop_requested() -> bool:
    """A SIGTERM or SIGINT has come (whether or not its KeyboardInterrupt got through)."""
    return _REQUESTED.is_set()


def raise_if_stop_requested() -> None:
    """KeyboardInterrupt if a stop was asked for: for the loops that wait for the end."""
    if _REQUESTED.is_set():
        raise KeyboardInterrupt("stop requested")


@contextmanager
def stop_on_terminate() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers belong to the main thread
        return

    def interrupt(signum: int, _frame: FrameType | None) -> None:
        _REQUESTED.set()
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    _REQUESTED.clear()  # a new run (in-process: the tests) starts with no stop asked
    before = signal.signal(signal.SIGTERM, interrupt)
    before_int = signal.signal(signal.SIGINT, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)
        signal.signal(signal.SIGINT, before_int)
