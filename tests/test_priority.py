"""The control loop's priority (console/runtime/priority.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from console.runtime import priority
from console.runtime.priority import raise_priority

HERE = """
import os, threading, time
from console.runtime.priority import raise_priority
before = threading.Event()
waiting = threading.Thread(target=lambda: (time.sleep(0.2), before.set()))
waiting.start()  # a thread already there, as an imported library's would be
print(raise_priority({nice}))
tid = waiting.native_id
with open(f"/proc/self/task/{{tid}}/stat") as f:
    old = int(f.read().rsplit(")", 1)[1].split()[16])
waiting.join()
seen = []
t = threading.Thread(target=lambda: seen.append(os.getpriority(os.PRIO_PROCESS, 0)))
t.start(); t.join()
print(os.getpriority(os.PRIO_PROCESS, 0), seen[0], old)
"""


def run(nice: int) -> tuple[str, int, int, int]:
    """What raise_priority(nice) says in a fresh process; the nice value of its main
    thread, of a thread started after, and of one that was there before."""
    out = subprocess.run([sys.executable, "-c", HERE.format(nice=nice)], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    main, after, before = (int(v) for v in out[1].split())
    return out[0], main, after, before


@pytest.mark.skipif(os.geteuid() != 0, reason="lowering a nice value needs root here")
def test_the_priority_is_raised_for_every_thread_there_and_started_after():
    said, main, after, before = run(-7)
    assert said == "the control loop runs at raised priority (nice -7)"
    assert main == after == before == -7


def test_without_the_right_it_says_so_and_runs_on_as_it_was(monkeypatch):
    def refused(*_args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(priority.os, "setpriority", refused)
    before = os.getpriority(os.PRIO_PROCESS, 0)
    said = raise_priority(before - 5)
    assert "needs root or CAP_SYS_NICE" in said and f"nice {before}" in said
    assert os.getpriority(os.PRIO_PROCESS, 0) == before


def test_a_nice_value_that_would_lower_the_priority_is_left_alone():
    said, main, _, _ = run(19)
    assert "nothing to raise" in said and main < 19
