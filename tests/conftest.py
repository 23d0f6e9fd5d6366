from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from console.inputs.replay import RECORDINGS
from console.robots import Robot, load_robot

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci")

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
# real console, link or loop processes. `pytest -m "not browser and not process"` is the
# quick inner loop (unit and property tests only).
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        parts = Path(str(item.path)).parts
        if "browser" in parts or "browser" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.browser)
        if "e2e" in parts or "browser" in parts:
            item.add_marker(pytest.mark.process)
