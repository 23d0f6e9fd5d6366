"""A Zenoh router as its own process, for the tests: the topology of a vehicle network
(the router on the vehicle, the console and the arm's driver both connecting to it), which is
also what ``ros2 run rmw_zenoh_cpp rmw_zenohd`` runs. Usage: ``python zenoh_router.py
ENDPOINT``; prints "router ready" and runs until killed."""

from __future__ import annotations

import json
import signal
import sys
import threading

import zenoh


def main(endpoint: str) -> None:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with zenoh.open(cfg):
        print("router ready", flush=True)
        stop.wait()


if __name__ == "__main__":
    main(sys.argv[1])
