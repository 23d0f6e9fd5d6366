"""Injected network faults for the simulated arm: latency, jitter, loss and a stall.

A ``DelayLine`` holds each message for ``latency + U(0, jitter)`` seconds and drops a
fraction ``loss`` of them at random. Messages leave in the order they came (a tether's TCP
stream does not reorder; it delays), so a late message holds back the ones after it:

    due_k = max(due_(k-1), t_k + latency + U(0, jitter))

A ``Stall`` is a window in which the arm's driver is frozen: it neither applies commands
nor publishes states.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


class DelayLine(Generic[T]):
    def __init__(self, latency_s: float = 0.0, jitter_s: float = 0.0, loss: float = 0.0,
                 rng: random.Random | None = None) -> None:
        if latency_s < 0 or jitter_s < 0:
            raise ValueError("latency and jitter must be >= 0")
        if not 0.0 <= loss < 1.0:
            raise ValueError("loss is a fraction in [0, 1)")
        self.latency_s = latency_s
        self.jitter_s = jitter_s
        self.loss = loss
        self._rng = rng or random.Random()
        self._queue: deque[tuple[float, T]] = deque()
        self._last_due = float("-inf")
        self.passed = 0
        self.dropped = 0

    def push(self, item: T, now_s: float) -> bool:
        """Take one message; False when the injected loss dropped it."""
        if self.loss and self._rng.random() < self.loss:
            self.dropped += 1
            return False
        due = now_s + self.latency_s + (self._rng.uniform(0.0, self.jitter_s)
                                        if self.jitter_s else 0.0)
        self._last_due = max(self._last_due, due)
        self._queue.append((self._last_due, item))
        return True

    def due(self, now_s: float) -> list[T]:
        """The messages whose time has come, oldest first."""
        out: list[T] = []
        while self._queue and self._queue[0][0] <= now_s:
            out.append(self._queue.popleft()[1])
        self.passed += len(out)
        return out

    def clear(self) -> int:
        """Lose everything in flight (a stalled driver); returns how many."""
        n = len(self._queue)
        self._queue.clear()
        self.dropped += n
        return n

    def __len__(self) -> int:
        return len(self._queue)


@dataclass(frozen=True)
class Stall:
    after_s: float  # from the arm's start
    for_s: float

    def active(self, elapsed_s: float) -> bool:
        return self.after_s <= elapsed_s < self.after_s + self.for_s
