"""The console and the simulated arm as two processes on loopback, over Zenoh.

Kill the arm and start it again; add latency, jitter and loss; soak at 120 Hz for two
minutes. What is checked comes from the console's own MCAP recording (what it sent, what
it measured, its states) and from both processes' message counts.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from console.links.zenoh_link import ZenohOptions
from console.params import Params
from console.pipeline.states import State
from console.recording.recorded_run import RecordedRun, Track
from console.robots.paths import REPO_ROOT
from console.ui.app import ConsoleApp
from console.web.ports import free_port
from tests.browser_tabs import VIEW, wait_for
from tests.consoles import config
from tests.processes import Proc

LINK_TIMEOUT_S = 0.5
TICK_S = 1 / 120


def arm_sim(port: int, *extra: str) -> Proc:
    p = Proc(["arm-sim", "--zenoh-listen", f"tcp/127.0.0.1:{port}", *extra])
    p.wait_for("arm-sim ready", 30)
    return p


def console(port: int, tmp: Path, duration_s: float, *extra: str) -> Proc:
    return Proc(["--headless", "--input", "demo", "--auto-start", "--quiet",
                 "--link", "zenoh", "--zenoh-connect", f"tcp/127.0.0.1:{port}",
                 "--duration", str(duration_s), "--record", str(tmp / "run.mcap"),
                 "--report", str(tmp / "report.json"), *extra])


def states(run: RecordedRun) -> list[tuple[float, str]]:
    """(time, state name) for each state change."""
    return [(float(t), state) for t, (state, _) in zip(run.states.times_s, run.states.values,
                                                      strict=True)]


def track(t: Track) -> list[tuple[float, np.ndarray]]:
    return list(zip(t.times_s.tolist(), t.values, strict=True))


def test_arm_killed_and_restarted_lost_within_the_timeout_resumes_through_the_lock(
        tmp_path, hdt):
    port = free_port()
    sim = arm_sim(port)
    run = console(port, tmp_path, 300.0)  # stopped by SIGINT once it has resumed
    try:
        started = run.wait_for("-> running", 30)
        # The demo hand holds at the left buoy from 7 s to 17 s: kill the arm there.
        time.sleep(max(0.0, started + 8.0 - time.monotonic()))
        sim.kill()
        run.wait_for("-> link_lost", 5)
        time.sleep(1.0)
        sim = arm_sim(port)  # a fresh arm, back at its initial pose
        # Back through the lock (a fresh arm-sim takes seconds to start on a busy machine;
        # the demo hand then has to come to the sphere), and a moment of running after it.
        run.wait_for("locked -> running", 120)
        time.sleep(1.0)
        run.p.send_signal(signal.SIGINT)
        assert run.finish(60) == 0, "\n".join(run.lines)
    finally:
        sim.kill()
        run.kill()

    run_back = RecordedRun.load(tmp_path / "run.mcap")
    changes = states(run_back)
    names = [s for _, s in changes]
    lost_i = names.index("link_lost", names.index("running"))
    t_lost = changes[lost_i][0]
    back = changes[lost_i + 1]
    assert back[1] == "locked", changes  # never straight back to running
    t_back = back[0]
    assert any(s == "running" and t > t_back for t, s in changes[lost_i + 2:]), changes

    measured = track(run_back.measured)
    last_before = max(t for t, _ in measured if t < t_lost)
    assert t_lost - last_before <= LINK_TIMEOUT_S + 2 * TICK_S  # detected within the timeout

    commands = track(run_back.commands)
    assert not [t for t, _ in commands if t_lost < t < t_back]  # nothing sent while lost
    before = [q for t, q in commands if t < t_lost][-1]
    after = [q for t, q in commands if t >= t_back]
    arm_back = np.concatenate([hdt.initial_joints, hdt.hand_initial])
    # The first command to the restarted arm is where it is, though the arm had been
    # elsewhere (at the left buoy) before: nothing jumps.
    assert np.max(np.abs(before[:7] - arm_back[:7])) > 0.05
    assert np.allclose(after[0], arm_back, atol=1e-6)
    steps = np.abs(np.diff(np.array(after), axis=0))
    assert np.max(steps[:, :7]) <= 0.5 * 2 * TICK_S + 1e-9  # within the velocity limit

    events = run_back.events.values
    link_events = [e for e in events if e["event"] == "link"]
    fresh = [e["fresh"] for e in link_events]
    # The first tick's status (no states yet, or already states: a race), then states,
    # lost at the kill, back.
    assert fresh in ([False, True, False, True], [True, False, True]), link_events


@pytest.mark.soak
def test_soak_two_minutes_at_120_hz_with_latency_jitter_and_loss(tmp_path):
    """120 s of control through 20 ms latency, 10 ms jitter and 2 % loss each way. The arm
    then stalls (stops publishing, still counts what comes) so every message is counted."""
    soak_s, loss = 120.0, 0.02
    port = free_port()
    sim = arm_sim(port, "--latency-ms", "20", "--jitter-ms", "10", "--loss", str(loss),
                  "--seed", "7", "--stall-after", str(soak_s + 2.0), "--stall-for", "60",
                  "--duration", str(soak_s + 6.0), "--stats", str(tmp_path / "sim.json"))
    run = console(port, tmp_path, soak_s + 4.0)
    rss: list[tuple[float, int]] = []
    try:
        started = run.wait_for("-> running", 30)
        while run.p.poll() is None:
            elapsed = time.monotonic() - started
            if elapsed > soak_s:
                break
            rss.append((elapsed, run.rss_kib()))
            time.sleep(5.0)
        assert run.finish(60) == 0, "\n".join(run.lines)
        assert sim.finish(60) == 0
    finally:
        sim.kill()
        run.kill()

    report = json.loads((tmp_path / "report.json").read_text())
    counts = json.loads((tmp_path / "sim.json").read_text())
    # Every command the console sent reached the arm's process; the injected loss alone
    # explains those the arm did not apply.
    assert counts["commands_received"] == report["commands_sent"]
    assert counts.get("commands_bad", 0) == 0
    assert counts["commands_received"] == (counts["commands_applied"]
                                           + counts.get("commands_lost", 0)
                                           + counts.get("commands_stalled", 0))
    n = counts["commands_received"]
    # Each tick sent one command or (link lost) withheld it; the loop kept its rate, bar
    # the machine's own stalls (the rate itself is `bench ui`'s business, not a test's).
    assert report["commands_sent"] + report["commands_withheld"] == report["ticks"]
    assert n >= 0.8 * soak_s / TICK_S
    sigma = math.sqrt(n * loss * (1 - loss))
    assert abs(counts["commands_lost"] - n * loss) < 5 * sigma
    # Every state the arm published reached the console.
    assert report["states_received"] == counts["states_published"]
    assert report["states_refused"] == {}
    # (Made before the console subscribed: published to nobody, counted apart.)
    assert counts["states_made"] == counts["states_published"] + counts.get("states_unheard", 0)
    # Link lost once, at the end (the stall), never during the soak; never a tracking fault.
    recorded = RecordedRun.load(tmp_path / "run.mcap")
    changes = states(recorded)
    after_start = [s for _, s in changes[[s for _, s in changes].index("running"):]]
    assert "tracking_fault" not in after_start, changes
    assert after_start.count("link_lost") == 1 and after_start[-1] == "link_lost", changes
    # Lost when the arm's states stopped (its stall), within the link's timeout; and they
    # had come all through the soak (the stall's time is the arm's clock, which started
    # before the console's: the console's own start, seconds on a busy machine, is off it).
    t_running = next(t for t, s in changes if s == "running")
    t_lost = [t for t, s in changes if s == "link_lost"][-1]
    last_state_s = float(recorded.measured.times_s[-1])
    assert 0.0 <= t_lost - last_state_s <= Params().link_timeout_s + 0.25
    assert last_state_s - t_running > soak_s - 10.0
    # No growth in memory once warmed up: the last samples against those at 30 s.
    warm = [kib for t, kib in rss if 25 <= t <= 35]
    late = [kib for t, kib in rss if t >= soak_s - 15]
    assert warm and late
    growth_mib = (np.median(late) - np.median(warm)) / 1024
    print(f"console RSS: {np.median(warm) / 1024:.1f} MiB at 30 s, "
          f"{np.median(late) / 1024:.1f} MiB at {soak_s:.0f} s")
    assert growth_mib < 8.0, rss


@pytest.mark.parametrize("program", [["--headless", "--duration", "1"], ["arm-sim"]])
@pytest.mark.parametrize("role", ["--zenoh-listen", "--zenoh-connect"])
def test_bad_zenoh_endpoint_is_a_clear_error(program, role):
    # Refused before any session: one waiting for its far end would retry it for ever.
    out = subprocess.run([sys.executable, "-m", "console", *program, "--link", "zenoh",
                          role, "tcp/999.1.2.3:1"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "'tcp/999.1.2.3:1' names no host" in out.stderr, out.stderr


def test_arm_sim_help_and_bad_loss():
    out = subprocess.run([sys.executable, "-m", "console", "arm-sim", "--loss", "1.5"],
                         cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--loss" in out.stderr


def test_the_browser_shows_a_lost_link_in_red_and_clears_it(browser, tmp_path, hdt):
    port = free_port()
    sim = arm_sim(port)
    app = ConsoleApp(hdt, Params(), config(input_spec="gizmo", port=free_port(), auto_start=False,
        sessions=tmp_path, camera_port=free_port(), watch_port=free_port(),
        zenoh=ZenohOptions(connect=(f"tcp/127.0.0.1:{port}",))))
    try:
        page = browser.new_page(viewport=VIEW)
        page.goto(app.url)
        alert = page.locator(".console-alert")

        def state() -> State:
            return app.probe.snapshot().tick.state

        wait_for(page, lambda: state() is State.WAITING, 20)
        page.get_by_text("Link: zenoh").first.wait_for(timeout=20_000)
        assert alert.count() == 0
        sim.kill()
        wait_for(page, lambda: state() is State.LINK_LOST, 5)
        alert.wait_for(timeout=5000)
        assert "Link to the arm lost" in alert.inner_text()  # the fault says itself
        colour = alert.evaluate("e => getComputedStyle(e).backgroundColor")
        assert colour == "rgb(198, 40, 40)"  # red
        sim = arm_sim(port)
        wait_for(page, lambda: state() is State.WAITING, 20)
        wait_for(page, lambda: alert.count() == 0)
        page.close()
    finally:
        app.close()
        sim.kill()
