"""Attack: the Zenoh link (issue 19, finding 5). The console listens on nothing the options
do not name; a process that publishes forged joint states on the vehicle's network makes
the console hold, never move the arm to them; and on a real network Zenoh's TLS and
user/password authentication keep strangers off (tested on loopback, certificates made
here with openssl)."""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from console.links.base import JointState
from console.links.ros_cdr import encode_joint_state
from console.links.zenoh_link import ZenohOptions, open_session
from console.recording.recorded_run import RecordedRun
from console.robots import load_robot
from console.web.ports import free_port
from tests.processes import Proc

TICK_S = 1 / 120


def listening_ports(pid: int) -> set[int]:
    """The TCP ports a process listens on (from /proc: its socket inodes in LISTEN)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                ports.add(int(fields[1].split(":")[1], 16))
    return ports


def arm_sim(*args: str) -> Proc:
    sim = Proc(["arm-sim", *args])
    sim.wait_for("arm-sim ready", 30)
    return sim


def headless_console(tmp: Path, *args: str, seconds: float = 12.0) -> Proc:
    return Proc(["--headless", "--input", "demo", "--auto-start", "--link", "zenoh",
                 "--duration", str(seconds), "--record", str(tmp / "run.mcap"),
                 "--report", str(tmp / "report.json"), *args])


def test_a_console_that_connects_listens_on_nothing(tmp_path):
    port = free_port()
    sim = arm_sim("--zenoh-listen", f"tcp/127.0.0.1:{port}")
    run = headless_console(tmp_path, "--zenoh-connect", f"tcp/127.0.0.1:{port}")
    try:
        run.wait_for("-> running", 30)
        assert listening_ports(run.p.pid) == set()
        assert port in listening_ports(sim.p.pid)  # the arm's end listens, as told
        assert run.finish(30) == 0
    finally:
        run.kill()
        sim.kill()
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["states_received"] > 500


def test_forged_joint_states_make_the_console_hold_not_follow(tmp_path):
    """Someone on the vehicle's network publishes joint states 2.8 rad from the arm's,
    through the arm computer's own listener, at half the arm's rate: the console sees the
    arm's states and the forged ones in turn, and holds all the same."""
    port = free_port()
    hdt = load_robot("hdt_adroit")
    sim = arm_sim("--zenoh-listen", f"tcp/127.0.0.1:{port}")
    run = headless_console(tmp_path, "--zenoh-connect", f"tcp/127.0.0.1:{port}",
                           seconds=20.0)
    forger = None
    stop = threading.Event()
    try:
        run.wait_for("-> running", 30)
        # Only now, with arm-sim surely listening: a session opened before is left to
        # Zenoh's reconnect backoff, which on a loaded machine outlasted the wait below.
        forger = open_session(ZenohOptions(connect=(f"tcp/127.0.0.1:{port}",)))
        q = np.concatenate([hdt.initial_joints, hdt.hand_initial])
        q[0] += 2.8 if q[0] < 0 else -2.8
        publisher = forger.declare_publisher("joint_states")
        deadline = time.monotonic() + 20.0
        while not publisher.matching_status.matching:  # the route to the console is up
            assert time.monotonic() < deadline, "the forger never reached the console"
            time.sleep(0.05)

        def forge() -> None:
            while not stop.wait(1 / 60):
                publisher.put(encode_joint_state(JointState(
                    time.time(), hdt.joint_names, q, np.zeros(len(q)))))

        threading.Thread(target=forge, daemon=True).start()
        run.wait_for("-> pose_mismatch", 10)
        assert run.finish(30) == 0
    finally:
        stop.set()
        if forger is not None:
            forger.close()
        run.kill()
        sim.kill()
    recorded = RecordedRun.load(tmp_path / "run.mcap")
    commands = np.array(recorded.commands.values)
    times = recorded.commands.times_s
    steps = np.abs(np.diff(commands[:, :7], axis=0))
    dt = np.diff(times)[:, None]
    # Every command a velocity-limited step from the one before: the forged pose never
    # became the command (the console's own limit is 0.5 rad/s; a late tick may span two).
    assert np.all(steps <= 0.5 * np.maximum(dt, 2 * TICK_S) + 1e-6), steps.max()
    mismatch_at, why = next((t, m) for t, (s, m) in zip(recorded.states.times_s,
                                                     recorded.states.values, strict=True)
                            if s == "pose_mismatch")
    assert "a second source of joint states" in why, why
    assert recorded.commands.times_s[-1] <= mismatch_at + 2 * TICK_S  # then nothing sent


