"""Imported once by the loop processes' fork server (``loop_process.LOOP_MODULES``): the
default robot built there loads the IK's compiled kernels from numba's cache (the same
for every robot), so that each loop forked from the server has them in memory instead of
loading them again (about half a second each, measured on this project's machines).

A failure here must not take the fork server down with it (it would refuse every loop):
it is logged, and each loop then loads what it needs itself, as it would anyway.
"""

from __future__ import annotations

import logging

try:
    from console.robots.config import load_robot

    load_robot()
except Exception as exc:  # the server goes on without the warm kernels
    logging.getLogger("console.runtime").warning("loop preload failed: %s", exc)
