"""Scenario spaces: inverse-CDF mapping, the shipped spaces, and errors naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.campaigns.space import (
    Parameter,
    base_episode,
    check_space,
    episode_dict,
    load_space,
    parse_space,
)
from mjtestbed.errors import ConfigError

REQ = [{"name": "fuel", "formula": "always (fuel_pct >= 1)"}]


def space(*params: dict, **extra) -> dict:
    return {"name": "t", "parameters": list(params), "requirements": REQ, **extra}


def test_inverse_cdf_follows_each_distribution():
    u = (np.arange(4000) + 0.5) / 4000
    uni = Parameter(name="a", key="k", low=2.0, high=6.0)
    assert [uni.value(x) for x in (0.0, 0.5, 0.999999)] == pytest.approx([2.0, 4.0, 6.0], 1e-5)
    ints = [Parameter(name="a", key="k", type="int", low=0, high=3).value(x) for x in u]
    assert np.bincount(ints).tolist() == [1000] * 4  # each integer of [0, 3] equally likely
    norm = Parameter(name="a", key="k", distribution="normal", mean=10.0, std=2.0, low=8.0)
    xs = np.array([norm.value(x) for x in u])
    assert xs.min() >= 8.0  # truncated at low
    from scipy import stats

    assert xs.mean() == pytest.approx(stats.truncnorm(-1, np.inf, 10, 2).mean(), abs=1e-3)
    cat = Parameter(
        name="a",
        key="k",
        type="choice",
        distribution="categorical",
        choices=("a", "b", "c"),
        weights=(1, 2, 1),
    )
    counts = {c: sum(cat.value(x) == c for x in u) for c in "abc"}
    assert counts == {"a": 1000, "b": 2000, "c": 1000}


@pytest.mark.parametrize(
    ("param", "match"),
    [
        ({"name": "a", "key": "k", "low": 5.0, "high": 5.0}, r"parameters\.0: empty range"),
        ({"name": "a", "key": "k", "low": 3.0, "high": 1.0}, "low=3.0 is not below high=1.0"),
        ({"name": "a", "key": "k", "type": "int", "low": 0.2, "high": 0.8}, "holds no integer"),
        (
            {"name": "a", "key": "k", "type": "choice", "choices": [1, 2]},
            "type 'choice' needs distribution 'categorical'",
        ),
        (
            {"name": "a", "key": "k", "type": "float", "distribution": "normal", "mean": 1.0},
            "normal' needs mean and std",
        ),
        ({"name": "a", "key": "k", "distribution": "categorical"}, "needs choices"),
        (
            {
                "name": "a",
                "key": "k",
                "type": "int",
                "distribution": "categorical",
                "choices": [1, 2.5],
            },
            "type 'int' choices must be integers",
        ),
        ({"name": "a", "key": "k", "low": 0, "high": 1, "choices": [1]}, "apply to categorical"),
        (
            {"name": "a", "key": "k", "low": 0, "high": 1, "distribution": "beta"},
            r"parameters\.0\.distribution",
        ),
        ({"name": "a", "key": "k", "low": 0, "high": 1, "step": 2}, r"parameters\.0\.step"),
        ({"name": "a b", "key": "k", "low": 0, "high": 1}, r"parameters\.0\.name"),
    ],
)
def test_bad_parameters_name_the_field(param, match):
    with pytest.raises(ConfigError, match=match):
        parse_space(space(param))


def test_bad_space_fields_name_the_field():
    ok = {"name": "a", "key": "logistics.r_base", "low": 0.05, "high": 0.1}
    with pytest.raises(ConfigError, match="colour: Extra inputs"):
        parse_space(space(ok, colour="red"))
    with pytest.raises(ConfigError, match="parameter 'a' appears twice"):
        parse_space(space(ok, {**ok, "key": "mission.min_distance_m"}))
    with pytest.raises(ConfigError, match=r"parameters: .*at least 1"):
        parse_space(space())


def test_unknown_or_refused_episode_keys_name_the_parameter():
    base = base_episode(parse_space(space({"name": "a", "key": "k", "low": 0, "high": 1})), None)
    bad_key = parse_space(
        space({"name": "rate", "key": "logistics.interdiction", "low": 0, "high": 0.5})
    )
    with pytest.raises(
        ConfigError,
        match=r"parameters\.0 \('rate'\): key "
        r"'logistics.interdiction'.*logistics.interdiction: Extra inputs",
    ):
        check_space(bad_key, base)
    too_high = parse_space(
        space({"name": "rate", "key": "logistics.interdiction_rate", "low": 0.0, "high": 1.5})
    )
    with pytest.raises(ConfigError, match=r"= 1\.5 is refused.*less than or equal to 1"):
        check_space(too_high, base)
    no_item = parse_space(
        space({"name": "t", "key": "events.3.tick", "type": "int", "low": 0, "high": 9})
    )
    with pytest.raises(ConfigError, match="'3' is not an index of a 0-item list"):
        check_space(no_item, base)


def test_dotted_keys_reach_list_items_without_touching_the_space():
    sp, path = load_space("supply_run")
    base = base_episode(sp, path)
    values = sp.values([0.5] * sp.dims)
    ep = episode_dict(base, sp.overrides_for(values))
    assert ep["events"][0]["tick"] == values["threat_tick"] == 400
    assert ep["events"][0]["payload"]["interdiction_rate"] == pytest.approx(0.3)
    assert sp.overrides["events"][0]["tick"] == 300  # the space's own value is untouched


@pytest.mark.parametrize("name", ["supply_run", "terrain_stress", "soil_weather"])
def test_shipped_spaces_are_valid(name):
    sp, path = load_space(name)
    check_space(sp, base_episode(sp, path))
    if name == "soil_weather":  # the weather reaches the episode's soil layer and its storm
        values = {"climate": "wet", "rain_rate": 12.0, "rain_hours": 6.0}
        values |= {"storm_onset": 20.0, "storm_rate": 30.0}
        ep = episode_dict(base_episode(sp, path), sp.overrides_for(values))
        soil, storm = ep["terrain"]["soil"], ep["weather"]["rain"][0]
        assert (soil["climate"], soil["rain_mm_h"], soil["rain_h"]) == ("wet", 12.0, 6.0)
        assert (storm["onset_s"], storm["rate_mm_h"]) == (20.0, 30.0)
    assert sp.requirements and all(p.unit is not None for p in sp.parameters)
