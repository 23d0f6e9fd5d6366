"""The browser cookie: what proves a browser, what does not (console.web.browser_id)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from console.web.browser_id import BrowserIds


def cookie_header(ids: BrowserIds, value: str, others: str = "theme=dark") -> str:
    return f"{others}; {ids.cookie_name}={value}"


def test_a_cookie_it_set_proves_the_same_browser_and_keeps_its_page_key():
    ids = BrowserIds(8080)
    value = ids.new_cookie()
    browser = ids.browser_of([cookie_header(ids, value)])
    assert browser is not None and value.startswith(browser)
    assert ids.browser_of([cookie_header(ids, value)]) == browser
    assert ids.web_key(browser) == ids.web_key(browser)
    other = ids.browser_of([cookie_header(ids, ids.new_cookie())])
    assert other is not None and other != browser
    assert ids.web_key(other) != ids.web_key(browser)
    assert ids.web_key(browser) not in value  # the key in a URL is not the cookie


def test_the_header_it_sets_keeps_scripts_and_other_sites_out():
    ids = BrowserIds(8080)
    header = ids.set_cookie(ids.new_cookie())
    assert header.startswith("gesture_console_8080=")
    for attribute in ("HttpOnly", "SameSite=Strict", "Path=/"):
        assert attribute in header


def test_forged_old_and_other_ports_cookies_prove_nothing():
    ids = BrowserIds(8080)
    value = ids.new_cookie()
    browser, sig = value.split(".")
    assert ids.browser_of([cookie_header(ids, f"{browser}.{'0' * 32}")]) is None
    assert ids.browser_of([cookie_header(ids, f"{'a' * 32}.{sig}")]) is None
    assert BrowserIds(8080).browser_of([cookie_header(ids, value)]) is None  # another run
    other_port = BrowserIds(8081, ids.secret)
    assert other_port.browser_of([cookie_header(ids, value)]) is None
    assert ids.browser_of([]) is None
    assert ids.browser_of([f"{ids.cookie_name}={value}" + "x" * 9000]) is None


@given(st.text(max_size=300))
def test_any_cookie_header_is_read_without_error_and_proves_nothing(header):
    ids = BrowserIds(8080)
    assert ids.browser_of([header, cookie_header(ids, header)]) is None
