"""Fractal Perlin noise and the shipped presets."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.errors import ConfigError
from mjtestbed.terrain.analysis import analyze
from mjtestbed.terrain.noise import fractal_perlin, perlin
from mjtestbed.terrain.presets import (
    TerrainPreset,
    generate,
    generate_preset,
    list_presets,
    load_preset_config,
)


def test_same_seed_gives_byte_identical_maps_and_different_seeds_differ():
    a = generate_preset("small_test", seed=11)
    b = generate_preset("small_test", seed=11)
    c = generate_preset("small_test", seed=12)
    assert a.elevation_m.tobytes() == b.elevation_m.tobytes()
    assert a.elevation_m.tobytes() != c.elevation_m.tobytes()
    g1 = fractal_perlin((64, 80), rng=np.random.default_rng(5))
    g2 = fractal_perlin((64, 80), rng=5)
    assert g1.tobytes() == g2.tobytes()


def test_perlin_is_bounded_smooth_and_not_zero_on_posts():
    n = perlin((200, 300), scale_m=16.0, rng=1)
    assert n.shape == (200, 300) and n.dtype == np.float64
    assert np.abs(n).max() <= 1.0
    assert n.std() > 0.1  # the random lattice offset keeps posts off the zero lattice nodes
    # smooth: neighbouring posts (1/16 of a lattice cell apart) differ by little
    assert np.abs(np.diff(n, axis=1)).max() < 0.25


def test_fractal_noise_spectrum_follows_octaves():
    coarse = fractal_perlin((256, 256), scale_m=128.0, octaves=1, rng=2)
    fine = fractal_perlin((256, 256), scale_m=128.0, octaves=6, rng=2)
    # more octaves add fine detail: curvature (second differences) grows with each octave
    # (octave k adds amplitude 0.5^k at frequency 2^k: curvature ~ 2^k), while the standard
    # deviation, set by the coarse octaves, stays comparable.
    curv_fine = float(np.abs(np.diff(fine, 2, axis=1)).mean())
    curv_coarse = float(np.abs(np.diff(coarse, 2, axis=1)).mean())
    assert curv_fine > 4.0 * curv_coarse
    assert 0.3 < float(fine.std() / coarse.std()) < 3.0


def test_presets_are_data_and_validate():
    names = list_presets()
    assert {"high_relief", "rolling"} <= set(names)
    for name in names:
        cfg = load_preset_config(name)
        assert isinstance(cfg, TerrainPreset) and cfg.name == name
    cfg = load_preset_config("high_relief")
    assert cfg.size == 1000 and cfg.cell_size_m > 0
    with pytest.raises(ConfigError, match="preset='nope' is unknown"):
        load_preset_config("nope")


def test_invalid_preset_file_names_the_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("size = 100\ncell_size_m = -1.0\n[noise]\noctaves = 3\nwobble = 2\n")
    with pytest.raises(ConfigError) as info:
        load_preset_config(str(bad))
    msg = str(info.value)
    assert "cell_size_m" in msg and "noise.wobble" in msg


def test_size_override_keeps_cell_size_and_statistics():
    hm = generate_preset("high_relief", seed=3, size=300)
    assert hm.shape == (300, 300) and hm.cell_size_m == (1.0, 1.0)
    cfg = load_preset_config("high_relief").model_copy(update={"size": 300})
    assert np.array_equal(generate(cfg, seed=3).elevation_m, hm.elevation_m)


def test_high_relief_c_free_matches_the_paper():
    # The paper's terrain: C_free at θ_max = 30° is 27.6 % ± 3 % on 1000 x 1000.
    hm = generate_preset("high_relief", seed=7)
    assert hm.shape == (1000, 1000)
    a30 = analyze(hm, 30.0)
    assert a30.c_free == pytest.approx(0.276, abs=0.03)
    a45 = analyze(hm, 45.0)
    assert a45.c_free > a30.c_free + 0.2  # monotone, as the paper's sensitivity sweep
    key95 = analyze(hm, key_percentile=95.0).fraction(1)
    assert 0.005 < key95 < 0.03  # paper: 1.4 % of the map at P95


def test_rms_slope_amplitude_sets_the_roughness_of_every_map():
    cfg = load_preset_config("high_relief").model_copy(update={"size": 200})
    assert cfg.rms_slope_deg is not None and cfg.relief_m is None
    for seed in (0, 1):
        hm = generate(cfg, seed=seed)
        gy, gx = np.gradient(hm.elevation_m.astype(np.float64), 1.0)
        rms = np.sqrt(np.mean(gx**2 + gy**2))
        assert rms == pytest.approx(np.tan(np.radians(cfg.rms_slope_deg)), rel=1e-4)
    assert TerrainPreset(name="x").relief_m == 100.0  # the default amplitude
    with pytest.raises(ValueError, match="only one of relief_m"):
        TerrainPreset(name="x", relief_m=10.0, rms_slope_deg=20.0)


def test_rolling_is_mostly_traversable():
    a = analyze(generate_preset("rolling", seed=1, size=500))
    assert a.c_free > 0.9


def test_noise_rejects_bad_parameters():
    with pytest.raises(ConfigError, match="octaves=0"):
        fractal_perlin((8, 8), octaves=0)
    with pytest.raises(ConfigError, match=r"persistence=1\.5"):
        fractal_perlin((8, 8), persistence=1.5)
    with pytest.raises(ConfigError, match="scale_m=0"):
        perlin((8, 8), scale_m=0)
