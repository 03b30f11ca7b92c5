"""Parameters: defaults from the paper, and one clear error for every bad value."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from model.fleet import FleetModel
from model.parameters import ParameterError, Parameters


def test_table_1_defaults():
    p = Parameters()
    assert (p.n_robots, p.arrival_mean, p.arrival_sd, p.steps_per_second) == (16, 4.0, 2.0, 20)
    assert (p.r_ea, p.v_max, p.n_eng_max, p.footprint_diameter) == (0.3, 0.1, 1, 0.1)
    assert p.corridor_rule is True


def test_every_parameter_is_documented():
    text = (Path(__file__).parents[1] / "docs" / "parameters.md").read_text(encoding="utf-8")
    for name in Parameters.names():
        assert f"`{name}`" in text, name
        spec = Parameters.spec(name)
        assert spec.metadata["doc"] and spec.metadata["source"]


@pytest.mark.parametrize("name, value, message", [
    ("n_robots", 0, "n_robots = 0: must be >= 1"),
    ("n_robots", -3, "must be >= 1"),
    ("n_robots", 2.5, "must be a whole number"),
    ("n_robots", "16", "must be a whole number"),
    ("n_robots", True, "must be a whole number"),
    ("n_robots", 1000, "cannot fit without overlap"),
    ("arrival_mean", 0.0, "arrival_mean = 0.0: must be > 0 s"),
    ("arrival_sd", -1.0, "must be >= 0 s"),
    ("belt_speed", math.nan, "must be a finite number"),
    ("v_max", math.inf, "must be a finite number"),
    ("r_ea", -0.3, "must be > 0 L"),
    ("k_a", "stiff", "must be a number"),
    ("corridor_rule", "yes", "must be true or false"),
    ("corridor_rule", 1, "must be true or false"),
    ("r_perc_ea_mode", "auto", "must be one of 'fixed', 'capped'"),
    ("r_perc_ea_cap", 1.0, "must be > 0 and < 1"),
    ("steps_per_second", 0, "must be >= 1"),
    ("duration", 0.01, "must last at least one step"),
    ("k4", 0.6, "corridor width must be at most"),
    ("k4", 0.05, "at least one footprint"),
    ("corridor_length", 2.2, "corridor_length + k3 must be at most k1"),
    ("corridor_opening", 0.8, "must be at most corridor_length"),
    ("belt_speed", 10.0, "must be < k2 * steps_per_second = 10.0 L/s"),
])
def test_bad_values_raise_one_clear_error(name, value, message):
    with pytest.raises(ParameterError, match=re.escape(message)) as info:
        Parameters(**{name: value})
    assert name in str(info.value)
    with pytest.raises(ParameterError):
        FleetModel(rng=1, **{name: value})


def test_unknown_name_suggests_the_closest():
    with pytest.raises(ParameterError, match="unknown parameter 'n_robot'; did you mean 'n_robots'"):
        FleetModel(rng=1, n_robot=3)
    with pytest.raises(ParameterError, match="unknown parameter 'zzz'"):
        Parameters.from_dict({"zzz": 1})


def test_numpy_values_become_python_values():
    p = Parameters(n_robots=np.int64(8), belt_speed=np.float64(0.07), corridor_rule=np.bool_(False))
    assert type(p.n_robots) is int and type(p.belt_speed) is float
    assert p.corridor_rule is False


def test_parse_value_from_text():
    assert Parameters.parse_value("n_robots", "20") == 20
    assert Parameters.parse_value("belt_speed", "0.08") == 0.08
    assert Parameters.parse_value("corridor_rule", "off") is False
    assert Parameters.parse_value("r_perc_ea_mode", "capped") == "capped"
    for name, text in [("n_robots", "2.5"), ("belt_speed", "fast"), ("corridor_rule", "maybe")]:
        with pytest.raises(ParameterError, match=name):
            Parameters.parse_value(name, text)


def test_replace_validates():
    p = Parameters().replace(n_robots=20)
    assert p.n_robots == 20
    with pytest.raises(ParameterError):
        p.replace(n_robots=-1)


@pytest.mark.parametrize("text, value", [("true", True), ("On", True), (" yes ", True), ("1", True),
                                         ("false", False), ("OFF", False), ("no", False),
                                         ("0", False)])
def test_a_switch_is_read_from_the_usual_words(text, value):
    assert Parameters.parse_value("corridor_rule", text) is value


def test_only_a_parameter_that_may_be_0_says_so_when_too_small():
    # arrival_sd may be 0 (a fixed gap) or at least 1e-9; belt_speed must be > 0
    with pytest.raises(ParameterError, match=re.escape("must be between 1e-09 and 1e+09 s (or 0)")):
        Parameters(arrival_sd=1e-12)
    with pytest.raises(ParameterError) as err:
        Parameters(belt_speed=1e-12)
    assert "must be between 1e-09 and 1e+09" in str(err.value) and "(or 0)" not in str(err.value)


def test_a_step_wider_than_the_corridor_is_refused():
    """v_max / steps_per_second >= k4: s4 robots bounced between the corridor's walls for good
    (with k4 = 0.15, v_max 0.4 L/s at 2 steps/s: 120 items lost to 16 collected, all 16 robots
    stuck in s4)."""
    with pytest.raises(ParameterError, match=re.escape(
            "v_max = 0.5: a robot must move less than the inlet corridor's width (k4 = 0.24 L) in "
            "one step, so v_max must be < k4 * steps_per_second = 0.48 L/s")):
        Parameters(v_max=0.5, steps_per_second=2)
    Parameters(v_max=0.47, steps_per_second=2)  # a step of 0.235 L still fits
