"""viser silently moves to the next port when its port is taken; the console must not."""

from __future__ import annotations

import socket

CAMERA_PORT = 8091  # the camera's frames to the console's tabs (console.camera.server)


class PortTaken(RuntimeError):
    pass


def ensure_port_free(host: str, port: int, flag: str = "--port") -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            raise PortTaken(f"port {port} on {host} is taken ({exc.strerror}); stop whatever "
                            f"uses it or pass {flag}") from None


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def spare_port_args(host: str = "127.0.0.1") -> list[str]:
    """``--web-port``, ``--camera-port`` and ``--watch-port`` on free ports, for the benches
    and tests that start a console beside others (each has a fixed default)."""
    return ["--web-port", str(free_port(host)), "--camera-port", str(free_port(host)),
            "--watch-port", str(free_port(host))]
