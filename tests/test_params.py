import json

import pytest

from console.params import Params, SolveMode, load_params, params_from_dict, save_params


def test_defaults_are_the_studys_values():
    p = Params()
    assert p.scale_m_per_mm == 0.005
    assert (p.deadband_position_m, p.deadband_orientation_rad) == (0.009, 0.05)
    assert (p.mean_window, p.median_window) == (4, 5)
    assert (p.alpha, p.beta, p.sample_time_s) == (0.4, 0.005, 0.5)
    assert p.velocity_limit_rad_s == 0.5
    assert p.lock_radius_m == 0.07
    assert p.ik_budget_s == 0.005
    assert p.position_only is False
    assert p.hand_lost_timeout_s == 0.25


def test_round_trip_through_a_file(tmp_path):
    p = Params().replace(alpha=0.3, solve_mode="manipulability1", median_window=7)
    path = tmp_path / "settings.json"
    save_params(p, path)
    q = load_params(path)
    assert q == p
    assert q.solve_mode is SolveMode.MANIP1


@pytest.mark.parametrize("change", [
    {"alpha": 0.0}, {"alpha": 1.5}, {"mean_window": 0}, {"median_window": 2.5},
    {"velocity_limit_rad_s": -1}, {"scale_m_per_mm": float("nan")}, {"solve_mode": "fastest"},
    {"position_only": "yes"}, {"lock_radius_m": float("inf")}, {"no_such_param": 1},
    {"singularity_stop_cond": 10.0},
])
def test_bad_values_are_refused_with_the_field_named(change):
    with pytest.raises(ValueError) as err:
        params_from_dict({**Params().to_dict(), **change})
    assert any(name in str(err.value) for name in change) or "singularity" in str(err.value)


def test_bad_settings_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_params(path)
    path.write_text(json.dumps([1, 2]))
    with pytest.raises(ValueError, match="JSON object"):
        load_params(path)
