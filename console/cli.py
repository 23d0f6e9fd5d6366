"""Command line: ``python -m console [options]`` and ``python -m console bench ...``."""

from __future__ import annotations

import argparse
import json
import logging
import os
import secrets
import sys
from pathlib import Path
from typing import Any

from console.config import (
    CONSOLE_PORT,
    LOOP_RATE_HZ,
    ConsoleConfig,
    LinkConfig,
    LoopConfig,
    ReachOptions,
    RunConfig,
    TrialOptions,
    WebConfig,
)
from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.links.zenoh_link import ZenohOptions, add_zenoh_arguments, zenoh_options_from
from console.params import PRESETS, Params, load_params, params_from_dict
from console.pipeline.trial import HOLD_S, TIME_LIMIT_S, Buoy, TrialSpec
from console.robots.config import Robot, available_robots, load_robot
from console.runtime.priority import LOOP_NICE, raise_priority
from console.web.ports import CAMERA_PORT
from console.web.tls import TlsError, TlsFiles, certificate_for
from console.web.watch_socket import DEFAULT_PORT as WATCH_PORT


def _parse_set(items: list[str]) -> dict[str, str | float | bool]:
    out: dict[str, str | float | bool] = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        v: str | float | bool = value
        if value.lower() in ("true", "false"):
            v = value.lower() == "true"
        else:
            try:
                v = float(value)
            except ValueError:
                v = value
        out[name.strip()] = v
    return out


def build_parser() -> argparse.ArgumentParser:
    """``python -m console [options]`` (the console) and its commands, each one parser;
    the console's options (``console_options``) shared with ``trial``."""
    console = console_options()
    p = argparse.ArgumentParser(
        prog="python -m console", parents=[console],
        description="Gesture teleoperation console: a hand over a tracker drives a "
                    "manipulator arm through filters, inverse kinematics and smoothing.",
        epilog="Each command's own options: python -m console COMMAND --help.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND",
                           title="commands (without one: the console)")
    add_trial_parser(sub, console)
    add_bench_parser(sub)
    for name, says in PASSED_ON.items():  # (listed here; their own parsers read them)
        sub.add_parser(name, help=says, add_help=False)
    return p


# The commands whose modules parse their own options (see each one's --help).
PASSED_ON = {
    "arm-sim": "the simulated arm as its own process at the far end of a Zenoh link",
    "replay": "a recording played back in the browser: python -m console replay FILE.mcap",
    "leap-service": "a Leap recording served as the Leap service's WebSocket",
}


def console_options() -> argparse.ArgumentParser:
    """The console's options as a parent parser (no help of its own): the robot and its
    input, the arm, the loop, the web servers and what a run keeps."""
    p = argparse.ArgumentParser(add_help=False)
    _add_console_arguments(p)
    return p


