"""End to end, as a user runs it: real processes, a replayed recording, an MCAP file."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import numpy as np
import pytest

from console.recording.mcap_recorder import joint_positions, read_hand_frames, read_topic
from console.robots import load_robot
from console.web.ports import free_port

TOPICS = ["/joint_commands", "/joint_states", "/target_pose", "/ee_pose", "/console/state",
          "/hand"]


def run_console(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "console", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def grab_run(leap_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "grab.mcap"
    proc = run_console("--headless", "--input", f"replay:{leap_dir / 'grab.json.gz'}",
                       "--auto-start", "--record", str(out), "--speed", "2", "--quiet")
    return proc, out


def test_replay_exits_zero_when_the_input_ends(grab_run):
    proc, _ = grab_run
    assert proc.returncode == 0, proc.stderr
    assert "waiting -> running" in proc.stdout
    assert "done:" in proc.stdout


def test_recording_has_every_topic_with_ros2_types(grab_run):
    from mcap.reader import make_reader

    _, path = grab_run
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.header if hasattr(summary, "header") else True
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == {
        "/joint_commands": "sensor_msgs/msg/JointState",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/target_pose": "geometry_msgs/msg/PoseStamped",
        "/ee_pose": "geometry_msgs/msg/PoseStamped",
        "/console/state": "std_msgs/msg/String",
        "/hand": "std_msgs/msg/String",
        # JSON events; every run has at least one: the link's status at the first tick.
        "/console/events": "std_msgs/msg/String",
    }
    for c in summary.channels.values():
        assert c.message_encoding == "cdr"


def test_recorded_commands_are_safe_and_the_states_are_logged(grab_run, leap_dir):
    _, path = grab_run
    hdt = load_robot("hdt_adroit")
    cmds = read_topic(path, "/joint_commands")
    assert list(cmds[0][1].name) == list(hdt.joint_names)
    q = joint_positions(cmds)
    lower = np.concatenate([hdt.kinematics.lower, hdt.hand_lower])
    upper = np.concatenate([hdt.kinematics.upper, hdt.hand_upper])
    assert np.all(q >= lower - 1e-12) and np.all(q <= upper + 1e-12)
    t = np.array([c[0] - cmds[0][0] for c in cmds]) * 1e-9  # integer ns first: float64
    # cannot hold a POSIX time in ns to better than ~0.25 us
    dq = np.abs(np.diff(q[:, :7], axis=0)) / np.diff(t)[:, None]
    assert np.all(dq <= 0.5 + 1e-6)
    states = [json.loads(m.data) for _, m in read_topic(path, "/console/state")]
    assert states[0]["state"] == "waiting"
    assert states[0]["message"].startswith("Place your right hand")
    assert "running" in [s["state"] for s in states]
    poses = read_topic(path, "/ee_pose")
    assert poses[0][1].header.frame_id == "base_link"
    measured = read_topic(path, "/joint_states")
    assert len(measured) == len(cmds)
    # Every input frame is kept, as received.
    hands = list(read_hand_frames(path))
    with __import__("gzip").open(leap_dir / "grab.json.gz", "rt") as fh:
        n_frames = len(json.load(fh)["frames"])
    assert len(hands) == n_frames


def test_an_mcap_recording_replays(grab_run, tmp_path):
    _, path = grab_run
    again = tmp_path / "again.mcap"
    proc = run_console("--headless", "--input", f"replay:{path}", "--auto-start", "--record",
                       str(again), "--speed", "4", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert len(list(read_hand_frames(again))) == len(list(read_hand_frames(path)))


def test_the_demo_operator_runs_for_a_duration():
    proc = run_console("--headless", "--input", "demo", "--auto-start", "--duration", "6")
    assert proc.returncode == 0, proc.stderr
    assert "waiting -> running" in proc.stdout
    assert "rejected frames: none" in proc.stdout


def test_bad_arguments_are_refused_clearly(tmp_path):
    proc = run_console("--headless", "--input", "replay:/no/such/file.json.gz")
    assert proc.returncode == 2 and "no such recording" in proc.stderr
    proc = run_console("--headless", "--robot", "nope")
    assert proc.returncode == 2 and "unknown robot" in proc.stderr
    proc = run_console("--headless", "--set", "alpha=7")
    assert proc.returncode == 2 and "alpha" in proc.stderr
    bad = tmp_path / "p.json"
    bad.write_text("{")
    proc = run_console("--headless", "--params", str(bad))
    assert proc.returncode == 2 and "not valid JSON" in proc.stderr
    # A URDF that is missing, or is not one: the reason in one line, no parser output.
    broken = tmp_path / "arm.urdf"
    broken.write_text("<robot name='x'><link")
    for urdf, reason in ((tmp_path / "nope.urdf", "no such URDF file"),
                         (broken, "not a readable URDF")):
        proc = run_console("--headless", "--urdf", str(urdf))
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert proc.returncode == 2 and len(lines) == 1 and reason in lines[0], proc.stderr


def test_a_browser_console_whose_input_cannot_start_says_why_in_one_line(tmp_path):
    """Before any server starts: no viser banner, no traceback, exit 2."""
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    try:
        cases = [(["--input", "webcam", "--web-port", str(blocker.getsockname()[1])],
                  "address already in use"),
                 (["--input", "replay:/no/such/file.json.gz"], "no such recording"),
                 (["--input", "bogus"], "use gizmo, demo, leap, webcam, gamepad, xr or replay")]
        for args, reason in cases:
            proc = run_console(*args, "--port", str(free_port()), "--sessions",
                               str(tmp_path))
            assert proc.returncode == 2, proc.stderr
            lines = [line for line in proc.stderr.splitlines() if line.strip()]
            assert len(lines) == 1 and lines[0].startswith("error:") and reason in lines[0]
            assert "viser" not in proc.stdout and "Traceback" not in proc.stderr
            assert "Error:" not in lines[0]  # the reason, not the exception's class
    finally:
        blocker.close()


def test_help_documents_every_option():
    proc = run_console("--help")
    assert proc.returncode == 0
    for opt in ["--robot", "--urdf", "--robot-settings", "--input", "--speed", "--headless",
                "--auto-start", "--duration", "--record", "--rate", "--params", "--set",
                "--quiet", "--host", "--port", "--settings-name", "--report"]:
        assert opt in proc.stdout
    proc = run_console("bench", "ik", "--help")
    assert proc.returncode == 0 and "--n" in proc.stdout


def test_the_browser_console_records_too(tmp_path):
    import signal
    import time


    out = tmp_path / "ui.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "console", "--port", str(free_port()),
                             "--record", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if line.startswith("console at "):
                break
        time.sleep(3)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    assert proc.returncode == 0
    assert len(read_topic(out, "/joint_commands")) > 200
    assert len(list(read_hand_frames(out))) > 200


def test_a_headless_console_whose_web_page_port_is_taken_says_why_in_one_line(tmp_path):
    blocker = socket.socket()
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    try:
        proc = run_console("--headless", "--input", "webcam", "--duration", "2",
                           "--web-port", str(blocker.getsockname()[1]))
        assert proc.returncode == 2, proc.stderr
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
        assert "address already in use" in lines[0] and "Traceback" not in proc.stderr
    finally:
        blocker.close()


def test_a_console_stopped_while_it_starts_says_so_in_one_line(tmp_path):
    """SIGTERM during start-up (systemd giving up, a user's Ctrl-C): no traceback, and
    nothing of the console left running."""
    import signal
    import time

    from console.robots.paths import REPO_ROOT

    for wait_s in (1.0, 3.0, 6.0):  # in the imports, the loop's start, the servers'
        proc = subprocess.Popen(
            [sys.executable, "-m", "console", "--sim", "mujoco", "--port", str(free_port()),
             "--watch-port", str(free_port()), "--web-port", str(free_port()),
             "--camera-port", str(free_port()), "--sessions", str(tmp_path)],
            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(wait_s)
        proc.send_signal(signal.SIGTERM)
        try:
            out, err = proc.communicate(timeout=60)
        finally:
            proc.kill()  # (a console still there after 60 s fails the test, and goes)
        assert "Traceback" not in err, err
        if "console at http://" in out:
            continue  # it had started: stopped as after any SIGTERM
        lines = [line for line in err.splitlines() if line.strip()]
        assert lines and lines[-1] == "stopped (SIGTERM) while starting", err
