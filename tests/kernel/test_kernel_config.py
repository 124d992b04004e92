"""Episode configs: the shipped default, validation messages, overrides, hashes, seeds."""

from __future__ import annotations

import math
import re

import pytest
from pydantic import ValidationError

from mjtestbed.errors import ConfigError
from mjtestbed.kernel.config import EpisodeConfig, default_config_path, load_config, parse_config
from mjtestbed.kernel.scenario import SeedStreams, build_scenario


def test_shipped_default_loads_and_describes_the_supply_run():
    cfg = load_config(None)
    assert default_config_path().name == "supply_run.toml"
    assert cfg.backend == "mujoco" and cfg.sut == "greedy"
    assert cfg.terrain.procedural is not None and cfg.terrain.procedural.relief_m == 100.0
    assert cfg.mission.control_rate_hz == 10.0
    assert cfg.logistics.interdiction_rate is None
    assert cfg.constraints is not None and cfg.constraints.levels["HIGH"].interdiction_p == 0.4


def test_bad_values_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match=r"logistics\.r_base"):
        parse_config({"logistics": {"r_base": -1.0}})
    with pytest.raises(ConfigError, match="unknown_key"):
        parse_config({"unknown_key": 1})
    with pytest.raises(ConfigError, match="exactly one of preset, procedural, file"):
        parse_config({"terrain": {"preset": "rolling", "file": "x.npy"}})
    with pytest.raises(ConfigError, match="sut"):
        parse_config({"sut": "clever"})
    bad = tmp_path / "bad.toml"
    bad.write_text("sut = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.toml")


def test_override_validates_and_changes_the_hash():
    cfg = EpisodeConfig()
    c2 = cfg.override({"logistics.interdiction_rate": 0.4, "mission.max_ticks": 10})
    assert c2.logistics.interdiction_rate == 0.4 and c2.mission.max_ticks == 10
    assert cfg.logistics.interdiction_rate is None  # never mutated
    assert c2.config_hash() != cfg.config_hash()
    assert EpisodeConfig().config_hash() == cfg.config_hash()
    with pytest.raises(ConfigError, match="interdiction_rate"):
        cfg.override({"logistics.interdiction_rate": 1.5})


def test_seed_streams_are_independent_and_reproducible():
    a, b = SeedStreams.from_seed(7), SeedStreams.from_seed(7)
    assert a.terrain_seed() == b.terrain_seed()
    assert SeedStreams.from_seed(8).terrain_seed() != a.terrain_seed()
    with pytest.raises(ConfigError, match="below 0"):
        SeedStreams.from_seed(-1)


def test_scenario_start_and_goal_follow_the_mission_rules():
    cfg = load_config(None)
    sc = build_scenario(cfg, 4)
    an = sc.analysis
    assert an.class_at(*sc.start_xy) == 2  # MOBILITY_CORRIDOR
    assert an.class_at(*sc.goal_xy) == 1  # KEY_TERRAIN
    assert sc.straight_distance_m >= cfg.mission.min_distance_m
    fixed = cfg.override({"terrain.seed": 5})
    assert build_scenario(fixed, 1).terrain_seed == build_scenario(fixed, 2).terrain_seed == 5


def test_terrain_from_a_heightmap_file_relative_to_the_toml(tmp_path):
    from mjtestbed.kernel import run_episode
    from mjtestbed.terrain.io import write_heightmap
    from mjtestbed.terrain.presets import generate, load_preset_config

    hm = generate(load_preset_config("rolling"), seed=3, size=161)
    write_heightmap(hm, tmp_path / "maps" / "patch.npy")
    toml = tmp_path / "episode.toml"
    toml.write_text(
        'backend = "kinematic"\n[terrain]\nfile = "maps/patch.npy"\n'
        "[mission]\nmin_distance_m = 60.0\n"
    )
    cfg = load_config(toml)
    assert cfg.terrain.file == str((tmp_path / "maps" / "patch.npy").resolve())
    s = run_episode(cfg, 1)
    assert s.terrain_seed is None
    assert s.straight_distance_m >= 60.0


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("vehicle.max_speed_mps", math.inf),
        ("logistics.interdiction_rate", math.nan),
        ("environment.visibility_m", -math.inf),
        ("constraints.levels.HIGH.interdiction_p", math.nan),  # a section the kernel does not own
        ("terrain.procedural.relief_m", math.inf),
    ],
)
def test_non_finite_values_are_refused_naming_the_field(base_config, key, value):
    with pytest.raises(ConfigError, match=rf"{re.escape(key)}=.*not a finite number"):
        base_config.override({key: value})


def test_kernel_models_refuse_non_finite_floats_themselves():
    from mjtestbed.kernel.config import LogisticsConfig, MissionConfig, VehicleConfig

    for make in (
        lambda: VehicleConfig(max_speed_mps=math.inf),
        lambda: MissionConfig(min_distance_m=math.inf),
        lambda: LogisticsConfig(interdiction_rate=math.nan),
    ):
        with pytest.raises(ValidationError, match="finite number"):
            make()


def test_toml_inf_is_refused_and_vehicle_limits_are_bounded(tmp_path):
    cfg = tmp_path / "inf.toml"
    cfg.write_text(
        'backend = "kinematic"\n[terrain]\npreset = "rolling"\n[vehicle]\nmax_speed_mps = inf\n'
    )
    with pytest.raises(ConfigError, match=r"vehicle\.max_speed_mps=inf is not a finite number"):
        load_config(cfg)
    with pytest.raises(ConfigError, match=r"vehicle\.max_speed_mps.*less than or equal to 30"):
        parse_config({"vehicle": {"max_speed_mps": 1e300}})


def test_physical_followers_cannot_exceed_the_followers(base_config):
    with pytest.raises(ConfigError, match=r"physical_followers=5 exceeds entities - 1 = 1"):
        base_config.override({"entities": 2, "physical_followers": 5})
    assert base_config.override({"entities": 3, "physical_followers": 2}).physical_followers == 2


def test_kinematic_backend_refuses_non_finite_limits(base_config):
    from mjtestbed.kernel.backends import KinematicBackend
    from mjtestbed.kernel.scenario import build_scenario as build

    analysis = build(base_config, 0).analysis
    with pytest.raises(ConfigError, match=r"max_speed_mps=inf must be a finite number above 0"):
        KinematicBackend(analysis, 0.1, max_speed_mps=math.inf)
    with pytest.raises(ConfigError, match="dt_s=nan"):
        KinematicBackend(analysis, math.nan)


def test_set_values_parse_as_toml_then_json_then_text():
    from mjtestbed.cli.options import parse_set

    got = parse_set(
        ["a=inf", "b=nan", "c=Infinity", "d=null", "e=rolling", "f=0.4", "g=[1, 2]",
         'h={"k": 1}', "i=true", "j=-inf", "k=5", 'l="quoted text"', "m.n = 3"]
    )  # fmt: skip
    assert got["a"] == math.inf and math.isnan(got["b"]) and got["c"] == math.inf
    assert got["d"] is None and got["e"] == "rolling" and got["f"] == 0.4
    assert got["g"] == [1, 2] and got["h"] == {"k": 1} and got["i"] is True
    assert got["j"] == -math.inf and got["k"] == 5 and got["l"] == "quoted text"
    assert got["m.n"] == 3
    for bad in ("novalue", "=3"):
        with pytest.raises(ConfigError, match=r"dotted\.key=value"):
            parse_set([bad])
