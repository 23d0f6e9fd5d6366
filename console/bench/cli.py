"""``python -m console bench {ik,pipeline,ui,camera,fidelity,estop,input}``."""

from __future__ import annotations

import argparse
import json
import os
import platform

from console.robots.config import load_robot


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, " \
           f"Python {platform.python_version()}"


def run_bench(args: argparse.Namespace) -> int:
    try:
        robot = load_robot(args.robot)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}")
        return 2
    if args.bench == "ik":
        from console.bench.ik_bench import run_ik_bench

        if args.n < 1:
            print("error: --n must be >= 1")
            return 2
        result = run_ik_bench(robot, args.n, args.seed, args.budget_ms / 1e3,
                              with_trac_ik=not args.no_trac_ik)
    elif args.bench == "ui":
        from console.bench.ui_bench import run_ui_bench

        if args.runs < 1 or args.crashes < 0 or args.stall_ms < 0:
            print("error: --runs must be >= 1, --crashes and --stall-ms >= 0")
            return 2
        result = run_ui_bench(robot, args.seconds, runs=args.runs,
                              stall_s=args.stall_ms / 1e3, crashes=args.crashes)
    elif args.bench == "fidelity":
        from console.bench.fidelity_bench import run_controller_bench, run_fidelity_bench

        result = run_controller_bench(robot, args.seeds) if args.controllers else \
            run_fidelity_bench(robot, args.seeds,
                               args.presets.split(",") if args.presets else None)
    elif args.bench == "camera":
        from console.bench.camera_bench import run_camera_bench

        if args.runs < 1:
            print("error: --runs must be >= 1")
            return 2
        if args.fixed_dpr is not None and not 0.1 <= args.fixed_dpr <= 4.0:
            print("error: --fixed-dpr must be between 0.1 and 4")
            return 2
        result = run_camera_bench(robot, args.seconds, runs=args.runs,
                                  fixed_dpr=args.fixed_dpr)
    elif args.bench == "estop":
        from console.bench.estop_bench import run_estop_bench

        result = run_estop_bench(robot, args.presses, args.sockets)
    elif args.bench == "input":
        from console.bench.input_bench import run_input_bench

        if args.seconds <= 0 or args.runs < 1:
            print("error: --seconds must be > 0 and --runs >= 1")
            return 2
        result = run_input_bench(robot, args.seconds, args.runs)
    else:
        from console.bench.pipeline_bench import run_pipeline_bench

        result = run_pipeline_bench(robot, args.n)
    result["machine"] = machine()
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0
