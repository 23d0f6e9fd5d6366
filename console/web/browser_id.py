"""Which browser a tab is in: a signed cookie set by the console's own page (issue 17).

viser 1.1.1 runs no page scripts of ours and keeps nothing in the browser, so a reload
is a new tab with a new client id. The console's guard (``console.web.viser_guard``)
adds one cookie to viser's page and reads it back from each WebSocket's handshake:

    <name>=<id>.<sig>    id: 128 random bits (hex), sig = HMAC-SHA256(secret, id)[:128 bits]

It is ``HttpOnly`` (no script in the page can read it), ``SameSite=Strict`` (no request
from another site carries it; the origin check refuses those WebSockets anyway), named
per port (cookies are shared by every port of a host), and signed with a secret that
lives only in this process's memory: a forged or old cookie is no browser and is
replaced at the next page load. What it grants is small on purpose: it never stands in
for the access token; it lets the operator whose tab held control get it back at once
after a reload (instead of waiting out the take-over time), and it keeps the key of that
browser's webcam or gamepad page the same across reloads (``web_key``).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from collections.abc import Iterable
from dataclasses import dataclass, field

COOKIE_PREFIX = "gesture_console_"
ID_HEX = 32
SIG_HEX = 32
MAX_COOKIE_HEADER = 8192  # longer Cookie headers are not read


@dataclass(frozen=True)
class BrowserIds:
    """The browser cookies of one console server (one port)."""

    port: int
    secret: bytes = field(default_factory=lambda: secrets.token_bytes(32), repr=False)

    @property
    def cookie_name(self) -> str:
        return f"{COOKIE_PREFIX}{self.port}"

    def _sign(self, text: str) -> str:
        return hmac.new(self.secret, text.encode(), hashlib.sha256).hexdigest()

    def new_cookie(self) -> str:
        """A new browser's cookie value."""
        browser = secrets.token_hex(ID_HEX // 2)
        return f"{browser}.{self._sign('browser:' + browser)[:SIG_HEX]}"

    def set_cookie(self, value: str) -> str:
        """The ``Set-Cookie`` header's value for a cookie value."""
        return f"{self.cookie_name}={value}; Path=/; HttpOnly; SameSite=Strict"

    def browser_of(self, cookie_headers: Iterable[str]) -> str | None:
        """The browser id that the request's ``Cookie`` headers prove, or None (none of
        ours, malformed, forged, or signed by another run of the console)."""
        for header in cookie_headers:
            if len(header) > MAX_COOKIE_HEADER:
                continue
            for part in header.split(";"):
                name, _, value = part.strip().partition("=")
                if name != self.cookie_name:
                    continue
                browser, _, sig = value.partition(".")
                if len(browser) != ID_HEX or len(sig) != SIG_HEX:
                    continue
                want = self._sign("browser:" + browser)[:SIG_HEX]
                if hmac.compare_digest(sig.encode(), want.encode()):
                    return browser
        return None

    def web_key(self, browser: str) -> str:
        """The key of this browser's webcam or gamepad page: the same across reloads,
        unguessable without the secret, and not the cookie itself (the key travels in a
        URL; the cookie never does)."""
        return self._sign("web-key:" + browser)[:16]
