"""The control loop's share of the CPU.

A robot's control loop must not wait behind whatever else the computer runs: here, above
all, a browser drawing the 3D view in software on the same cores (Chromium raises its own
GPU process to nice -8). Two steps:

- the loop's process asks for a lower nice value at start (``raise_priority``), for every
  thread it has then (on Linux the nice value belongs to a thread) and so for every thread
  started after (a new thread inherits its creator's): the camera's renderer and Mesa's GL
  threads, the link's and the web input's threads;
- the control thread then asks for real-time FIFO scheduling (``raise_thread_priority``),
  ahead of all of them.

The UI process, the browser's peer, is left as it is.
"""

from __future__ import annotations

import gc
import os
import threading

LOOP_NICE = -10  # above Chromium's GPU process (-8), well short of the kernel's own threads
RT_PRIORITY = 20  # the control thread's FIFO priority


def _threads() -> list[int]:
    """This process's threads (Linux: /proc/self/task; elsewhere the calling one, 0)."""
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def raise_priority(nice: int) -> str:
    """Set the nice value of this process's threads to ``nice`` when that raises their
    priority (threads started later inherit it); what happened, in words. Call it before
    the control thread starts; threads already there (an imported library's) get it too.
    Lowering a nice value needs root or CAP_SYS_NICE: without them the process runs on as
    it was, and says so."""
    current = os.getpriority(os.PRIO_PROCESS, 0)
    if nice >= current:
        return f"the control loop runs at nice {current} (asked for {nice}: nothing to raise)"
    try:
        for tid in _threads():
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    except PermissionError:
        return (f"the control loop runs at nice {current}: raising its priority (nice {nice}) "
                "needs root or CAP_SYS_NICE")
    return f"the control loop runs at raised priority (nice {nice})"


def raise_thread_priority() -> str:
    """Ask the OS to run the calling (control) thread ahead of the UI and the browser.

    Real-time FIFO scheduling where allowed (root, or CAP_SYS_NICE), else a higher nice
    priority, else as it is. The loop sleeps between ticks, so it never hogs a core.
    Returns which one took effect.
    """
    tid = threading.get_native_id()
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
        return "fifo"
    except (AttributeError, OSError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, tid, LOOP_NICE)
        return "nice"
    except (AttributeError, OSError):
        return "default"


def freeze_startup_heap() -> int:
    """Move everything built so far (the robot's models, the compiled IK, the libraries)
    out of the garbage collector's sight: how many objects. A full collection walks every
    tracked object, and in a loop process that holds Pinocchio, numba and NumPy it stalled
    the control thread past a period whenever an input made many short-lived objects
    (measured: frames of 300 hands at 100 Hz cost 1.2-1.6 % of the ticks, skipped; with the
    start-up heap frozen, none). Objects made later are collected as ever. For a process of
    its own (the loop's, a headless console's): frozen objects are never collected."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
