"""Each signed-in tab's own part of the page: who is in control, and its panels.

The control lease (``runtime.control_lease``) decides who is in control; this is how each
tab is told: its note, its Take / Release buttons, its link to its own webcam or gamepad
page, the control loop's health, and its panels enabled only for the tab in control.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import viser
from viser._messages import RunJavascriptMessage

from console.pipeline.states import State
from console.robots.paths import REPO_ROOT
from console.runtime.control_lease import ControlLease
from console.runtime.loop import Snapshot
from console.ui.alerts import STATE_TITLES, loop_down_html, set_content, state_colour
from console.ui.panel import ControlPanel
from console.ui.trial_panel import TrialPanel


@dataclass
class ControlFolder:
    """The tab's "Control" folder."""

    loop_banner: Any  # red when the control loop is down
    restart: Any  # Restart the control loop (shown while it is down)
    note: Any  # who is in control
    take: Any
    release: Any
    web_link: Any  # this tab's webcam or gamepad page


def add_control_folder(gui: viser.GuiApi) -> ControlFolder:
    with gui.add_folder("Control"):
        return ControlFolder(
            loop_banner=gui.add_html(""),
            restart=gui.add_button("Restart the control loop", visible=False),
            note=gui.add_markdown(""), take=gui.add_button("Take control"),
            release=gui.add_button("Release control"), web_link=gui.add_markdown(""))


@dataclass
class ClientConsole:
    """One signed-in browser tab's panels."""

    client: viser.ClientHandle
    panel: ControlPanel
    trial_panel: TrialPanel
    control: ControlFolder
    web_key: str  # ties a webcam or gamepad page to this tab
    # The host name the tab reached the console by (its checked Host): the links it is
    # given name the console's other servers the same way (a console on 0.0.0.0).
    page_host: str | None = None
    signed_in_at: float = field(default_factory=time.monotonic)
    watch_key: str = ""  # the tab's key to the loop's watch socket (``send_watch_script``)
    shown: Any = None  # the stamp of the snapshot it shows (``shown_stamp``)

    @property
    def note(self) -> Any:
        return self.control.note

    @property
    def loop_banner(self) -> Any:
        return self.control.loop_banner


def control_note(mine: bool, holder: int | None, takeover_in_s: float | None) -> str:
    """What a tab is told of who is in control; one sentence, agreeing with its buttons."""
    if mine:
        return "**You are in control.**"
    if holder is None:
        return "Nobody is in control: take control to drive the arm."
    if takeover_in_s is not None:
        if takeover_in_s > 0:
            return (f"The operator in control has left (their tab closed): you can take "
                    f"over in {math.ceil(takeover_in_s)} s.")
        return "The operator in control has left: take control to drive the arm."
    return "Watching: another tab is in control (ask them to release it)."


def with_host(url: str, host: str | None) -> str:
    """The URL with its host name replaced by ``host`` (its port kept); as it was for None."""
    if not host:
        return url
    parts = urlsplit(url)
    name = f"[{host}]" if ":" in host else host
    netloc = f"{name}:{parts.port}" if parts.port is not None else name
    return urlunsplit(parts._replace(netloc=netloc))


def show_control(consoles: Mapping[int, ClientConsole], lease: ControlLease, now_s: float,
                 web_page: str | None, input_kind: str) -> None:
    """Tell every tab who is in control, and enable what each may use: Take control only
    where it would work now."""
    holder = lease.holder
    takeover_in = lease.takeover_in(now_s)
    for cid, console in consoles.items():
        mine = cid == holder
        c = console.control
        set_content(c.note, control_note(mine, holder, takeover_in))
        take_disabled = mine or lease.why_not(cid, now_s) is not None
        if c.take.disabled != take_disabled:
            c.take.disabled = take_disabled
        if c.release.disabled != (not mine):
            c.release.disabled = not mine
        console.panel.set_in_control(mine)
        console.trial_panel.set_in_control(mine)
        if web_page is not None:
            page = f"{with_host(web_page, console.page_host)}?key={console.web_key}"
            set_content(c.web_link, f"Your {input_kind} page (it drives the arm while this "
                        f"tab is in control, and says so): [{page}]({page})")


def web_key_in_control(consoles: Mapping[int, ClientConsole], holder: int | None) -> str | None:
    """The key a webcam or gamepad page must carry: the tab in control's; None (no page
    drives the arm) while nobody is in control."""
    console = consoles.get(holder) if holder is not None else None
    return console.web_key if console is not None else None


WATCH_SCRIPT = REPO_ROOT / "web_assets" / "watch.js"


def shown_stamp(snap: Snapshot) -> str:
    """The mark a tab's page reads to say which snapshot it shows: the tick's time on the
    machine's monotonic clock (so a tab still showing an earlier loop's tick reports an
    old time, never a fresh one)."""
    return f'<span data-console-shown="{snap.t0_perf + snap.tick.time_s:.4f}"></span>'


SHOWN_STAMP = re.compile(r'data-console-shown="([0-9.eE+-]+)"')


def shown_time(content: str) -> float | None:
    """The tick time in a ``shown_stamp`` (as ``web_assets/watch.js`` reads it from the
    page); None when the content carries none."""
    found = SHOWN_STAMP.search(content)
    return float(found.group(1)) if found is not None else None


def watch_script(url: str, key: str) -> str:
    """The watch script (``web_assets/watch.js``) for one tab: its socket and its key."""
    states = {state.value: {"title": STATE_TITLES[state], "colour": state_colour(state)}
              for state in State}
    config = json.dumps({"url": url, "key": key, "states": states})
    return WATCH_SCRIPT.read_text().replace("__CONFIG__", config, 1)


def send_watch_script(client: viser.ClientHandle, url: str, key: str) -> None:
    """Run the watch in this tab's page (viser runs a script it is sent; it is the
    console's own file, with the tab's socket and key as JSON)."""
    client.gui._websock_interface.queue_message(  # viser's own way (plotly's script)
        RunJavascriptMessage(source=watch_script(url, key)))


def show_loop_down(console: ClientConsole, reason: str | None) -> None:
    set_content(console.control.loop_banner, loop_down_html(reason))
    console.control.restart.visible = reason is not None
