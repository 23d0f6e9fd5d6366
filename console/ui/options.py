"""The browser console's options: its servers, its loop, its link and its trials."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.links.zenoh_link import ZenohOptions
from console.runner import TrialOptions
from console.runtime.control_lease import TAKEOVER_AFTER_S
from console.runtime.priority import LOOP_NICE
from console.web.ports import CAMERA_PORT
from console.web.tls import TlsFiles
from console.web.token import check_token
from console.web.watch_socket import DEFAULT_PORT as WATCH_PORT

UI_RATE_HZ = 30.0


@dataclass
class UiOptions:
    host: str = "127.0.0.1"
    port: int = 8080
    rate_hz: float = 120.0
    ui_rate_hz: float = UI_RATE_HZ
    auto_start: bool = True
    settings_name: str = "console_settings"  # the panel's Save / Load, in <sessions>/settings
    record: Path | None = None
    sessions: Path = Path("sessions")  # where trial results are kept
    trial: TrialOptions | None = None  # start this trial once the arm runs
    leap_url: str = LEAP_URL
    web_port: int = WEB_PORT
    camera_port: int = CAMERA_PORT  # the camera's frames to each tab's panel
    token: str | None = None  # required to control; None on loopback: no sign-in
    takeover_after_s: float = TAKEOVER_AFTER_S
    zenoh: ZenohOptions | None = None  # the arm over Zenoh; None: the embedded simulated arm
    allow_origins: tuple[str, ...] = ()  # more names the console is reached by
    foxglove_port: int | None = None  # serve the run to Foxglove on loopback here
    sim: str = "servo"  # the embedded arm: the servo model or MuJoCo
    camera: bool = True  # with MuJoCo: render the vehicle's camera
    loop_nice: int = LOOP_NICE  # the loop process's nice value, when allowed
    web_tls: TlsFiles | None = None  # the console and its web pages over HTTPS
    # The loop's watch socket: each tab reports what it shows and may stop the arm there.
    watch_port: int = WATCH_PORT

    def __post_init__(self) -> None:
        check_token(self.token, "the access token")
