"""SIGTERM as Ctrl-C, and a stop request that outlives a swallowed interrupt."""

from __future__ import annotations

import contextlib
import os
import signal
import threading

import pytest

from console.runtime import signals


@pytest.fixture(autouse=True)
def _no_stop_left_over():
    yield
    signals._REQUESTED.clear()  # the flag is the process's: leave none for later tests


def _sigterm_to_self() -> None:
    """SIGTERM to this process, its handler run before this returns (in the main thread)."""
    os.kill(os.getpid(), signal.SIGTERM)
    # (the handler runs at the next bytecode boundary of the main thread)
    for _ in range(1000):
        pass


def test_sigterm_raises_keyboard_interrupt_and_is_kept():
    with signals.stop_on_terminate():
        assert not signals.stop_requested()
        with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
            _sigterm_to_self()
        assert signals.stop_requested()


def test_an_interrupt_swallowed_on_its_way_still_stops_the_waiting_loop():
    """A library that catches BaseException where the signal lands: the console must not
    run on with SIGTERM ignored; its waiting loop raises at its next look."""
    with signals.stop_on_terminate():
        with contextlib.suppress(BaseException):  # what such a library does
            _sigterm_to_self()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN  # a second one is ignored
        with pytest.raises(KeyboardInterrupt):
            signals.raise_if_stop_requested()


def test_a_new_run_starts_with_no_stop_asked():
    signals._REQUESTED.set()
    with signals.stop_on_terminate():
        assert not signals.stop_requested()
        signals.raise_if_stop_requested()  # nothing raised


def test_outside_the_main_thread_nothing_is_installed():
    seen: list[object] = []

    def run() -> None:
        with signals.stop_on_terminate():
            seen.append(signal.getsignal(signal.SIGTERM))

    before = signal.getsignal(signal.SIGTERM)
    t = threading.Thread(target=run)
    t.start()
    t.join()
    assert seen == [before]
