"""What each tab is told (console/ui/tabs.py): the links it is given name the console as
the tab reached it."""

from __future__ import annotations

import pytest

from console.ui.tabs import with_host


@pytest.mark.parametrize(("url", "host", "expected"), [
    ("http://0.0.0.0:8090/gamepad.html", "console.local", "http://console.local:8090/gamepad.html"),
    ("https://0.0.0.0:8090/xr.html", "192.168.1.20", "https://192.168.1.20:8090/xr.html"),
    ("http://0.0.0.0:8090/webcam.html", "fe80::1", "http://[fe80::1]:8090/webcam.html"),
    ("http://127.0.0.1:8090/webcam.html", None, "http://127.0.0.1:8090/webcam.html"),
])
def test_a_link_names_the_host_the_tab_used_and_keeps_the_port(url, host, expected):
    assert with_host(url, host) == expected
