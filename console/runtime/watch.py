"""Whether anyone can see the arm: the browser console's loop holds it while nobody can.

Two things are watched, each from the loop's own process, so that neither depends on the
UI process working:

- the console's display: the UI process stamps a shared clock reading each time it draws
  a snapshot (``UiBeat``); no stamp for ``UI_TIMEOUT_S`` and the display has stopped (a
  frozen or stalled UI process: no tab can see anything new, nor be heard);
- the tab in control's view: each signed-in tab reports, on the loop's watch socket
  (``console.web.watch_socket``), the tick its page shows, read off the page itself ten
  times a second while it is visible; nothing fresher than the ``view_timeout_s``
  parameter (1 s) from the tab in control (its browser frozen, its tab hidden or
  throttled, either connection stalled) and nobody sees the arm.

``Watch.unseen`` says why the arm is not seen, or None; the controller holds the arm
(``State.DISPLAY_STOPPED``) while it is not, and locks it once it is again. Clocks: every
time here is ``time.perf_counter`` (the machine's monotonic clock, the same in every
process), so a stalled reader can never take its own stall for the writer's.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from console.pipeline.states import Unseen

UI_TIMEOUT_S = 0.5  # no snapshot drawn for this long: the console's display stopped
VIEW_TIMEOUT_S = 1.0  # the tab in control showed nothing fresher: nobody sees the arm
AHEAD_S = 0.05  # a page reporting a tick this far past the loop's clock reports a lie

DISPLAY_STOPPED = Unseen("display_stopped", "The console's display stopped drawing")
NO_VIEW = Unseen("no_view", "No tab is in control to see the arm")
NOT_YET_SHOWN = Unseen("not_shown_yet", "The tab in control has not shown the arm yet")
VIEW_STALE = Unseen("view_stale", "The tab in control stopped showing the arm (the tab "
                                  "hidden, its browser frozen or its connection stalled)")


class UiBeat:
    """The UI process's draw stamp, in shared memory: one double (an aligned 8-byte store
    and load, whole on every platform the console runs on). ``value``: a
    ``multiprocessing`` shared double (``ctx.RawValue("d", 0.0)``)."""

    def __init__(self, value: Any) -> None:
        self._value = value

    def beat(self, now_perf: float | None = None) -> None:
        """The UI drew a snapshot now."""
        self._value.value = time.perf_counter() if now_perf is None else now_perf

    def last(self) -> float:
        """When the UI last drew (perf_counter seconds), 0.0 before it ever did."""
        return float(self._value.value)


class Watch:
    """Who watches the arm, and whether they can see it now.

    ``ui_drawn()``: when the UI process last drew a snapshot (``UiBeat.last``), or None for
    a loop with no UI to watch. The viewers' keys come from the UI (``set_viewers``, the
    inbox's ``Viewers``); their pages' reports from the watch socket's thread (``shown``);
    the control thread asks ``unseen`` every tick. Thread-safe."""

    def __init__(self, ui_drawn: Callable[[], float] | None = None, *,
                 ui_timeout_s: float = UI_TIMEOUT_S, view_timeout_s: float = VIEW_TIMEOUT_S,
                 clock: Callable[[], float] = time.perf_counter,
                 headset_shown: Callable[[], float | None] | None = None) -> None:
        """``headset_shown``: with the headset input, when the headset page of the tab in
        control last showed a frame (it sends one a displayed frame, and shows the
        console's state in the headset): in an immersive session the console's own tab
        is hidden, and the headset is the operator's view."""
        self._ui_drawn = ui_drawn
        self.headset_shown = headset_shown
        self.ui_timeout_s = ui_timeout_s
        self.view_timeout_s = view_timeout_s
        self._clock = clock
        self._lock = threading.Lock()
        self._keys: frozenset[str] = frozenset()
        self._holder: str | None = None
        self._shown: dict[str, float] = {}  # key -> the newest tick its page showed (perf s)
        self.refused_reports = 0  # reports from the future, or not numbers

    # The UI's side (through the inbox) ----------------------------------------------------

    def set_viewers(self, keys: Iterable[str], holder: str | None) -> None:
        """The signed-in tabs' keys now, and the tab in control's (None: nobody)."""
        keys = frozenset(keys)
        with self._lock:
            self._keys = keys
            self._holder = holder if holder in keys else None
            for gone in set(self._shown) - keys:
                del self._shown[gone]

    def knows(self, key: str) -> bool:
        with self._lock:
            return key in self._keys

    @property
    def holder(self) -> str | None:
        with self._lock:
            return self._holder

    # The watch socket's side ----------------------------------------------------------------

    def shown(self, key: str, tick_perf: object) -> bool:
        """A tab's page shows the tick stamped ``tick_perf`` (the loop's clock when it ran).
        False, and nothing kept, for a key not signed in or a time that cannot be one."""
        now = self._clock()
        if not isinstance(tick_perf, int | float) or isinstance(tick_perf, bool) \
                or not math.isfinite(tick_perf) or tick_perf > now + AHEAD_S:
            with self._lock:
                self.refused_reports += 1
            return False
        with self._lock:
            if key not in self._keys:
                return False
            # Reports may pass each other: the newest tick shown is what counts.
            self._shown[key] = max(float(tick_perf), self._shown.get(key, -math.inf))
        return True

    # The control thread's side --------------------------------------------------------------

    def view_age_s(self, now_perf: float | None = None) -> float | None:
        """How old the newest tick the tab in control showed is, None when it showed none
        (or nobody is in control)."""
        now = self._clock() if now_perf is None else now_perf
        with self._lock:
            shown = self._shown.get(self._holder) if self._holder is not None else None
        return None if shown is None else max(0.0, now - shown)

    def unseen(self, now_perf: float | None = None,
               view_timeout_s: float | None = None) -> Unseen | None:
        """Why nobody can see the arm now, or None when the tab in control does
        (``view_timeout_s``: the parameter in force, else this watch's own)."""
        now = self._clock() if now_perf is None else now_perf
        view_timeout = self.view_timeout_s if view_timeout_s is None else view_timeout_s
        if self._ui_drawn is not None and now - self._ui_drawn() > self.ui_timeout_s:
            return DISPLAY_STOPPED
        with self._lock:
            holder = self._holder
            shown = self._shown.get(holder) if holder is not None else None
        if holder is None:
            return NO_VIEW
        headset = self.headset_shown() if self.headset_shown is not None else None
        if headset is not None and now - headset <= view_timeout:
            return None
        if shown is None:
            return NOT_YET_SHOWN
        if now - shown > view_timeout:
            return VIEW_STALE
        return None
