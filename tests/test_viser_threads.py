"""viser's message buffers woken on their own loop (console/web/viser_threads.py)."""

from __future__ import annotations

import asyncio
import contextlib
import sys
import threading
import time

from console.web.viser_threads import LoopEvent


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


class CountingLoop(asyncio.SelectorEventLoop):
    """A loop that counts the callbacks other threads schedule on it (each one a write to
    its wake-up socket: a release and re-take of the interpreter lock)."""

    def __init__(self) -> None:
        super().__init__()
        self.scheduled = 0

    def call_soon_threadsafe(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        self.scheduled += 1
        return super().call_soon_threadsafe(*args, **kwargs)


def consumer(buffer, loop: asyncio.AbstractEventLoop):
    """viser's own consumer of ``buffer`` on ``loop`` (in a thread): the windows it got."""
    windows: list = []
    ready = threading.Event()

    async def consume() -> None:
        generator = buffer.window_generator(client_id=1)
        ready.set()
        async for window in generator:
            windows.append(list(window))

    runner = threading.Thread(target=lambda: loop.run_until_complete(consume()), daemon=True)
    runner.start()
    assert ready.wait(2)
    time.sleep(0.1)  # parked on the event
    return windows, runner


def position(i: int):
    from viser._messages import SetPositionMessage

    return SetPositionMessage(name=f"/link{i}", position=(0.0, 0.0, float(i)))


def test_a_message_queued_from_another_thread_reaches_visers_consumer_and_wakes_it_once():
    """What the console's UI thread does at every draw: messages queued from a thread that
    is not the loop's, one by one and in an atomic() block, reach viser's consumer on the
    loop; the block wakes the loop once, not once a message (each wake costs the queuing
    thread the interpreter lock: with one other busy thread a draw of the arm took four
    times as long)."""
    from viser.infra._async_message_buffer import AsyncMessageBuffer

    from console.web import viser_guard

    viser_guard.install()
    loop = CountingLoop()
    buffer = AsyncMessageBuffer(loop, persistent_messages=False)
    windows, runner = consumer(buffer, loop)
    try:
        buffer.push(position(0))  # outside a block: viser wakes the loop for it
        deadline = time.monotonic() + 2
        while not any(m.name == "/link0" for w in windows for m in w):
            assert time.monotonic() < deadline, "a message queued alone never arrived"
            time.sleep(0.01)
        before = loop.scheduled
        buffer.atomic_start()
        for i in range(1, 51):
            buffer.push(position(i))
        buffer.atomic_end()
        assert loop.scheduled - before == 1  # the block's end, no more
        deadline = time.monotonic() + 2
        while sum(m.name != "/link0" for w in windows for m in w) < 50:
            assert time.monotonic() < deadline, "the atomic block's messages never arrived"
            time.sleep(0.01)
    finally:
        buffer.set_done()
        runner.join(timeout=2)
        loop.close()
    LoopEvent(loop).set()  # a closed loop: nothing to wake, no error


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
