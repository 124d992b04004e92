"""Terrain presets: pydantic configs loaded from ``terrain/*.toml`` and the maps they generate."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mjtestbed.errors import ConfigError, format_validation_error
from mjtestbed.paths import data_dir
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.noise import fractal_perlin


class NoiseConfig(BaseModel):
    """Fractal Perlin noise parameters (see :func:`mjtestbed.terrain.noise.fractal_perlin`)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    scale_m: float = Field(
        256.0, gt=0, description="Lattice spacing of the coarsest octave (feature size), metres."
    )
    octaves: int = Field(6, ge=1, le=16, description="Number of octaves (dimensionless).")
    lacunarity: float = Field(
        2.0, gt=1.0, le=8.0, description="Frequency ratio between octaves (dimensionless)."
    )
    persistence: float = Field(
        0.5, gt=0.0, le=1.0, description="Amplitude ratio between octaves (dimensionless)."
    )


class TerrainPreset(BaseModel):
    """A procedural terrain: grid size, cell size, relief and noise.

    Elevation is ``base_elevation_m + a * n`` where ``n`` is the normalised fractal noise (in
    ``[-1, 1]``, typically within ``±0.6``) and the amplitude ``a`` is set by one of:

    * ``relief_m``: a fixed amplitude in metres (100 m when neither is given);
    * ``rms_slope_deg``: the amplitude that gives this map a root-mean-square gradient
      ``sqrt(mean |∇E|²) = tan(rms_slope_deg)`` (central differences). This fixes the roughness
      of every generated map, so slope statistics such as C_free vary far less between seeds
      and sizes than with a fixed amplitude.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(description="Preset name (the TOML file stem).")
    description: str = Field("", description="What this terrain is for.")
    size: int = Field(1000, ge=2, le=16384, description="Grid posts per side (rows = cols).")
    cell_size_m: float = Field(1.0, gt=0, description="Grid spacing dx = dy, metres.")
    base_elevation_m: float = Field(0.0, description="Elevation of the noise mean, metres.")
    relief_m: float | None = Field(
        None, gt=0, description="Elevation per unit of normalised noise, metres."
    )
    rms_slope_deg: float | None = Field(
        None,
        gt=0,
        lt=90,
        description="Scale each map to this RMS slope: sqrt(mean |grad E|^2) = tan(value), deg.",
    )
    noise: NoiseConfig = Field(default_factory=NoiseConfig, description="Noise parameters.")

    @model_validator(mode="before")
    @classmethod
    def _default_relief(cls, data: object) -> object:
        # Neither amplitude given: the historical default, relief_m = 100 m.
        if isinstance(data, dict) and data.get("relief_m") is None:
            if data.get("rms_slope_deg") is None:
                return {**data, "relief_m": 100.0}
        return data

    @model_validator(mode="after")
    def _one_amplitude(self) -> TerrainPreset:
        if self.relief_m is not None and self.rms_slope_deg is not None:
            raise ValueError(
                f"set only one of relief_m ({self.relief_m}) or rms_slope_deg "
                f"({self.rms_slope_deg})"
            )
        return self


def _preset_dir() -> Path:
    return data_dir("terrain")


def list_presets() -> list[str]:
    """Names of the shipped presets (``terrain/*.toml`` stems), sorted."""
    return sorted(p.stem for p in _preset_dir().glob("*.toml"))


def load_preset_config(name: str) -> TerrainPreset:
    """Load and validate a preset by name, or from a path to a TOML file.

    Raises:
        ConfigError: unknown preset or invalid field (the message names the field).
    """
    path = Path(name)
    if path.suffix != ".toml" or not path.is_file():
        path = _preset_dir() / f"{name}.toml"
        if not path.is_file():
            raise ConfigError(
                f"preset={name!r} is unknown; available presets: {', '.join(list_presets())}"
            )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"preset file {path} is not valid TOML: {exc}") from exc
    data.setdefault("name", path.stem)
    try:
        return TerrainPreset.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"preset {path.name}: {format_validation_error(exc)}") from exc


def generate(
    preset: TerrainPreset, seed: int | np.random.Generator = 0, size: int | None = None
) -> Heightmap:
    """Generate a heightmap from a preset config.

    Args:
        preset: the configuration.
        seed: integer seed (or a Generator); the same seed gives byte-identical maps.
        size: override of ``preset.size`` (posts per side); the cell size and noise scale in
            metres are kept, so slope statistics do not depend on the size.

    Returns:
        A ``size x size`` Heightmap with origin (0, 0) and no CRS.
    """
    n = preset.size if size is None else int(size)
    if n < 2:
        raise ConfigError(f"size={n} must be >= 2")
    rng = np.random.default_rng(seed)
    cfg = preset.noise
    noise = fractal_perlin(
        (n, n),
        cell_size_m=preset.cell_size_m,
        scale_m=cfg.scale_m,
        octaves=cfg.octaves,
        lacunarity=cfg.lacunarity,
        persistence=cfg.persistence,
        rng=rng,
    )
    if preset.relief_m is not None:
        amplitude = preset.relief_m
    else:
        gy, gx = np.gradient(noise, preset.cell_size_m)
        rms = float(np.sqrt(np.mean(gx * gx + gy * gy)))
        if rms == 0.0:
            raise ConfigError(f"preset {preset.name}: the noise is flat; cannot set rms_slope_deg")
        amplitude = np.tan(np.radians(preset.rms_slope_deg)) / rms
    noise *= amplitude
    noise += preset.base_elevation_m
    return Heightmap.from_array(noise.astype(np.float32), preset.cell_size_m)


def generate_preset(name: str, seed: int = 0, size: int | None = None) -> Heightmap:
    """Generate the named preset (``terrain/<name>.toml``).

    Args:
        name: preset name, e.g. ``high_relief`` or ``rolling``.
        seed: integer seed; the same seed gives byte-identical maps.
        size: optional override of the grid size (posts per side).
    """
    return generate(load_preset_config(name), seed=seed, size=size)
