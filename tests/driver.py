"""Drive a Controller tick by tick with synthetic hand frames, as the loop would."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from console.params import Params
from console.pipeline.controller import Command, Controller, TickResult
from console.robots import Robot
from tests.frames import frame

DT = 1 / 120


class Driver:
    def __init__(self, robot: Robot, params: Params | None = None) -> None:
        self.c = Controller(robot, params)
        self.t = 0.0
        self.results: list[TickResult] = []

    def tick(self, frames: list | None = None, link: bool = True,
             measured: np.ndarray | None = None) -> TickResult:
        self.t += DT
        r = self.c.tick(self.t, DT, frames or [], link, measured)
        self.results.append(r)
        return r

    def hand(self, palm_mm=(0.0, 200.0, 0.0), **kw) -> TickResult:
        # The tracker's clock runs with the loop's (frames carry the time they were made).
        return self.tick([frame(self.t + DT, palm_mm, **kw)])

    def run(self, seconds: float, palm: Callable[[float], tuple] | tuple | None = (0, 200, 0),
            **kw) -> TickResult:
        r = self.results[-1] if self.results else None
        for _ in range(round(seconds / DT)):
            if palm is None:
                r = self.tick()
            else:
                p = palm(self.t) if callable(palm) else palm
                r = self.hand(p, **kw)
        assert r is not None
        return r

    def press(self, cmd: Command) -> TickResult:
        self.c.command(cmd)
        return self.hand()

    def started(self) -> Driver:
        self.run(0.1)
        self.press(Command.START)
        return self


def max_step(results: list[TickResult]) -> np.ndarray:
    qs = np.array([r.q for r in results])
    return np.max(np.abs(np.diff(qs, axis=0)), axis=0)
