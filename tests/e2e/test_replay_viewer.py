"""`--record auto` and `python -m console replay FILE.mcap`: a run recorded, read back and
played in a real browser with play / pause / seek."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import viser

from console.recording.recorded_run import PlaybackClock, RecordedRun
from console.robots.paths import REPO_ROOT
from console.ui.replay_viewer import ReplayViewer, recorded_params, slider_end_s
from console.web.ports import free_port
from tests.browser_tabs import VIEW, wait_for


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """Six seconds of the demo, recorded with --record auto into a sessions folder."""
    sessions = tmp_path_factory.mktemp("sessions")
    out = subprocess.run(
        [sys.executable, "-m", "console", "--headless", "--input", "demo", "--auto-start",
         "--duration", "6", "--quiet", "--record", "auto", "--sessions", str(sessions),
         "--set", "alpha=0.3"],
        cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    files = sorted(sessions.glob("run-*.mcap"))
    assert len(files) == 1, list(sessions.iterdir())
    assert f"recording to {files[0]}" in out.stdout
    return files[0]


def test_a_recording_reads_back_whole(recorded, hdt):
    run = RecordedRun.load(recorded)
    assert run.metadata["robot"] == "hdt_adroit" and run.joint_names == hdt.joint_names
    assert recorded_params(run).alpha == 0.3  # the run's own parameters, not the defaults
    assert 5.5 < run.duration_s < 7.0
    assert len(run.commands) > 500 and len(run.measured) > 500 and run.hand_frames > 500
    first, last = run.at(0.0), run.at(run.duration_s)
    assert first.state == "waiting" and last.state == "running"
    # At any time: the latest command at or before it.
    t = run.commands.times_s[300]
    assert np.array_equal(run.at(t).command, run.commands.values[300])
    assert np.array_equal(run.at(t - 1e-6).command, run.commands.values[299])
    assert run.at(-1.0).command is None


def test_what_is_not_a_console_recording_is_refused(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    with pytest.raises(ValueError, match="not a readable MCAP"):
        RecordedRun.load(junk)
    with pytest.raises(ValueError, match="no such recording"):
        RecordedRun.load(tmp_path / "missing.mcap")
    out = subprocess.run([sys.executable, "-m", "console", "replay", str(junk)],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "not a readable MCAP" in out.stderr


def test_a_replay_off_loopback_asks_for_a_token_as_the_console_does(recorded, hdt):
    from console.bench.viser_wire import ViserWire

    run = RecordedRun.load(recorded)
    with pytest.raises(ValueError, match="needs an access token"):
        ReplayViewer(run, hdt, host="0.0.0.0", port=free_port())
    token = "correct-horse-battery"
    viewer = ReplayViewer(run, hdt, host="0.0.0.0", port=free_port(), token=token)
    try:
        url = viewer.url.replace("0.0.0.0", "127.0.0.1")
        stranger = ViserWire(url, watch=False)
        assert stranger.find("Access token", 10) is not None
        time.sleep(1.0)
        assert not any("Nothing here moves an arm" in t for t in stranger.texts())
        assert stranger.find("Play", 0) is None and not viewer.panels
        assert not viewer.clock.playing  # a stranger does not start the playback
        stranger.set("Access token", "wrong-token-entirely")
        stranger.click("Sign in")
        time.sleep(1.0)
        assert not viewer.panels
        friend = ViserWire(url, watch=False)
        friend.set("Access token", token)
        friend.click("Sign in")
        assert friend.find("Time (s)", 15) is not None
        assert any("Nothing here moves an arm" in t for t in friend.texts())
        stranger.close()
        friend.close()
    finally:
        viewer.close()
    out = subprocess.run([sys.executable, "-m", "console", "replay", str(recorded), "--host",
                          "0.0.0.0", "--port", str(free_port()), "--token", "short"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "at least 12 characters" in out.stderr


def test_playback_clock_plays_pauses_seeks_and_stops_at_the_end():
    c = PlaybackClock(10.0)
    c.play(100.0)
    assert c.position(102.0) == pytest.approx(2.0)
    c.pause(103.0)
    assert c.position(200.0) == pytest.approx(3.0)
    c.seek(7.5, 200.0)
    c.set_speed(2.0, 200.0)
    c.play(200.0)
    assert c.position(201.0) == pytest.approx(9.5)
    assert c.position(300.0) == 10.0  # stops at the end
    c.play(300.0)  # play at the end starts again
    assert c.position(300.0) == 0.0
    c.seek(-5.0, 300.0)
    assert c.position(300.0) == 0.0
    with pytest.raises(ValueError):
        c.set_speed(0.0, 300.0)


def test_replay_in_the_browser_plays_pauses_and_seeks(recorded, hdt, browser):
    run = RecordedRun.load(recorded)
    viewer = ReplayViewer(run, hdt, port=free_port(), speed=1.0)
    try:
        time.sleep(1.0)  # nobody has opened the page: the replay waits at its start
        assert not viewer.clock.playing and viewer.position_s() == 0.0
        page = browser.new_page(viewport=VIEW)
        page.goto(viewer.url)
        page.get_by_text("Nothing here moves an arm").wait_for(timeout=30_000)
        # Nothing to drag in a replay: the target is axes, not a gizmo with handles.
        assert isinstance(viewer.scene.gizmo, viser.FrameHandle)
        (panel,) = viewer.panels.values()  # the tab's own
        assert panel.time_slider.max == slider_end_s(run.duration_s) >= run.duration_s
        # Playing: time goes on and the arm drawn is the one recorded at that time.
        wait_for(page, lambda: viewer.shown is not None and viewer.shown.time_s > 2.0, 15)
        page.get_by_role("button", name="Pause").click()
        wait_for(page, lambda: not viewer.clock.playing)
        held = viewer.position_s()
        page.wait_for_timeout(700)
        assert viewer.position_s() == held
        shown = viewer.shown  # paused: the UI thread keeps drawing this same moment
        assert shown is not None and shown.time_s == held
        assert np.array_equal(viewer.scene._last_q, run.at(held).command)
        # Seek with the time slider's thumb, as a user would (End: the last moment).
        thumb = page.locator('[role="slider"]').first
        thumb.focus()
        page.keyboard.press("End")
        wait_for(page, lambda: viewer.position_s() > run.duration_s - 0.02)
        wait_for(page, lambda: viewer.shown is not None
                 and viewer.shown.time_s > run.duration_s - 0.02)
        page.get_by_text("Running", exact=True).wait_for(timeout=5000)
        assert np.array_equal(viewer.scene._last_q, run.commands.values[-1])
        page.keyboard.press("Home")
        wait_for(page, lambda: viewer.position_s() < 0.02)
        page.get_by_text("Waiting", exact=True).wait_for(timeout=5000)
        page.get_by_role("button", name="Play").click()
        wait_for(page, lambda: viewer.position_s() > 0.5)
        # Events in words, not the recording's raw fields.
        page.get_by_text("link up").first.wait_for(timeout=5000)
        assert page.get_by_text("fresh True").count() == 0
        page.close()
    finally:
        viewer.close()


def test_replay_streams_the_recording_to_foxglove(recorded, hdt):
    from tests.foxglove_client import FoxgloveClient
    from tests.processes import Proc

    port = free_port()
    replay = Proc(["replay", str(recorded), "--port", str(free_port()), "--foxglove",
                   str(port), "--speed", "0.5"])
    try:
        replay.wait_for(f"foxglove at ws://127.0.0.1:{port}", 30)
        client = FoxgloveClient.open(port)
        got = client.collect(["/joint_commands", "/robot_description", "/console/state",
                              "/console/events"])
        run = RecordedRun.load(recorded)
        cmd = client.decode("/joint_commands", got["/joint_commands"][-1])
        assert tuple(cmd.name) == hdt.joint_names
        # A command the recording holds (the replay shows recorded moments, not new ones).
        recorded_q = np.array(run.commands.values)
        assert np.min(np.max(np.abs(recorded_q - np.array(cmd.position)), axis=1)) < 1e-9
        assert client.decode("/robot_description", got["/robot_description"][-1]).data == \
            hdt.settings.urdf.read_text()
        events = [json.loads(client.decode("/console/events", p).data)
                  for p in got["/console/events"]]
        assert all(e in list(run.events.values) for e in events), events  # the recording's
        state = json.loads(client.decode("/console/state", got["/console/state"][-1]).data)
        assert state["state"] in {s for s, _ in run.states.values}
        reply = client.request({"op": "getParameters", "parameterNames": ["alpha"],
                                "id": "p"}, "parameterValues")
        assert reply["parameters"][0]["value"] == pytest.approx(0.3)  # as recorded
        client.close()
    finally:
        replay.kill()
