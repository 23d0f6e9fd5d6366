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

import time
from collections.abc import Callable
from dataclasses import dataclass, field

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

    def wait_s(self, connection: int, address: str) -> float:
        """0 if a try may be judged now, else how long the caller is locked out."""
        now = self.clock()
        waits = [f.locked_until - now for f in (self._by_connection.get(connection),
                                                 self._by_address.get(address)) if f]
        wait = max([0.0, *waits])
        if wait > 0:
            self.refused += 1
        return wait

    def failed(self, connection: int, address: str) -> float:
        """Record a wrong token; the lockout that now applies (s)."""
        now = self.clock()
        if address not in self._by_address and len(self._by_address) >= MAX_ADDRESSES:
            oldest = min(self._by_address, key=lambda a: self._by_address[a].locked_until)
            del self._by_address[oldest]
        lockout = 0.0
        for table, key in ((self._by_connection, connection), (self._by_address, address)):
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
