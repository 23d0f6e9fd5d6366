from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from console.inputs.replay import RECORDINGS
from console.robots import Robot, load_robot

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
# `make quick`: the same properties on fewer examples (make test runs them all).
settings.register_profile("quick", parent=settings.get_profile("ci"), max_examples=10)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

@pytest.fixture(scope="session")
def leap_dir() -> Path:
    """The recordings that come with the console (in the repository: nothing skips)."""
    return RECORDINGS


@pytest.fixture(scope="session")
def hdt() -> Robot:
    return load_robot("hdt_adroit")


@pytest.fixture(scope="session")
def panda() -> Robot:
    return load_robot("panda")


@pytest.fixture(scope="session")
def ros2_sdk(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """zenoh-ros2-sdk behind a router process of its own, one for the test process (the
    SDK keeps its first session and registry: tests/ros2_sdk.py)."""
    import zenoh_ros2_sdk

    from console.web.ports import free_port
    from tests.processes import stop_router, zenoh_router
    from tests.ros2_sdk import Ros2Sdk, write_definitions

    zenoh_ros2_sdk.get_registry(str(write_definitions(tmp_path_factory.mktemp("msgs"))))
    port = free_port()
    router = zenoh_router(f"tcp/127.0.0.1:{port}")
    yield Ros2Sdk(zenoh_ros2_sdk, f"tcp/127.0.0.1:{port}", port)
    stop_router(router)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    """Headless Debian Chromium through Playwright, one per test module (a module may
    define its own, with other flags)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    from console.bench.browser import launch

    with sync_api.sync_playwright() as pw:
        b = launch(pw)
        yield b
        b.close()


# Markers by where a test lives: tests/browser/ drives Debian's Chromium, tests/e2e/ runs
# real console, link or loop processes; `@pytest.mark.socket` marks the rest that open
# sockets or Zenoh sessions (servers in the test's own process). `make quick` runs what is
# left: unit and property tests, with sockets and Zenoh sessions refused (a test that opens
# one fails, named, until it is marked).
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        parts = Path(str(item.path)).parts
        if "browser" in parts or "browser" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.browser)
        if "e2e" in parts or "browser" in parts:
            item.add_marker(pytest.mark.process)


class SocketInQuickTier(RuntimeError):
    pass


@pytest.fixture(autouse=True)
def _no_sockets_in_the_quick_tier(request: pytest.FixtureRequest,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """With CONSOLE_UNIT_GUARD=1 (`make quick`, and the first half of `make test`), a test
    not marked socket, process or browser may not open a socket or a Zenoh session: the
    quick tier stays unit-only however tests are added."""
    import socket

    import zenoh

    if os.environ.get("CONSOLE_UNIT_GUARD") != "1":
        return
    if any(request.node.get_closest_marker(m) for m in ("socket", "process", "browser")):
        return
    name = request.node.nodeid

    def refuse(*args: object, **kwargs: object) -> None:
        raise SocketInQuickTier(f"{name} opens a socket: mark it @pytest.mark.socket")

    monkeypatch.setattr(socket.socket, "__init__", refuse)
    monkeypatch.setattr(zenoh, "open", refuse)
