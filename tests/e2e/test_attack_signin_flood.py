"""Attack: flooding the sign-in (issue 19, finding 4). Wrong tokens are limited per tab
and per address, a flooding socket is closed, the holder's e-stop still reaches the loop
at once, a new tab still gets its sign-in field, and a flood of right tokens builds one
panel. (``python -m console bench estop`` measures the e-stop's way precisely, with the
flood in another process; here it is asserted loosely.)"""

from __future__ import annotations

import multiprocessing as mp
import statistics
import threading
import time

import viser._messages as vm

from console.bench.estop_bench import _flood, _press_estop, _reset
from console.bench.viser_wire import ViserWire
from console.web.limits import FREE_TRIES, SignInLimiter
from tests.consoles import TOKEN, eventually, running_console, signed_in, tab


def test_the_limiter_locks_out_longer_each_time_per_tab_and_per_address():
    now = [0.0]
    limits = SignInLimiter(clock=lambda: now[0])
    for _ in range(FREE_TRIES - 1):
        assert limits.wait_s(1, "10.0.0.9") == 0
        assert limits.failed(1, "10.0.0.9") == 0
    assert limits.failed(1, "10.0.0.9") == 2.0  # the third wrong token: locked out 2 s
    assert limits.wait_s(1, "10.0.0.9") == 2.0
    assert limits.wait_s(2, "10.0.0.9") == 2.0  # another tab from the same address too
    assert limits.wait_s(3, "10.0.0.8") == 0  # another address is not
    now[0] = 2.1
    assert limits.wait_s(2, "10.0.0.9") == 0
    assert limits.failed(2, "10.0.0.9") == 4.0  # the address's fourth: twice as long
    now[0] = 1e6
    for _ in range(30):
        limits.failed(4, "10.0.0.9")
    assert limits.failed(4, "10.0.0.9") == 300.0  # capped


def test_a_sign_in_flood_neither_guesses_nor_delays_the_e_stop(tmp_path):
    with running_console(tmp_path, token=TOKEN) as app:
        operator = tab(app, TOKEN)
        assert signed_in(app, operator)
        counts = mp.Array("q", 2)
        flood = threading.Thread(target=_flood, args=(app.url, 8.0, 3, counts), daemon=True)
        flood.start()
        try:
            eventually(lambda: counts[0] > 2000)  # well under way
            latencies = []
            for _ in range(8):
                latencies.append(_press_estop(app, operator))
                _reset(app, operator)
                time.sleep(0.1)
            # Loosely (the flood shares this process; `bench estop` times the stop): a
            # flood that delayed the stop would delay most presses, while one press may
            # meet a busy machine (0.74 s once beside another heavy test, 2.6 s once on
            # three workers), so all but the slowest two are asked to be quick.
            assert statistics.median(latencies) < 0.25, latencies
            assert sorted(latencies)[-3] < 0.5, latencies
            # A new tab from the operator's address is served while the flood goes on.
            t0 = time.monotonic()
            newcomer = ViserWire(app.url)
            assert newcomer.find("Access token", timeout_s=10) is not None
            assert time.monotonic() - t0 < 5.0
            newcomer.close()
        finally:
            flood.join()
        assert counts[0] > 2000
        # Thousands of tries from three addresses; a handful judged per address (three
        # free, then one after each lockout: 2 s, then 4 s, in the 8 s), the rest locked
        # out or dropped unread.
        per_address = {a: f.count for a, f in app.sign_in.limits._by_address.items()}
        assert len(per_address) == 3 and max(per_address.values()) <= FREE_TRIES + 2, \
            per_address
        assert app.probe.sign_in_failures == sum(per_address.values())
        assert app.probe.closed_connections >= 1
        assert app.probe.holder is not None and len(app.probe.tab_ids()) == 1


def test_a_flood_of_right_tokens_builds_one_panel(tmp_path):
    with running_console(tmp_path, token=TOKEN) as app:
        wire = tab(app, None)
        field, button = wire.find("Access token"), wire.find("Sign in")
        wire.send(vm.GuiUpdateMessage(field, {"value": TOKEN}))
        for _ in range(300):
            wire.send(vm.GuiUpdateMessage(button, {"value": True}))
        assert signed_in(app, wire)
        time.sleep(1.0)
        assert len(app.probe.tab_ids()) == 1
        estops = [el for el in wire.gui.values()
                  if el["props"].get("label") == "EMERGENCY STOP (Esc)"]
        assert len(estops) == 1
        wire.close()
