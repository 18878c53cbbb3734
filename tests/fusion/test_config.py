from __future__ import annotations

import pytest

from fusion.config import FilterConfig, default_config_dict, parse_config
from fusion.errors import ConfigError


def test_defaults_are_the_papers():
    cfg = parse_config({})
    assert cfg == FilterConfig()
    assert cfg.noise.q_position_m == 5.0 and cfg.noise.q_velocity_m_s == 2.0
    assert cfg.noise.q_heading_rad == 0.01 and cfg.noise.r_position_m == 0.01
    assert cfg.noise.p0_position_m ** 2 == pytest.approx(0.01)
    assert cfg.noise.p0_heading_rad ** 2 == pytest.approx(1e-5)
    assert cfg.observations == ("position",)


def test_issue_examples_parse():
    cfg = parse_config({
        "gps_solution": "pseudorange",
        "update": {"random_sigma_s": 4, "seed": 1},
        "observations": ["position", "velocity", "heading"],
        "outages_gps_sow": [[381800, 381845]],
    })
    assert cfg.update.random_sigma_s == 4 and cfg.update.seed == 1
    assert cfg.outages_gps_sow == ((381800.0, 381845.0),)
    assert parse_config(cfg.to_dict()) == cfg


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"gps_soluton": "carrier_phase"}, "gps_soluton"),
        ({"gps_solution": "ppp"}, "gps_solution"),
        ({"update": {"every_s": 0}}, "update.every_s"),
        ({"update": {"every_s": -4}}, "update.every_s"),
        ({"update": {"every_s": 1, "random_sigma_s": 4}}, "update"),
        ({"update": {"every": 1}}, "update.every"),
        ({"update": {"random_sigma_s": 4, "seed": -1}}, "update.seed"),
        ({"observations": []}, "observations"),
        ({"observations": ["position", "attitude"]}, "observations"),
        ({"outages_gps_sow": [[10, 5]]}, "outages_gps_sow[0]"),
        ({"outages_gps_sow": [[10]]}, "outages_gps_sow[0]"),
        ({"noise": {"q_position_m": -1}}, "noise.q_position_m"),
        ({"noise": {"q_position_m": "big"}}, "noise.q_position_m"),
        ({"noise": {"q_pos": 1}}, "noise.q_pos"),
        ({"loop": "half"}, "loop"),
        ({"use_reported_sd": "yes"}, "use_reported_sd"),
    ],
)
def test_bad_configs_are_refused_by_name(doc, key):
    with pytest.raises(ConfigError) as ei:
        parse_config(doc)
    assert ei.value.key == key


def test_default_dict_documents_every_noise_value():
    d = default_config_dict()
    for k in d["noise"]:
        assert f"noise.{k}" in d["_help"]


def test_augmented_settings_round_trip_and_refusals():
    cfg = parse_config({"model": "augmented", "augmented": {"nhc": False, "acc_bias_tau_s": 100}})
    assert cfg.model == "augmented" and cfg.augmented.nhc is False
    assert parse_config(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError) as ei:
        parse_config({"augmented": {"nhc_sigma": 1}})
    assert ei.value.key == "augmented.nhc_sigma"
    with pytest.raises(ConfigError) as ei:
        parse_config({"augmented": {"smoother": True}})
    assert ei.value.key == "augmented.smoother"
    with pytest.raises(ConfigError):
        parse_config({"model": "ukf"})
