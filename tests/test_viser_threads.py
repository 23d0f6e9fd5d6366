"""viser's message buffers woken on their own loop (console/web/viser_threads.py)."""

from __future__ import annotations

import asyncio
import contextlib
import sys
import threading
import time

import pytest

from console.web.viser_threads import LoopEvent

# viser servers on 127.0.0.1.
pytestmark = pytest.mark.socket


def hammer(event: asyncio.Event, loop: asyncio.AbstractEventLoop, seconds: float) -> list:
    """Tasks on ``loop`` that keep adding and dropping waiters on ``event`` (tabs coming
    and going), while this thread sets it as fast as it can (a UI thread drawing); the
    errors the setting thread met."""
    stop = threading.Event()

    async def waiter() -> None:
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(event.wait(), 0.0005)
            event.clear()

    async def main() -> None:
        await asyncio.gather(*(waiter() for _ in range(200)))

    runner = threading.Thread(target=loop.run_until_complete, args=(main(),))
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # the threads interleave as often as they can
    runner.start()
    errors = []
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                event.set()
            except RuntimeError as exc:  # "deque mutated during iteration"
                errors.append(exc)
    finally:
        stop.set()
        runner.join(timeout=5)
        sys.setswitchinterval(switch)
    return errors


def test_set_from_another_thread_never_walks_the_waiters_under_the_loop():
    loop = asyncio.new_event_loop()
    try:
        assert hammer(LoopEvent(loop), loop, 1.0) == []
    finally:
        loop.close()


def test_set_from_another_thread_wakes_the_waiter_on_its_loop():
    loop = asyncio.new_event_loop()
    event = LoopEvent(loop)
    woke = threading.Event()

    async def wait() -> None:
        await event.wait()
        woke.set()

    runner = threading.Thread(target=loop.run_until_complete, args=(wait(),))
    runner.start()
    time.sleep(0.1)
    event.set()
    assert woke.wait(2)
    runner.join(timeout=2)
    loop.close()
    event.set()  # a closed loop: nothing to wake, no error


def test_every_viser_buffer_gets_one_once_installed():
    from viser.infra._async_message_buffer import AsyncMessageBuffer

    from console.web import viser_guard

    viser_guard.install()
    loop = asyncio.new_event_loop()
    try:
        buffer = AsyncMessageBuffer(loop, persistent_messages=False)
        assert isinstance(buffer.message_event, LoopEvent)
    finally:
        loop.close()
