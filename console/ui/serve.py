"""Serving the browser console from the command line until Ctrl-C (or SIGTERM)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from console.config import ConsoleConfig
from console.params import Params
from console.robots.config import Robot
from console.runtime.signals import raise_if_stop_requested
from console.ui.app import ConsoleApp


def write_report(app: ConsoleApp, path: Path) -> None:
    """What a benchmark driving this process from outside needs to know afterwards: the
    last loop's own report (its tick log), and the UI's draws."""
    probe = app.probe
    report = probe.loop_report
    data: dict[str, Any] = report.as_dict(timing=True) if report is not None else {}
    data.update(draws=probe.draw_count, loop_pid=probe.loop_pid, ui_pid=os.getpid(),
                loop_restarts=probe.loop_restarts,
                camera_sent_ages_ms=probe.camera_sent_ages_ms
                # The relay's (stopped with the app: what it sent, all of it).
                + (app.camera_socket.sent_ages_ms if app.camera_socket is not None else []))
    path.write_text(json.dumps(data))


def serve(robot: Robot, params: Params, config: ConsoleConfig) -> int:
    """The console until Ctrl-C; then the run's report (``config.run.report``)."""
    app = ConsoleApp(robot, params, config)
    token, record, report = config.web.token, config.run.record, config.run.report
    print(f"console at {app.url} (robot {robot.name}, input {config.loop.input_spec}, "
          "control loop "
          f"process {app.session.loop.pid}); Ctrl-C stops", flush=True)
    if app.session.loop.priority:
        print(app.session.loop.priority, flush=True)
    if token is not None:
        print(f"access token: {token} (a tab must give it before it can control)",
              flush=True)
    if record is not None:
        print(f"recording to {record}", flush=True)
    if app.foxglove is not None:
        print(f"foxglove at {app.foxglove.url} (loopback only; Foxglove: Open connection, "
              "Foxglove WebSocket)", flush=True)
    try:
        while True:
            time.sleep(0.5)  # a loop that goes down is shown in the tabs, with a restart
            raise_if_stop_requested()  # a signal whose interrupt was swallowed on its way
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
        if report is not None:
            write_report(app, report)
    return 0
