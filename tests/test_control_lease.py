"""The control lease and the same operator's reload (console.runtime.control_lease)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from console.runtime.control_lease import ControlLease


def test_a_reload_in_the_holders_browser_gets_control_back_at_once():
    lease = ControlLease(takeover_after_s=10.0)
    lease.connect(1, 0.0, "browser-a")
    lease.connect(2, 0.0, "browser-b")
    lease.disconnect(1, 5.0)
    assert lease.why_not(2, 6.0) is not None  # the other browser waits
    back = lease.connect(3, 6.0, "browser-a")
    assert back is not None and back.cause == "resumed" and lease.holder == 3
    assert "ask them to release" in lease.why_not(2, 100.0)


def test_a_reload_whose_new_tab_arrives_first_gets_control_when_the_old_one_goes():
    lease = ControlLease(takeover_after_s=10.0)
    lease.connect(1, 0.0, "browser-a")
    assert lease.connect(2, 1.0, "browser-a") is None and lease.holder == 1
    lease.connect(3, 1.0, "browser-b")
    ev = lease.disconnect(1, 2.0)
    assert ev is not None and ev.cause == "resumed" and lease.holder == 2


def test_no_cookie_another_browser_or_a_taken_lease_resumes_nothing():
    lease = ControlLease(takeover_after_s=10.0)
    lease.connect(1, 0.0)  # no browser known
    lease.disconnect(1, 1.0)
    assert lease.connect(2, 2.0) is None and lease.holder == 1
    lease = ControlLease(takeover_after_s=10.0)
    lease.connect(1, 0.0, "browser-a")
    lease.connect(2, 0.0, "browser-b")
    lease.disconnect(1, 1.0)
    assert lease.take(2, 11.5) is not None and lease.holder == 2
    assert lease.connect(3, 12.0, "browser-a") is None and lease.holder == 2  # too late


@given(st.lists(st.tuples(st.sampled_from(["connect", "disconnect", "take", "release"]),
                          st.integers(1, 5), st.sampled_from([None, "a", "b"]),
                          st.floats(0.0, 30.0)), max_size=40))
def test_control_is_held_only_by_a_connected_tab_or_a_gone_holder(steps):
    """Whatever happens, the holder is nobody, a connected tab, or the one whose tab just
    left (and a hand-over never goes to a tab that is not connected)."""
    lease = ControlLease(takeover_after_s=10.0)
    connected: set[int] = set()
    now = 0.0
    for action, tab, browser, dt in steps:
        now += dt
        if action == "connect" and tab not in connected:
            connected.add(tab)
            ev = lease.connect(tab, now, browser)
        elif action == "disconnect" and tab in connected:
            connected.discard(tab)
            ev = lease.disconnect(tab, now)
        elif action == "take":
            ev = lease.take(tab, now)
        elif action == "release":
            ev = lease.release(tab, now)
        else:
            continue
        if ev is not None and ev.after is not None:
            assert ev.after in connected
        if lease.holder is not None and lease.holder not in connected:
            assert lease.takeover_in(now) is not None
