import json

import pytest

from console.params import (
    PRESETS,
    STUDY,
    OutputLimit,
    Params,
    SolveMode,
    load_params,
    params_from_dict,
    preset_name,
    save_params,
)


def test_the_study_preset_is_the_studys_values():
    p = STUDY
    assert p.scale_m_per_mm == 0.005
    assert (p.deadband_position_m, p.deadband_orientation_rad) == (0.009, 0.05)
    assert (p.mean_window, p.median_window) == (4, 5)
    assert (p.alpha, p.beta, p.sample_time_s) == (0.4, 0.005, 0.5)
    assert p.velocity_limit_rad_s == 0.5
    assert p.lock_radius_m == 0.07
    assert p.ik_budget_s == 0.005
    assert p.position_only is False
    assert p.hand_lost_timeout_s == 0.25
    # The study's stages only: no One Euro, no play, no prediction, speed limit only,
    # frozen out of reach with the whole budget spent.
    assert not p.one_euro and p.prediction_s == 0 and p.play_noise_sigmas == 0
    assert p.output_limit is OutputLimit.VELOCITY and not p.follow_nearest
    assert p.ik_budget_unreachable_s == p.ik_budget_s


def test_the_default_is_the_adaptive_preset_and_presets_are_named():
    assert Params() == PRESETS["adaptive"]
    assert preset_name(Params()) == "adaptive" and preset_name(STUDY) == "study"
    assert preset_name(Params().replace(alpha=0.3)) == "custom"
    # The same safety-relevant values in both: only the filters differ.
    for name in ("scale_m_per_mm", "velocity_limit_rad_s", "lock_radius_m", "ik_budget_s",
                 "hand_lost_timeout_s", "collision_stop_distance_m"):
        assert getattr(STUDY, name) == getattr(Params(), name), name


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


def test_every_parameter_says_what_it_is_in_its_unit():
    """One source: each field's metadata names it, says what it does, puts it in a folder,
    and gives a unit that agrees with its name's SI suffix; a slider's range lies inside
    what the validation allows, with the default in it."""
    from dataclasses import fields

    from console.params import FOLDERS, param_info

    suffix_units = {"_m": "m", "_s": "s", "_rad": "rad", "_hz": "Hz", "_m_s": "m/s",
                    "_rad_s": "rad/s", "_rad_s2": "rad/s²", "_rad_s3": "rad/s³",
                    "_m_per_mm": "m/mm"}
    defaults = Params()
    for f in fields(Params):
        info = param_info(f.name)
        assert info.label and info.help.endswith((".", ")")), f.name
        assert info.folder in (None, *FOLDERS), f.name
        suffix = max((s for s in suffix_units if f.name.endswith(s)), key=len, default=None)
        if suffix is not None:
            assert info.unit == suffix_units[suffix], f.name
        if info.low is not None:
            default = getattr(defaults, f.name)
            assert info.low <= default <= info.high, f.name
            for v in (info.low, info.high):
                assert info.rule.refusal(f.name, v) is None, (f.name, v)


def test_the_tuning_page_is_what_the_parameters_say():
    from console.tuning_doc import PAGE, tuning_markdown

    assert PAGE.read_text() == tuning_markdown(), "run: python -m console.tuning_doc"
