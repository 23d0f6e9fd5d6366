"""The console's configuration: one value in four parts, parsed once from the command line
(``console.cli``) or built in code, and handed whole to what runs it: the browser console,
a headless run, each loop process and the camera's relay.

- ``WebConfig``: what listens where, and who may reach it.
- ``LinkConfig``: the arm (over Zenoh, or the embedded simulation).
- ``LoopConfig``: the control loop and its input.
- ``RunConfig``: what a run keeps and says (its recording, results, report, status lines).

Each part is frozen plain data (a loop process is sent it); a change is a new value,
``dataclasses.replace(config, loop=replace(config.loop, input_spec="leap"))``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.pipeline.trial import TrialSpec
from console.runtime.control_lease import TAKEOVER_AFTER_S
from console.runtime.priority import LOOP_NICE
from console.web.ports import CAMERA_PORT
from console.web.tls import TlsFiles
from console.web.token import check_token

if TYPE_CHECKING:  # (zenoh itself loads only with a Zenoh link)
    from console.links.zenoh_link import ZenohOptions

CONSOLE_PORT = 8080
UI_RATE_HZ = 30.0
LOOP_RATE_HZ = 120.0


@dataclass(frozen=True)
class WebConfig:
    """The browser console's server, the loop's web pages and sockets, and their guard."""

    host: str = "127.0.0.1"  # every server's address; not loopback: a token is needed
    port: int = CONSOLE_PORT  # the browser console; its pages alone may use the sockets
    web_port: int = WEB_PORT  # the webcam, gamepad and headset pages
    camera_port: int = CAMERA_PORT  # the camera's frames to each tab's panel
    # The loop's watch socket: each tab reports what it shows and may stop the arm there
    # (the command line's default WATCH_PORT). None: nothing watches the arm (a headless
    # run, a loop in a test); the browser console needs one.
    watch_port: int | None = None
    token: str | None = None  # a tab must give it to control; None on loopback: no sign-in
    # The key a web page must carry to drive the arm (a headless run's own page key); the
    # browser console gives each tab in control its own instead. None and ``pages_open``:
    # any page of the console's own origin drives it (loopback without a token).
    page_key: str | None = None
    pages_open: bool = False
    allow_origins: tuple[str, ...] = ()  # more names the console is reached by
    tls: TlsFiles | None = None  # the console and its web pages over HTTPS
    foxglove_port: int | None = None  # serve the run to Foxglove on loopback here
    takeover_after_s: float = TAKEOVER_AFTER_S  # a silent tab in control loses it then
    ui_rate_hz: float = UI_RATE_HZ  # the browser console's drawing rate

    def __post_init__(self) -> None:
        check_token(self.token, "the access token")


@dataclass(frozen=True)
class ReachOptions:
    """A Reach arm over its own protocol: ``udp`` (``HOST:PORT``) or ``serial`` (a
    device; ``rs485``: the line is half duplex)."""

    udp: str | None = None
    serial: str | None = None
    rs485: bool = False


@dataclass(frozen=True)
class LinkConfig:
    """The arm: over Zenoh when ``zenoh`` is given, a Reach arm's protocol when ``reach``
    is, else the embedded simulated arm."""

    zenoh: ZenohOptions | None = None
    reach: ReachOptions | None = None
    sim: str = "servo"  # the embedded arm: the servo model, or "mujoco" (physics)
    camera: bool = True  # with MuJoCo: render the vehicle's camera

    def camera_may_come(self) -> bool:
        """Whether camera images may arrive: from MuJoCo, or on the Zenoh camera key."""
        if self.zenoh is not None:
            return bool(self.zenoh.camera_key)
        return self.sim == "mujoco" and self.camera


@dataclass(frozen=True)
class LoopConfig:
    """The control loop: its input, rate, start and process priority."""

    input_spec: str = "demo"  # console.runner.make_source's names
    rate_hz: float = LOOP_RATE_HZ
    auto_start: bool = False  # start (as if S were pressed) once a right hand is seen
    loop_nice: int = LOOP_NICE  # the loop process's nice value, when allowed
    leap_url: str = LEAP_URL
    speed: float = 1.0  # a replayed recording's speed
    duration_s: float | None = None  # a headless run stops then


@dataclass(frozen=True)
class TrialOptions:
    """A buoy trial to run: its buoys, who operates, where its result is kept."""

    spec: TrialSpec
    operator: str = "anonymous"
    sessions: Path | None = Path("sessions")  # None: do not keep the result


@dataclass(frozen=True)
class RunConfig:
    """What a run keeps and says."""

    record: Path | None = None  # the run to MCAP (the browser console's first loop)
    report: Path | None = None  # on exit, the run's figures as JSON
    sessions: Path = Path("sessions")  # trial results, saved settings, TLS files
    settings_name: str = "console_settings"  # the panel's Save / Load, in <sessions>/settings
    trial: TrialOptions | None = None  # start this trial once the arm runs
    status_every_s: float = 5.0  # a headless run's status line
    quiet: bool = False  # a headless run prints state changes only


@dataclass(frozen=True)
class ConsoleConfig:
    web: WebConfig = field(default_factory=WebConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    run: RunConfig = field(default_factory=RunConfig)
