"""What tests, benches and the run report read of a running console, and nothing else:
the probe changes nothing, so a test that reads through it cannot disturb what it checks."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pinocchio as pin

from console.runtime.loop import LoopReport, Snapshot
from console.ui.session import ConsoleSession
from console.ui.tabs import ClientConsole

if TYPE_CHECKING:
    from console.ui.app import ConsoleApp


class ConsoleProbe:
    """What tests, benches and the run report read of a running console. Nothing here
    changes it; a tab's panels (``tab``) are for reading their widgets."""

    def __init__(self, app: ConsoleApp) -> None:
        self._app = app

    def snapshot(self) -> Snapshot | None:
        """The control loop's newest snapshot."""
        return self._app.session.loop.snapshot()

    @property
    def session(self) -> ConsoleSession:
        return self._app.session

    @property
    def holder(self) -> int | None:
        """The tab in control, if any."""
        return self._app.tabs.lease.holder

    @property
    def control_events(self) -> list[Any]:
        """Every hand-over of control so far."""
        return list(self._app.tabs.lease.events)

    def tab_ids(self) -> frozenset[int]:
        """The signed-in tabs whose panels are built."""
        return frozenset(self._app.tabs.consoles)

    def tabs(self) -> list[ClientConsole]:
        return list(self._app.tabs.consoles.values())

    def signed_in_ids(self) -> frozenset[int]:
        """The tabs that gave the token (or needed none), panels built or not."""
        return frozenset(self._app.sign_in.signed)

    @property
    def sign_in_failures(self) -> int:
        """Wrong tokens judged so far."""
        return self._app.sign_in.failures

    @property
    def sign_in_tries_refused(self) -> int:
        """Sign-in tries refused unjudged, while their tab or address was locked out."""
        return self._app.sign_in.limits.refused

    @property
    def closed_connections(self) -> int:
        """Connections the guard closed for flooding."""
        return self._app.guard.closed_connections

    def refused_requests(self) -> dict[str, int]:
        """Requests the guard refused, by reason."""
        return dict(self._app.guard.refused_requests)

    def tab(self, cid: int) -> ClientConsole:
        return self._app.tabs.consoles[cid]

    def web_key(self, cid: int) -> str:
        return self._app.tabs.consoles[cid].web_key

    @property
    def loop_pid(self) -> int | None:
        return self._app.session.loop.pid

    @property
    def loop_down(self) -> str | None:
        """Why the control loop is not running (None while it runs)."""
        return self._app.supervisor.loop_down

    @property
    def loop_restarts(self) -> int:
        return self._app.supervisor.loop_restarts

    @property
    def gizmo_target(self) -> pin.SE3 | None:
        return self._app.session.gizmo_target

    @property
    def ignored_gizmo_moves(self) -> int:
        gizmo = self._app.session.gizmo
        return gizmo.ignored_moves if gizmo is not None else 0

    @property
    def draw_count(self) -> int:
        return self._app.drawer.draw_count

    @property
    def drawn_tick_s(self) -> float:
        return self._app.drawer.drawn_tick_s

    @property
    def ui_errors(self) -> int:
        return self._app.drawer.ui_errors

    @property
    def camera_sent_ages_ms(self) -> list[float]:
        """The camera frames' ages when sent, to every tab (closed ones' first)."""
        tabs = self._app.tabs
        return tabs.camera_sent_ages_ms + [
            a for c in tabs.consoles.values() for a in c.panel.camera_view.sent_ages_ms]

    @property
    def loop_report(self) -> LoopReport | None:
        """The last loop's report, once one stopped."""
        return self._app.supervisor.loop_report
