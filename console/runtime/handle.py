"""What drives a control loop needs of it, whether the loop runs in this process
(``ControlLoop``: the headless runner, tests, benchmarks) or in its own
(``LoopProcess``: the browser console)."""

from __future__ import annotations

from typing import Protocol

from console.runtime.loop import LoopReport, Snapshot


class LoopHandle(Protocol):
    def post(self, message: object) -> str | None:
        """Queue an ``inbox`` message for the next tick; why it was refused, or None."""
        ...

    def snapshot(self) -> Snapshot | None:
        """The newest snapshot (None before the first tick)."""
        ...

    def elapsed_s(self) -> float:
        """Loop time now: what tick times and the control lease count in."""
        ...

    @property
    def t0_perf(self) -> float: ...

    def stop(self) -> LoopReport | None: ...
