"""The benchmarks' reading of the console's report (console/bench/ui_bench.py)."""

from __future__ import annotations

import json

import pytest

from console.bench.ui_bench import _read_report


def test_a_report_with_its_tick_log_is_read(tmp_path):
    path = tmp_path / "report.json"
    path.write_text(json.dumps({"t0_perf": 1.5, "tick_times_s": [0.0]}))
    assert _read_report(path)["t0_perf"] == 1.5


@pytest.mark.parametrize("content, said", [
    (None, "no readable report"),
    ("{not json", "no readable report"),
    (json.dumps({"draws": 3}), "no tick log"),  # the loop's own report never came back
])
def test_a_console_that_left_no_tick_log_is_said_so(tmp_path, content, said):
    path = tmp_path / "report.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(RuntimeError, match=said):
        _read_report(path)