def _add_console_arguments(p: argparse.ArgumentParser) -> None:
    robot = p.add_argument_group("the robot, its hand input and the pipeline")
    robot.add_argument("--robot", default="hdt_adroit",
                       help="robot by name (default hdt_adroit; known: "
                            f"{', '.join(available_robots())})")
    robot.add_argument("--urdf", type=Path,
                       help="any other arm's URDF; settings come from a robot.toml beside it, "
                            "from --robot-settings, or are inferred (root to last link)")
    robot.add_argument("--robot-settings", type=Path, metavar="TOML",
                       help="a robot settings file (see robot_description/*/robot.toml)")
    robot.add_argument("--input", default="demo", metavar="SPEC",
                       help="hand source: 'demo' (scripted operator, default), 'leap' (the Leap "
                            "Motion service, see --leap-url), 'webcam' (hand tracking in a "
                            "browser tab, MediaPipe), 'gamepad' (jog with a gamepad in a browser "
                            "tab), 'xr' (hand tracking in a VR/AR headset's browser, WebXR; "
                            "see --tls), 'gizmo' (drag the target in the browser) or "
                            "'replay:FILE' (a "
                            "Leap .json.gz recording or a console .mcap; replay:grab, replay:wave "
                            "... the recordings that come with the console)")
    robot.add_argument("--leap-url", default=LEAP_URL, metavar="URL",
                       help=f"the Leap service's WebSocket (default {LEAP_URL}); "
                            "`python -m console leap-service FILE` serves a recording there")
    robot.add_argument("--speed", type=float, default=1.0,
                       help="replay speed factor (default 1: the recorded timing)")
    robot.add_argument("--preset", choices=list(PRESETS), default="adaptive",
                       help="the pipeline's preset: 'adaptive' (default: One Euro filter, "
                            "jerk-limited output, follows the nearest pose out of reach) or "
                            "'study' (exactly the study's filters and values)")
    robot.add_argument("--params", type=Path, metavar="JSON",
                       help="load pipeline parameters from a settings file (instead of the "
                            "preset)")
    robot.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                       help="override one pipeline parameter (repeatable), e.g. --set alpha=0.3; "
                            f"names: {', '.join(Params().to_dict())}")
    loop = p.add_argument_group("the control loop")
    loop.add_argument("--headless", action="store_true",
                      help="run without the browser UI, printing status to the terminal")
    loop.add_argument("--auto-start", action="store_true",
                      help="start (as if S were pressed) once a right hand is seen")
    loop.add_argument("--duration", type=float, metavar="S",
                      help="stop after S seconds (needed for endless inputs such as demo)")
    loop.add_argument("--rate", type=float, default=LOOP_RATE_HZ,
                      help=f"control loop rate, Hz (default {LOOP_RATE_HZ:g})")
    loop.add_argument("--loop-nice", type=int, default=LOOP_NICE, metavar="N",
                      help=f"the control loop's process runs at this nice value when allowed "
                           f"(default {LOOP_NICE}: ahead of a browser drawing in software on the "
                           "same cores; needs root or CAP_SYS_NICE, else it says so and runs on; "
                           "0 to leave it)")
    loop.add_argument("--quiet", action="store_true", help="print state changes only")
    link = p.add_argument_group("the arm")
    link.add_argument("--link", choices=["sim", "zenoh", "reach"], default="sim",
                      help="the arm: 'sim' (the simulated arm, in the console's control "
                           "loop, default), 'zenoh' (a ROS 2 driver's controllers over Zenoh: "
                           "see --command-interface; `python -m console arm-sim` or "
                           "zenoh-bridge-ros2dds and a ROS 2 driver at the other end) or "
                           "'reach' (a Reach Alpha 5 or Bravo 7 over its own protocol: "
                           "--reach-udp or --reach-serial)")
    link.add_argument("--reach-udp", metavar="HOST:PORT",
                      help="with --link reach: the arm's address (the Bravo's own: "
                           "192.168.2.3:6789)")
    link.add_argument("--reach-serial", metavar="DEVICE",
                      help="with --link reach: the serial device (115200 8N1), e.g. "
                           "/dev/ttyUSB0")
    link.add_argument("--reach-rs485", action="store_true",
                      help="with --reach-serial: the line is RS-485, half duplex (nothing "
                           "sent while the devices answer; a slower cycle)")
    link.add_argument("--sim", choices=["servo", "mujoco"], default="servo",
                      help="the embedded simulated arm: 'servo' (each joint a servo model; "
                           "default) or 'mujoco' (physics: the arm pushed against a buoy or the "
                           "vehicle stops short, contacts recorded)")
    link.add_argument("--no-camera", action="store_true",
                      help="with --sim mujoco: render no camera images")
    add_zenoh_arguments(link, "connect")
    web = p.add_argument_group("the web servers and who may reach them")
    web.add_argument("--host", default="127.0.0.1", help="browser console address (default "
                     "127.0.0.1)")
    web.add_argument("--port", type=int, default=CONSOLE_PORT,
                     help=f"browser console port (default {CONSOLE_PORT}); a taken port is "
                          "an error")
    web.add_argument("--web-port", type=int, default=WEB_PORT,
                     help=f"port of the webcam and gamepad pages (default {WEB_PORT})")
    web.add_argument("--camera-port", type=int, default=CAMERA_PORT,
                     help="port of the camera's frames to the console's tabs, when a camera "
                          f"may come (default {CAMERA_PORT})")
    web.add_argument("--watch-port", type=int, default=WATCH_PORT,
                     help="the control loop's watch socket (default %(default)s): each tab "
                          "reports there what it shows (the arm holds while the tab in "
                          "control shows nothing fresh) and may stop the arm there, whatever "
                          "the UI process does")
    web.add_argument("--token", metavar="TOKEN",
                     help="access token (at least 12 characters) a browser tab must give "
                          "before any control appears (a wrong one sees the scene only), and "
                          "the key of the webcam and gamepad pages of a headless console; "
                          "generated and printed when --host is not a loopback address and "
                          "none is given")
    web.add_argument("--allow-origin", action="append", default=[], metavar="HOST",
                     help="another name this console is reached by (a DNS name of this "
                          "machine, say): pages from http(s)://HOST:PORT may connect "
                          "(repeatable; the address it listens on, and for a loopback address "
                          "localhost, are always accepted)")
    web.add_argument("--tls", action="store_true",
                     help="serve the console and its web pages (webcam, gamepad, headset) "
                          "over HTTPS: WebXR needs it from another machine. A self-signed "
                          "certificate is made at first start in the --sessions folder's tls/ "
                          "(its fingerprint printed), or give --tls-cert and --tls-key")
    web.add_argument("--tls-cert", type=Path, metavar="PEM",
                     help="with --tls: the certificate (chain) to serve")
    web.add_argument("--tls-key", type=Path, metavar="PEM",
                     help="with --tls: its private key")
    web.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                     help="also serve the run live to Foxglove (Foxglove WebSocket protocol) on "
                          "127.0.0.1:PORT (default 8765): the arm, /tf, joint commands and "
                          "states, poses, state, events and the parameters (read-only)")
    run = p.add_argument_group("what a run keeps")
    run.add_argument("--record", type=Path, metavar="OUT.mcap",
                     help="record the run to MCAP (ROS 2 encoding: Foxglove, PlotJuggler); "
                          "'auto': a time-stamped file in the --sessions folder")
    run.add_argument("--settings-name", default="console_settings", metavar="NAME",
                     help="the name the panel's Save / Load settings use at first; settings "
                          "are kept in the --sessions folder's settings/ (NAME.json)")
    run.add_argument("--sessions", type=Path, default=Path("sessions"),
                     help="the folder whose trials.json keeps buoy-trial results across runs "
                          "(default ./sessions)")
    run.add_argument("--report", type=Path, metavar="JSON",
                     help="on exit, write the run's figures as JSON (headless: ticks and "
                          "link message counts; with the browser: the loop's timing, for "
                          "`bench ui`)")

