"""Who may talk to the console: the token a tab gives before any control appears.

viser's guard (``console.web.viser_guard``) asks ``SignIn.allow`` about every message,
on viser's event loop: a tab that has not given the token may send only its camera
(viser counts a tab as connected from its first camera message) and its own sign-in
form's updates. Tries are judged on the event loop too, and rate-limited per tab and per
address (``console.web.limits``): a flood costs a look-up each and queues no work; only a
right token starts building the tab's panel, in a worker thread.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import viser

from console.ui.alerts import set_content
from console.web.limits import SignInLimiter

log = logging.getLogger("console.ui")
SIGNED_OUT_MESSAGES = frozenset({"ViewerCameraMessage", "GuiUpdateMessage"})


@dataclass
class SignInPrompt:
    """A signed-out tab's sign-in form."""

    note: Any
    field: Any
    button: Any

    @property
    def uuids(self) -> frozenset[str]:
        return frozenset(h._impl.uuid for h in (self.note, self.field, self.button))


class SignIn:
    """The tabs that have signed in, and the forms of those that have not.

    ``address_of(client_id)``: the remote address of a live connection (the guard's);
    ``signed_in(client)``: called, in a worker thread under ``lock``, once a tab is in.
    """

    def __init__(self, token: str | None, address_of: Callable[[int], str],
                 signed_in: Callable[[viser.ClientHandle], None], lock: Any) -> None:
        self.token = token
        self._address_of = address_of
        self._signed_in = signed_in
        self._lock = lock
        self.prompts: dict[int, SignInPrompt] = {}
        self.signed: set[int] = set()  # tabs that gave the token (or needed none)
        self._addresses: dict[int, str] = {}  # each tab's remote address, from its connect
        self.limits = SignInLimiter()
        self.failures = 0

    def allow(self, client_id: int, message: Any) -> bool:
        if self.token is None or client_id in self.signed:
            return True
        if type(message).__name__ not in SIGNED_OUT_MESSAGES:
            return False
        prompt = self.prompts.get(client_id)
        uuid = getattr(message, "uuid", None)
        return uuid is None or (prompt is not None and uuid in prompt.uuids)

    def connected(self, client: viser.ClientHandle) -> None:
        # The address now, while the connection is live: a try judged after it closed is
        # still the same address's.
        self._addresses[client.client_id] = self._address_of(client.client_id)
        with self._lock:
            if self.token is None:
                self.signed.add(client.client_id)
                self._signed_in(client)
                return
            gui = client.gui
            note = gui.add_markdown("**Access token** (printed where the console started): "
                                    "until then you see the scene only.")
            token_field = gui.add_text("Access token", initial_value="")
            enter = gui.add_button("Sign in")
            self.prompts[client.client_id] = SignInPrompt(note, token_field, enter)
            enter.on_click(self._clicked)

    def disconnected(self, client_id: int) -> None:
        self.prompts.pop(client_id, None)
        self.signed.discard(client_id)
        self._addresses.pop(client_id, None)
        self.limits.forget(client_id)

    async def _clicked(self, event: viser.GuiEvent) -> None:
        """Judge a sign-in try, on viser's event loop."""
        cid, client = event.client_id, event.client
        if cid is None or client is None:  # not from a tab
            return
        prompt = self.prompts.get(cid)
        if cid in self.signed or prompt is None or self.token is None:
            return
        address = self._addresses.get(cid) or self._address_of(cid)
        wait = self.limits.wait_s(cid, address)
        if wait > 0:
            set_content(prompt.note, f"**Too many wrong tokens:** try again in {wait:.0f} s.")
            return
        if not hmac.compare_digest(str(prompt.field.value).strip().encode(),
                                   self.token.encode()):
            lockout = self.limits.failed(cid, address)
            self.failures += 1
            log.warning("wrong access token from %s (tab %d)%s", address, cid,
                        f"; locked out for {lockout:.0f} s" if lockout else "")
            set_content(prompt.note, "**Wrong token.** The scene stays read-only."
                        + (f" Next try in {lockout:.0f} s." if lockout else ""))
            return
        self.limits.succeeded(cid)
        self.signed.add(cid)
        log.info("tab %d signed in from %s", cid, address)
        # Building a panel takes a while: not on the event loop (the e-stop runs there).
        await asyncio.get_running_loop().run_in_executor(None, self._finish, client)

    def _finish(self, client: viser.ClientHandle) -> None:
        with self._lock:
            prompt = self.prompts.pop(client.client_id, None)
            if prompt is None:
                return  # the tab went away meanwhile
            for handle in (prompt.note, prompt.field, prompt.button):
                handle.remove()
            self._signed_in(client)
