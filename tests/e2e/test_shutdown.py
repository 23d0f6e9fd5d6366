"""Nothing lost when the console is stopped (issue 19): SIGTERM (systemd, ``docker stop``)
and SIGINT stop it well inside ``docker stop``'s 10 s with its recording closed, which the
standard MCAP reader then reads with its summary; a console killed outright leaves a
recording that reads up to its last chunk, which replay says was cut."""

from __future__ import annotations

import signal
import time

import pytest
from mcap.reader import make_reader

from console.recording.recorded_run import RecordedRun
from console.web.ports import free_port, spare_port_args
from tests.processes import Proc

STOPPED_WITHIN_S = 5.0


def headless(path) -> list[str]:
    return ["--headless", "--input", "demo", "--auto-start", "--duration", "60",
            "--record", str(path)]


def browser_console(path) -> list[str]:
    return ["--input", "demo", "--port", str(free_port()), *spare_port_args(),
            "--record", str(path)]


@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("command", [headless, browser_console])
def test_a_signal_stops_the_console_with_its_recording_whole(tmp_path, command, how):
    path = tmp_path / "run.mcap"
    run = Proc(command(path))
    try:
        run.wait_for("-> running" if command is headless else "console at", 60)
        time.sleep(3.0)
        sent = time.monotonic()
        run.p.send_signal(how)
        code = run.finish(10)
        # Well inside docker stop's 10 s before SIGKILL (it was 2 s here, and took
        # 2.8 s once with a CPU burner and another heavy test beside it).
        assert time.monotonic() - sent < STOPPED_WITHIN_S, run.lines
        assert code == 0, run.lines
    finally:
        run.kill()
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count > 300
    recorded = RecordedRun.load(path)
    assert not recorded.cut and recorded.duration_s > 2.5


def test_a_killed_console_leaves_a_recording_that_reads_up_to_its_last_chunk(tmp_path):
    path = tmp_path / "run.mcap"
    run = Proc(headless(path))
    try:
        run.wait_for("-> running", 60)
        time.sleep(4.0)
        run.p.send_signal(signal.SIGKILL)
        run.finish(10)
    finally:
        run.kill()
    recorded = RecordedRun.load(path)
    # Flushed every second: at most about a second of the run is lost.
    assert recorded.cut and recorded.duration_s > 2.5
    assert len(recorded.commands) > 250 and recorded.hand_frames > 250
    viewer = Proc(["replay", str(path), "--port", str(free_port())])
    try:
        viewer.wait_for("was cut short", 60)
    finally:
        viewer.kill()
    again = Proc(["--headless", "--input", f"replay:{path}", "--auto-start", "--quiet"])
    assert again.finish(60) == 0 and any("done:" in line for line in again.lines)
