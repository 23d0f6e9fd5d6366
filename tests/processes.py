"""Console processes for the tests: started as a user would (``python -m console ...``),
their output collected line by line as it comes."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

from console.robots.paths import REPO_ROOT


class Proc:
    """A child process whose output lines are collected as they come."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None) -> None:
        self.p = subprocess.Popen([sys.executable, "-m", "console", *args], cwd=REPO_ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  env=env)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line.rstrip())

    def wait_for(self, text: str, timeout_s: float) -> float:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines):
                return time.monotonic()
            if self.p.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + "\n".join(self.lines))

    def finish(self, timeout_s: float) -> int:
        code = self.p.wait(timeout=timeout_s)
        self._close_output()
        return code

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(timeout=5)
        self._close_output()

    def _close_output(self) -> None:
        """The output read to its end, then its pipe closed (not left to the collector)."""
        self._reader.join(timeout=2)
        if not self._reader.is_alive() and self.p.stdout is not None:
            self.p.stdout.close()

    def rss_kib(self) -> int:
        for line in Path(f"/proc/{self.p.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise AssertionError("no VmRSS")


def zenoh_router(endpoint: str) -> subprocess.Popen:
    """A Zenoh router process (``tests/zenoh_router.py``) listening at ``endpoint``,
    returned once it says it is ready."""
    p = subprocess.Popen([sys.executable, str(REPO_ROOT / "tests" / "zenoh_router.py"),
                          endpoint], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None and "router ready" in p.stdout.readline()
    return p


def stop_router(router: subprocess.Popen, *, kill: bool = False) -> None:
    """The router stopped (SIGTERM, or SIGKILL as a crash), and its output closed."""
    if kill:
        router.kill()
    else:
        router.terminate()
    router.wait(timeout=10)
    if router.stdout is not None:
        router.stdout.close()