def access_token(args: argparse.Namespace) -> str | None:
    """The token the command line gives, or one generated when the console listens on
    another address than loopback; None on loopback without one. ValueError when short."""
    from console.web.token import token_for

    return token_for(args.host, args.token)


def page_key(args: argparse.Namespace) -> str | None:
    """A headless console's key for its webcam, gamepad and headset pages: None on
    loopback without a token (any page of its own origin drives the arm), else a random
    key of its own, printed with the page's address; never the access token, which would
    then sit in the page's address (and the browser's history)."""
    from console.web.origin import is_loopback

    if args.token is None and is_loopback(args.host):
        return None
    return secrets.token_urlsafe(16)


def zenoh_options(args: argparse.Namespace) -> ZenohOptions | None:
    """The Zenoh session the command line asks for; None with the embedded link."""
    return zenoh_options_from(args, "connect") if args.link == "zenoh" else None


def record_path(args: argparse.Namespace) -> Path | None:
    """``--record auto``: sessions/run-YYYYmmdd-HHMMSS.mcap (never over an older file)."""
    if args.record is None or str(args.record) != "auto":
        return Path(args.record) if args.record is not None else None
    from console.recording.mcap_recorder import session_recording_path

    return session_recording_path(args.sessions)


def web_tls(args: argparse.Namespace) -> TlsFiles | None:
    """The web pages' certificate (--tls), made or checked now, before anything starts;
    its fingerprint printed. TlsError (a ValueError) when it cannot be used."""
    if not args.tls:
        if args.tls_cert is not None or args.tls_key is not None:
            raise TlsError("--tls-cert and --tls-key need --tls")
        return None
    from console.web.origin import server_names

    names = tuple(sorted(server_names(args.host, args.allow_origin)))
    files, made = certificate_for(args.sessions, names, args.tls_cert, args.tls_key)
    print(f"HTTPS (the console and its web pages) with {files.cert}"
          + (" (made now)" if made else "")
          + f"; SHA-256 fingerprint {files.fingerprint()}", flush=True)
    return files


