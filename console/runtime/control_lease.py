"""Who is in control: exactly one browser tab at a time (issue 8).

The first authenticated tab to connect while nobody holds control gets it. Another tab can
take control only when the holder has released it, or has been disconnected for longer
than ``takeover_after_s`` (a dropped laptop must not leave the arm without an operator for
ever, and a flaky tab must not lose it to the first bystander). Every hand-over is an
event with its cause, for everyone to see and for the recording. Emergency stop is not
governed here: every authenticated tab may always press it.

The same operator reloading their tab is not a bystander: a tab of the browser whose tab
held control (``console.web.browser_id``) gets it back as soon as it has signed in, while
the holder's tab is gone and nobody else has taken over ("resumed"). A tab of another
browser, or one without the console's cookie, waits out the take-over time as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field

TAKEOVER_AFTER_S = 10.0


@dataclass(frozen=True)
class HandOver:
    time_s: float
    before: int | None  # client ids; None: nobody
    after: int | None
    cause: str  # "first", "released", "taken", "taken_after_disconnect", "resumed"

    def describe(self, name: dict[int, str] | None = None) -> str:
        def who(c: int | None) -> str:
            return "nobody" if c is None else (name or {}).get(c, f"tab {c}")

        return f"control: {who(self.before)} -> {who(self.after)} ({self.cause.replace('_', ' ')})"


@dataclass
class ControlLease:
    takeover_after_s: float = TAKEOVER_AFTER_S
    holder: int | None = None
    _connected: set[int] = field(default_factory=set)
    _browsers: dict[int, str] = field(default_factory=dict)  # connected tabs' browsers
    _holder_browser: str | None = None
    _gone_at: float | None = None  # when the holder disconnected
    events: list[HandOver] = field(default_factory=list)

    def _hand(self, now_s: float, to: int | None, cause: str) -> HandOver:
        ev = HandOver(now_s, self.holder, to, cause)
        self.holder = to
        self._holder_browser = self._browsers.get(to) if to is not None else None
        self._gone_at = None
        self.events.append(ev)
        return ev

    def connect(self, client: int, now_s: float, browser: str | None = None) -> HandOver | None:
        """An authenticated tab arrived (in ``browser``, if known); it gets control if
        nobody has it, or if it is the holder's browser and the holder's tab is gone."""
        self._connected.add(client)
        if browser is not None:
            self._browsers[client] = browser
        if self.holder is None:
            return self._hand(now_s, client, "first")
        if client == self.holder:
            self._gone_at = None
        elif self._same_operator(client):
            return self._hand(now_s, client, "resumed")
        return None

    def disconnect(self, client: int, now_s: float) -> HandOver | None:
        """A tab went away. If it held control and another tab of its browser is open
        (a reload whose new tab arrived first), control goes there; the hand-over, or None."""
        self._connected.discard(client)
        self._browsers.pop(client, None)
        if client != self.holder:
            return None
        self._gone_at = now_s
        same = [c for c in self._connected if self._same_operator(c)]
        return self._hand(now_s, max(same), "resumed") if same else None

    def _same_operator(self, client: int) -> bool:
        """Whether a connected tab is in the browser of a holder whose tab is gone. (Such a
        tab is handed control the moment it connects or the holder's tab goes, so it never
        waits to take it.)"""
        return self._gone_at is not None and self._holder_browser is not None \
            and self._browsers.get(client) == self._holder_browser

    def release(self, client: int, now_s: float) -> HandOver | None:
        if client != self.holder:
            return None
        return self._hand(now_s, None, "released")

    def why_not(self, client: int, now_s: float) -> str | None:
        """None if this tab may take control now, else the reason it may not."""
        if client not in self._connected:
            return "this tab is not signed in"
        if self.holder is None or self.holder == client:
            return None
        if self._gone_at is not None:
            left = self.takeover_after_s - (now_s - self._gone_at)
            if left <= 0:
                return None
            return f"the operator in control disconnected; you can take over in {left:.0f} s"
        return "another tab is in control: ask them to release it"

    def takeover_in(self, now_s: float) -> float | None:
        """Seconds until another tab may take over from a holder whose tab is gone (0 once
        it may); None while the holder is connected, or nobody holds control."""
        if self.holder is None or self._gone_at is None:
            return None
        return max(0.0, self.takeover_after_s - (now_s - self._gone_at))

    def take(self, client: int, now_s: float) -> HandOver | None:
        """Take control if allowed (see ``why_not``); the hand-over, or None."""
        if self.why_not(client, now_s) is not None or self.holder == client:
            return None
        if self.holder is None:
            return self._hand(now_s, client, "taken")
        return self._hand(now_s, client, "taken_after_disconnect")

    def is_holder(self, client: int) -> bool:
        return self.holder == client
