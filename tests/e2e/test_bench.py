import json
import subprocess
import sys

import pytest


@pytest.mark.parametrize("robot", ["hdt_adroit", "panda"])
def test_ik_bench_prints_the_protocols_figures_for_both_solvers(robot):
    proc = subprocess.run([sys.executable, "-m", "console", "bench", "ik", "--robot", robot,
                           "--n", "40", "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["robot"] == robot and out["n"] == 40
    for solver in ("console", "trac_ik"):
        figures = out["solvers"][solver]
        assert set(figures) == {"solve_rate", "mean_ms", "median_ms", "p99_ms"}
        assert 0.0 <= figures["solve_rate"] <= 1.0
        assert 0 < figures["median_ms"] <= figures["p99_ms"]
    assert out["solvers"]["console"]["solve_rate"] >= 0.9
    assert set(out["tracking"]["console"]) == {"solve_rate", "median_ms", "p99_ms"}
    assert out["tracking"]["console"]["solve_rate"] >= 0.95


def test_pipeline_bench_times_the_real_path():
    proc = subprocess.run([sys.executable, "-m", "console", "bench", "pipeline", "--n", "300",
                           "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert 0 < out["p50_ms"] <= out["p99_ms"]
    assert out["ik_ran_fraction"] > 0.1  # the frames moved the target: IK was in the path
    assert 0 < out["study_preset"]["p50_ms"] <= out["study_preset"]["p99_ms"]
    reach = out["out_of_reach"]
    assert reach["adaptive"]["unreachable_ticks"] > 200 and reach["study"]["unreachable_ticks"]
    # The study spends its whole IK budget failing on every such tick; the default does not.
    assert reach["adaptive"]["p50_ms"] < reach["study"]["p50_ms"]


def test_ui_bench_runs_a_real_browser_against_a_real_console_process():
    proc = subprocess.run([sys.executable, "-m", "console", "bench", "ui", "--seconds", "3",
                           "--runs", "2", "--crashes", "1", "--json"], capture_output=True,
                          text=True, timeout=400)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    # The draws reached the browser: one stamp per draw, 30 a second (two 3 s windows:
    # about 180; at least a third of them on a busy machine).
    assert out["scene_updates"] > 60
    assert 0 < out["scene_latency_ms_median"] <= out["scene_latency_ms_p90"]
    # Without and with the browser, side by side, twice.
    assert [r["phase"] for r in out["runs"]] == ["alone", "browser"] * 2
    for r in out["runs"]:
        assert 2.5 < r["seconds"] < 3.6 and 60 < r["loop_hz"] < 130
        assert 0 <= r["late_tick_fraction"] <= 1
    assert len(out["late_tick_fraction_with_browser"]) == 2
    stall = out["ui_stall"]  # the UI process stopped for 300 ms: the loop ticked on
    assert stall["stall_ms"] >= 290 and stall["ticks"] > 0.25 * 120
    assert stall["caught_up_ms"] is not None and stall["caught_up_ms"] >= 0
    crash = out["loop_crash"]  # the banner reached the browser after the loop was killed
    assert crash["kills"] == 1 and 0 < crash["banner_in_browser_ms"][0] < 5000


def test_estop_bench_measures_the_stop_quiet_and_under_a_sign_in_flood():
    proc = subprocess.run([sys.executable, "-m", "console", "bench", "estop", "--presses", "3",
                           "--sockets", "2", "--json"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)  # nothing else on stdout
    for phase in ("quiet", "flood"):
        estop = out[phase]["estop"]
        assert estop["n"] == 3 and 0 < estop["median_ms"] <= estop["max_ms"] < 500
    flood = out["flood"]
    assert flood["tries_sent"] > 1000 and flood["tries_judged"] <= 2 * 3 + 4
    frozen = out["ui_frozen"]  # the UI process stopped: the stop on the watch socket
    assert frozen["estop"]["n"] == 3 and 0 < frozen["estop"]["max_ms"] < 500


def test_input_bench_runs_the_loop_against_a_hostile_service_beside_a_real_one():
    from console.bench.input_bench import run_input_bench
    from console.robots import load_robot

    out = run_input_bench(load_robot("hdt_adroit"), seconds=1.0, services=("hands_300",))
    kinds = [w["service"] for w in out["windows"]]
    assert kinds == ["quiet", "hands_300", "quiet"]
    hostile = out["windows"][1]
    assert hostile["ticks"] > 60 and hostile["rejected_frames"].get("too_many_hands", 0) > 0
    assert out["windows"][0]["final_state"] in ("running", "unreachable")
    assert set(out["late_fraction_median"]) == {"hands_300"}


def test_fidelity_bench_measures_both_presets_on_every_stream():
    proc = subprocess.run([sys.executable, "-m", "console", "bench", "fidelity", "--seeds",
                           "1", "--presets", "adaptive,study", "--json"], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert set(out["presets"]) == {"adaptive", "study"}
    names = set(out["presets"]["adaptive"])
    assert {"still_0.2mm", "ramp_10mm_s", "sine_0.5hz", "step_20mm", "wrist_sweep"} <= names
    for preset in out["presets"].values():
        assert {"lag_ms", "rms_mm", "rms0_mm", "rot_rms_deg", "peak_accel_rad_s2"} <= set(
            preset["ramp_10mm_s"])
        assert "jitter_mm_s" in preset["still_1.0mm"]
        assert "overshoot_mm" in preset["step_20mm"]
    # The study's lag on a slow ramp is what the issue measured on recorded runs (126 ms
    # at 13 mm/s): its filters, not a broken harness.
    assert 100 < out["presets"]["study"]["ramp_10mm_s"]["lag_ms"] < 200
    met = {t["target"].split(":")[0]: t["met"] for t in out["targets"]}
    assert met["ramp_10mm_s"] and met["step_20mm"]