def make_certificates(folder: Path) -> None:
    """A CA and a server certificate for localhost / 127.0.0.1, with openssl."""
    def ssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    ssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
        "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=test vehicle CA")
    ssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
        "-keyout", "arm.key", "-out", "arm.csr", "-subj", "/CN=localhost")
    (folder / "san.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    ssl("x509", "-req", "-in", "arm.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "arm.pem", "-days", "2", "-extfile", "san.cnf")


def test_tls_and_a_password_keep_strangers_off_the_link(tmp_path):
    make_certificates(tmp_path)
    port = free_port()
    (tmp_path / "users.txt").write_text("console:console-secret\narm:arm-secret\n")
    (tmp_path / "arm.json5").write_text(json.dumps({
        "mode": "peer", "listen": {"endpoints": [f"tls/127.0.0.1:{port}"]},
        "transport": {
            "link": {"tls": {"listen_private_key": str(tmp_path / "arm.key"),
                             "listen_certificate": str(tmp_path / "arm.pem")}},
            "auth": {"usrpwd": {"user": "arm", "password": "arm-secret",
                                "dictionary_file": str(tmp_path / "users.txt")}}}}))

    def console_config(name: str, password: str) -> Path:
        path = tmp_path / name
        path.write_text(json.dumps({
            "connect": {"endpoints": [f"tls/localhost:{port}"]},
            "transport": {"link": {"tls": {"root_ca_certificate": str(tmp_path / "ca.pem")}},
                          "auth": {"usrpwd": {"user": "console", "password": password}}}}))
        return path

    sim = arm_sim("--zenoh-config", str(tmp_path / "arm.json5"))
    try:
        good = tmp_path / "good"
        good.mkdir()
        run = headless_console(good, "--zenoh-config",
                               str(console_config("console.json5", "console-secret")),
                               seconds=6.0)
        assert run.finish(60) == 0, run.lines
        report = json.loads((good / "report.json").read_text())
        assert report["states_received"] > 200 and report["final_state"] == "running"

        # A wrong password, and a plain TCP client, get nothing from the arm.
        for k, args in enumerate((["--zenoh-config",
                                   str(console_config("wrong.json5", "guess"))],
                                  ["--zenoh-connect", f"tcp/127.0.0.1:{port}"])):
            bad = tmp_path / f"bad{k}"
            bad.mkdir()
            stranger = headless_console(bad, *args, seconds=4.0)
            code = stranger.finish(60)
            said = "\n".join(stranger.lines)
            if code == 0:
                report = json.loads((bad / "report.json").read_text())
                assert report["states_received"] == 0 and report["commands_sent"] == 0, said
            else:
                assert code == 2 and "cannot open the Zenoh session" in said, said
    finally:
        sim.kill()


@pytest.mark.parametrize("bad", ["{ not json5", '{"mode": "router", "listen": 7}'])
def test_a_broken_zenoh_config_is_a_clear_error(tmp_path, bad):
    path = tmp_path / "z.json5"
    path.write_text(bad)
    run = Proc(["--headless", "--input", "demo", "--link", "zenoh", "--zenoh-config",
                str(path), "--duration", "1"])
    assert run.finish(30) == 2
    assert any("Zenoh configuration" in line or "cannot open the Zenoh session" in line
               for line in run.lines), run.lines
