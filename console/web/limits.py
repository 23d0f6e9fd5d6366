"""Rate limits for what clients send: a token bucket, and the sign-in limiter.

Token bucket: ``capacity`` tokens, refilled at ``rate_per_s``; each event takes one, and
an event finding the bucket empty is refused. Over any window of T seconds at most
``capacity + rate_per_s * T`` events pass, however fast they come.

Sign-in: wrong tokens are limited per connection and per address (a tab can open many
connections), each with a lockout that doubles with every further failure, from
``LOCKOUT_INIT_S`` to ``LOCKOUT_MAX_S``, so guessing a 12-character token is hopeless and
a flood of tries costs the console a dictionary look-up each.
"""

from __future__ import annotations

import hmac
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

FREE_TRIES = 3  # wrong tokens before the first lockout
LOCKOUT_INIT_S = 2.0
LOCKOUT_MAX_S = 300.0
MAX_ADDRESSES = 4096  # remembered addresses (the oldest lockouts are forgotten first)


@dataclass
class TokenBucket:
    capacity: float
    rate_per_s: float
    clock: Callable[[], float] = time.monotonic
    _tokens: float = field(init=False)
    _at: float = field(init=False)

    def __post_init__(self) -> None:
        if self.capacity < 1 or self.rate_per_s < 0:
            raise ValueError("a token bucket needs capacity >= 1 and rate >= 0")
        self._tokens = self.capacity
        self._at = self.clock()

    def take(self) -> bool:
        now = self.clock()
        self._tokens = min(self.capacity, self._tokens + (now - self._at) * self.rate_per_s)
        self._at = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


@dataclass
class _Failures:
    count: int = 0
    locked_until: float = 0.0

    def lockout_s(self) -> float:
        over = self.count - FREE_TRIES
        return 0.0 if over < 0 else min(LOCKOUT_MAX_S, LOCKOUT_INIT_S * 2.0 ** over)


@dataclass
class SignInLimiter:
    """Whether a sign-in try may be judged now; failures lock the connection and the
    address out for longer each time."""

    clock: Callable[[], float] = time.monotonic
    _by_connection: dict[int, _Failures] = field(default_factory=dict)
    _by_address: dict[str, _Failures] = field(default_factory=dict)
    refused: int = 0  # tries not judged (locked out)

    def wait_s(self, connection: int | None, address: str) -> float:
        """0 if a try may be judged now, else how long the caller is locked out
        (``connection`` None: a try judged by its address alone, a page's key say)."""
        now = self.clock()
        by_connection = self._by_connection.get(connection) if connection is not None \
            else None
        waits = [f.locked_until - now for f in (by_connection,
                                                 self._by_address.get(address)) if f]
        wait = max([0.0, *waits])
        if wait > 0:
            self.refused += 1
        return wait

    def failed(self, connection: int | None, address: str) -> float:
        """Record a wrong token; the lockout that now applies (s)."""
        now = self.clock()
        if address not in self._by_address and len(self._by_address) >= MAX_ADDRESSES:
            oldest = min(self._by_address, key=lambda a: self._by_address[a].locked_until)
            del self._by_address[oldest]
        lockout = 0.0
        tables: list[tuple[dict[Any, Any], Any]] = [(self._by_address, address)]
        if connection is not None:
            tables.insert(0, (self._by_connection, connection))
        for table, key in tables:
            f = table.setdefault(key, _Failures())
            f.count += 1
            f.locked_until = now + f.lockout_s()
            lockout = max(lockout, f.lockout_s())
        return lockout

    def succeeded(self, connection: int) -> None:
        """A right token: the connection's record goes (the address keeps its own)."""
        self._by_connection.pop(connection, None)

    def forget(self, connection: int) -> None:
        self._by_connection.pop(connection, None)


def key_matches(key: str, keys: Iterable[str]) -> bool:
    """Whether ``key`` is one of ``keys``, compared in constant time (each of them)."""
    given = key.encode()
    found = False
    for k in keys:
        found |= hmac.compare_digest(given, k.encode())
    return found


@dataclass(frozen=True)
class KeyVerdict:
    right: bool  # the key is right and may be used
    locked_out: bool  # not judged: the address is locked out (for ``wait_s``)
    wait_s: float  # the lockout in force now (s), 0 when none


class KeyTries:
    """The keys web pages carry (to the camera, the watch socket, the webcam and gamepad
    pages), judged as sign-in tries are: per address, ``FREE_TRIES`` wrong keys, then a
    lockout doubling from ``LOCKOUT_INIT_S`` to ``LOCKOUT_MAX_S``. While an address is
    locked out its keys are not judged at all, right or wrong: a guesser learns nothing
    (each key is 96 random bits or more besides). Thread-safe."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._limiter = SignInLimiter(clock)
        self._lock = threading.Lock()
        self.wrong = 0  # wrong keys judged
        self.locked_out = 0  # tries not judged

    def locked_out_s(self, address: str) -> float:
        """How long the address is locked out now (0: it may try), without a try."""
        with self._lock:
            wait = self._limiter.wait_s(None, address)
            if wait > 0:
                self.locked_out += 1
            return wait

    def judge(self, address: str, right: Callable[[], bool]) -> KeyVerdict:
        with self._lock:
            wait = self._limiter.wait_s(None, address)
            if wait > 0:
                self.locked_out += 1
                return KeyVerdict(False, True, wait)
        if right():
            return KeyVerdict(True, False, 0.0)
        with self._lock:
            self.wrong += 1
            return KeyVerdict(False, False, self._limiter.failed(None, address))
