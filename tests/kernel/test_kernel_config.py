"""Episode configs: the shipped default, validation messages, overrides, hashes, seeds."""

from __future__ import annotations

import pytest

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