def console_config(args: argparse.Namespace, *, browser: bool,
                   trial: TrialOptions | None = None) -> ConsoleConfig:
    """The one configuration the command line gives (``console.config``), read once: for
    the browser console (``browser``) or a headless run. ValueError (a short token, TLS
    files that cannot be used, ...) with the reason."""
    token = access_token(args)  # (a short --token is an error here, headless too)
    web = WebConfig(
        host=args.host, port=args.port, web_port=args.web_port, camera_port=args.camera_port,
        # Headless, nobody watches the arm, and a web page needs the run's own key.
        watch_port=args.watch_port if browser else None, token=token,
        page_key=None if browser else page_key(args), allow_origins=tuple(args.allow_origin),
        tls=web_tls(args), foxglove_port=args.foxglove)
    link = LinkConfig(zenoh=zenoh_options(args), sim=args.sim, camera=not args.no_camera,
                      reach=reach_options(args))
    loop = LoopConfig(
        input_spec=args.input, rate_hz=args.rate, loop_nice=args.loop_nice,
        # In the browser the demo operator starts by itself (the arm still waits for a tab
        # in control); a headless trial starts the arm itself, once the hand is seen.
        auto_start=(args.input == "demo" or args.auto_start) if browser
        else args.auto_start and trial is None,
        leap_url=args.leap_url, speed=args.speed,
        duration_s=args.duration if trial is None else None)
    quiet = args.quiet or (trial is not None and getattr(args, "json", False))
    headless_trial = trial is not None and not browser  # (it reports in its result)
    run = RunConfig(record=record_path(args), report=None if headless_trial else args.report,
                    sessions=args.sessions, settings_name=args.settings_name,
                    trial=trial if browser else None, quiet=quiet)
    return ConsoleConfig(web, link, loop, run)


