"""How many examples a property test draws: its own number in ``make test``; a tenth of it
(at least 5) in ``make quick`` (HYPOTHESIS_PROFILE=quick), which checks the same
properties on fewer draws."""

from __future__ import annotations

import os

QUICK = os.environ.get("HYPOTHESIS_PROFILE") == "quick"


def examples(n: int) -> int:
    return max(5, n // 10) if QUICK else n