def _point(text: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from exc
    return (x, y, z)


def add_trial_parser(sub: Any, console: argparse.ArgumentParser) -> None:
    """``trial``: its own options first, then the console's (all of them apply)."""
    p = sub.add_parser(
        "trial", parents=[console], help="the study's buoy trial, timed and kept",
        description="The study's buoy trial: touch the left buoy, stay in contact 10 s, "
                    "touch the right buoy; over 5 min 30 s fails. Headless, it starts the "
                    "arm and the trial by itself and stops when the trial ends; in the "
                    "browser, the trial starts once the arm runs.")
    p.add_argument("--operator", default="anonymous", help="who is operating (for the results)")
    p.add_argument("--no-save", action="store_true", help="do not keep the result")
    p.add_argument("--left-buoy", type=_point, metavar="X,Y,Z",
                   help="the left buoy's centre, base frame (default: the robot's settings); "
                        "write --left-buoy=-0.3,0.1,-0.6 when it starts with a minus")
    p.add_argument("--right-buoy", type=_point, metavar="X,Y,Z", help="the right buoy's centre")
    p.add_argument("--buoy-radius", type=float, metavar="M", help="both buoys' radius")
    p.add_argument("--hold", type=float, default=HOLD_S,
                   help=f"seconds in contact with the left buoy (default {HOLD_S:g})")
    p.add_argument("--time-limit", type=float, default=TIME_LIMIT_S, metavar="S",
                   help=f"a trial not done by then fails (default {TIME_LIMIT_S:g})")
    p.add_argument("--json", action="store_true",
                   help="print only the result, as one JSON object")


def trial_spec(robot_trial: TrialSpec | None, args: argparse.Namespace) -> TrialSpec:
    """The robot's buoys with the command line's changes."""
    if robot_trial is None and (args.left_buoy is None or args.right_buoy is None):
        raise ValueError("this robot has no [trial] buoys in its settings: give "
                         "--left-buoy and --right-buoy")
    radius = args.buoy_radius if args.buoy_radius is not None else (
        robot_trial.left.radius_m if robot_trial is not None else 0.05)
    left = args.left_buoy or (robot_trial.left.centre_m if robot_trial else None)
    right = args.right_buoy or (robot_trial.right.centre_m if robot_trial else None)
    assert left is not None and right is not None
    return TrialSpec(Buoy("left", left, radius), Buoy("right", right, radius),
                     hold_s=args.hold, time_limit_s=args.time_limit)


def run_trial_command(args: argparse.Namespace) -> int:
    try:
        params, robot = _params_and_robot(args)
        trial = TrialOptions(trial_spec(robot.settings.trial, args), operator=args.operator,
                             sessions=None if args.no_save else args.sessions)
        if args.headless and args.input == "gizmo":
            raise ValueError("the gizmo input needs the browser console (drop --headless)")
        config = console_config(args, browser=not args.headless, trial=trial)
        say_command_plan(config, robot)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not args.headless:
        return _serve(config, params, robot)
    from console.runner import run_trial_headless

    out = open(os.devnull, "w") if args.json else sys.stdout  # noqa: SIM115
    print(raise_priority(config.loop.loop_nice), file=out, flush=True)
    try:
        code, result = run_trial_headless(robot, params, config, trial, out=out)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        if out is not sys.stdout:
            out.close()
    if args.json:
        print(json.dumps(result))
    else:
        print(f"trial {result.get('outcome')}: left buoy {result.get('left_buoy_s')} s, "
              f"total {result.get('total_s')} s" + (f" ({result['reason']})"
                                                    if result.get("reason") else ""))
    return code


def say_command_plan(config: ConsoleConfig, robot: Robot) -> None:
    """With the Zenoh link: which controllers the robot's commands go to, said now (and a
    plan the robot's joints do not fit refused now, ValueError, before anything starts);
    with the Reach link, a robot that is no Reach arm refused now."""
    if config.link.zenoh is not None:
        from console.links.zenoh_link import robot_plan

        print(f"ROS 2 commands: {robot_plan(config.link.zenoh, robot).describe()}",
              flush=True)
    if config.link.reach is not None:
        from console.reach import ARMS

        if robot.name not in ARMS:
            raise ValueError(f"--link reach drives a Reach arm (--robot "
                             f"{' or '.join(ARMS)}), not {robot.name}")


def reach_options(args: argparse.Namespace) -> ReachOptions | None:
    """With --link reach, where the arm is; SystemExit-free: ValueError with the reason
    for options that do not make a Reach link (or name one without it)."""
    said = args.reach_udp is not None or args.reach_serial is not None or args.reach_rs485
    if args.link != "reach":
        if said:
            raise ValueError("--reach-udp, --reach-serial and --reach-rs485 need --link reach")
        return None
    if (args.reach_udp is None) == (args.reach_serial is None):
        raise ValueError("--link reach needs one of --reach-udp HOST:PORT and "
                         "--reach-serial DEVICE")
    if args.reach_rs485 and args.reach_serial is None:
        raise ValueError("--reach-rs485 is a serial line's: give --reach-serial")
    if args.reach_udp is not None:
        from console.links.reach_link import parse_udp

        parse_udp(args.reach_udp)
    return ReachOptions(udp=args.reach_udp, serial=args.reach_serial, rs485=args.reach_rs485)


def _params_and_robot(args: argparse.Namespace) -> tuple[Params, Robot]:
    params = load_params(args.params) if args.params else PRESETS[args.preset]
    if args.set:
        params = params_from_dict({**params.to_dict(), **_parse_set(args.set)})
    robot = load_robot(args.robot, args.urdf, args.robot_settings)
    return params, robot


def _serve(config: ConsoleConfig, params: Params, robot: Robot) -> int:
    from console.ui.serve import serve
    from console.web.ports import PortTaken

    try:
        return serve(robot, params, config)
    except (PortTaken, RuntimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def add_bench_parser(commands: Any) -> None:
    """``bench``: each benchmark a command of its own."""
    p = commands.add_parser("bench", help="benchmarks of the real control path",
                            description="Benchmarks of the real control path.")
    sub = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    ik = sub.add_parser("ik", help="IK vs TRAC-IK on the same random reachable targets")
    ik.add_argument("--robot", default="hdt_adroit")
    ik.add_argument("--n", type=int, default=1000, help="number of targets (default 1000)")
    ik.add_argument("--seed", type=int, default=0, help="random seed of the targets")
    ik.add_argument("--budget-ms", type=float, default=5.0, help="time budget per solve")
    ik.add_argument("--no-trac-ik", action="store_true", help="skip TRAC-IK")
    ik.add_argument("--json", action="store_true", help="print one JSON object")
    pl = sub.add_parser("pipeline", help="one frame from raw JSON to the command for the link")
    pl.add_argument("--robot", default="hdt_adroit")
    pl.add_argument("--n", type=int, default=2000, help="number of frames (default 2000)")
    pl.add_argument("--json", action="store_true", help="print one JSON object")
    ui = sub.add_parser("ui", help="loop rate and scene latency with a headless browser "
                                   "connected")
    ui.add_argument("--robot", default="hdt_adroit")
    ui.add_argument("--seconds", type=float, default=20.0,
                    help="each window's measuring time (default 20)")
    ui.add_argument("--runs", type=int, default=3,
                    help="windows without and with the browser, side by side (default 3)")
    ui.add_argument("--stall-ms", type=float, default=300.0,
                    help="how long the UI process is stopped in the last run (default 300)")
    ui.add_argument("--crashes", type=int, default=3,
                    help="loop-process kills, each restarted from the page (default 3)")
    ui.add_argument("--json", action="store_true", help="print one JSON object")
    ca = sub.add_parser("camera", help="the MuJoCo camera: render-to-browser latency, "
                                       "frames a second, late ticks with it on and off")
    ca.add_argument("--robot", default="hdt_adroit")
    ca.add_argument("--seconds", type=float, default=15.0,
                    help="each window's measuring time (default 15)")
    ca.add_argument("--runs", type=int, default=2,
                    help="windows with the camera off and on, alternating (default 2)")
    ca.add_argument("--fixed-dpr", type=float, metavar="RATIO",
                    help="also, in each run, a window with the 3D view drawn at this device "
                         "pixel ratio (viser's ?fixedDpr= page option), 0.5 say")
    ca.add_argument("--json", action="store_true", help="print one JSON object")
    fi = sub.add_parser("fidelity", help="lag, error, jitter, overshoot and joint "
                                         "acceleration per preset on ground-truth hands")
    fi.add_argument("--robot", default="hdt_adroit")
    fi.add_argument("--seeds", type=int, default=3,
                    help="noise draws per stream; figures are medians (default 3)")
    fi.add_argument("--presets", metavar="A,B",
                    help="only these comparison presets (adaptive and study always run)")
    fi.add_argument("--controllers", action="store_true",
                    help="the adaptive preset behind each ROS 2 controller arm-sim plays "
                         "(forward_position, joint_trajectory), side by side")
    fi.add_argument("--json", action="store_true", help="print one JSON object")
    hi = sub.add_parser("input", help="the loop's late ticks against hostile Leap services, "
                                      "side by side with a real one")
    hi.add_argument("--robot", default="hdt_adroit")
    hi.add_argument("--seconds", type=float, default=10.0,
                    help="each window's measuring time (default 10)")
    hi.add_argument("--runs", type=int, default=1,
                    help="rounds of every hostile service, each after a quiet window")
    hi.add_argument("--json", action="store_true", help="print one JSON object")
    es = sub.add_parser("estop", help="the e-stop's way to the loop, quiet and while "
                                      "signed-out clients flood the sign-in")
    es.add_argument("--robot", default="hdt_adroit")
    es.add_argument("--presses", type=int, default=20, help="e-stop presses per phase")
    es.add_argument("--sockets", type=int, default=8,
                    help="flooding sockets, each from its own loopback address")
    es.add_argument("--json", action="store_true", help="print one JSON object")


def main(argv: list[str] | None = None) -> int:
    from console.runtime.signals import stop_on_terminate

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s",
                        datefmt="%H:%M:%S")
    logging.getLogger("websockets").setLevel(logging.WARNING)  # not every open and close
    with stop_on_terminate():
        try:
            return _main(sys.argv[1:] if argv is None else argv)
        except KeyboardInterrupt as exc:
            # A signal before the console had started (what had started has been stopped
            # by the way out): one line, not a traceback.
            print(f"stopped ({exc or 'SIGINT'}) while starting", file=sys.stderr)
            return 130


def _main(argv: list[str]) -> int:
    if argv[:1] and argv[0] in PASSED_ON:  # the rest is theirs to read
        return _passed_on(argv[0], argv[1:])
    args = build_parser().parse_args(argv)
    if args.command == "bench":
        from console.bench.cli import run_bench

        return run_bench(args)
    if args.command == "trial":
        return run_trial_command(args)
    try:
        params, robot = _params_and_robot(args)
        if args.headless and args.input == "gizmo":
            raise ValueError("the gizmo input needs the browser console (drop --headless)")
        config = console_config(args, browser=not args.headless)
        say_command_plan(config, robot)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not args.headless:
        return _serve(config, params, robot)
    from console.runner import run_headless

    if args.input == "demo" and args.duration is None:
        print("note: the demo operator never ends; stop with Ctrl-C or give --duration",
              file=sys.stderr)
    # Headless, this process is the control loop's: raised before its threads start.
    print(raise_priority(config.loop.loop_nice), flush=True)
    try:
        return run_headless(robot, params, config)
    except (ValueError, RuntimeError, OSError) as exc:  # (a web page's port taken, say)
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _passed_on(command: str, argv: list[str]) -> int:
    if command == "arm-sim":
        from console.links.arm_sim import main as arm_sim

        return arm_sim(argv)
    if command == "replay":
        from console.ui.replay_viewer import main as replay_viewer

        return replay_viewer(argv)
    from console.inputs.leap_server import main as leap_service

    return leap_service(argv)
