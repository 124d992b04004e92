"""A soil layer asked for by name: where it comes from, its climate and the rain before it.

:class:`SoilSpec` is what ``[terrain.soil]`` of an episode config and the ``--soil-*`` options of
``terrain analyze`` and ``episode run`` hold; :func:`soil_analysis` turns it into soil- and
moisture-aware classes on a terrain analysis, the same way for both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.soil.raster import broken_source_rule

_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class SoilSpec(BaseModel):
    """A soil layer: its source, climate and the rain on its initial moisture (or one moisture
    state on every cell)."""

    model_config = _FROZEN

    climate: str = Field(
        "temperate",
        description="Soil climate of the table (arid, temperate, wet in the shipped one); "
        "'paper': no soil layer, the slope-only classes.",
    )
    file: str | None = Field(
        None, description="GeoTIFF of soil classes in the DEM's CRS over its extent."
    )
    lookup: str | None = Field(
        None, description="TOML [codes] table mapping the file's values to USCS types."
    )
    texture: tuple[str, str, str] | None = Field(
        None, description="Sand, silt and clay GeoTIFFs (g/kg, SoilGrids) instead of file."
    )
    table: str | None = Field(None, description="Soil table TOML (None: the shipped one).")
    rain_mm_h: float = Field(0.0, ge=0.0, description="Rain before the episode, mm/h.")
    rain_h: float = Field(0.0, ge=0.0, description="Hours of that rain before the episode.")
    wetness: float | None = Field(
        None,
        ge=0.0,
        le=1.0,
        description="Moisture state of the whole map (0 dry ... 1 saturated): every cell at "
        "this wetness, instead of the climate's initial moisture and rain (None: those).",
    )

    @model_validator(mode="after")
    def _sources(self) -> SoilSpec:
        if self.climate == "paper" and (self.file or self.lookup or self.texture or self.table):
            raise ValueError("climate='paper' means no soil layer: drop file, lookup, texture")
        if self.wetness is not None and (self.rain_mm_h or self.rain_h):
            raise ValueError("wetness sets every cell's moisture: drop rain_mm_h and rain_h")
        why = broken_source_rule(self.file, self.lookup, self.texture)
        if why is not None:
            raise ValueError(why)
        return self

    @property
    def active(self) -> bool:
        """False for ``climate = "paper"``: no layer at all."""
        return self.climate != "paper"


def soil_analysis(
    analysis: TerrainAnalysis, spec: SoilSpec, seed: int, *, dem_name: str = "the DEM"
) -> TerrainAnalysis:
    """``analysis`` with soil- and moisture-aware classes from ``spec`` (unchanged for
    ``paper``); a procedural layer draws from ``soil_rng(seed)``; ``spec.wetness`` puts every
    cell at that moisture state.

    Raises:
        ConfigError: a bad source combination or climate.
        TerrainError: a raster that does not align with the DEM (CRS, extent) or bad codes.
    """
    if not spec.active:
        return analysis
    from mjtestbed.terrain.soil import analyze_soil, build_soil, soil_rng

    layer = build_soil(
        analysis.heightmap,
        spec.climate,
        soil_file=spec.file,
        lookup=spec.lookup,
        texture=spec.texture,
        table=spec.table,
        rng=soil_rng(seed),
        dem_name=dem_name,
    )
    if spec.wetness is not None:
        layer = layer.with_wetness(np.full(layer.type_code.shape, spec.wetness, np.float32))
    elif spec.rain_h > 0.0:
        steps = max(1, round(spec.rain_h))
        layer = layer.after_weather([spec.rain_mm_h] * steps, spec.rain_h / steps)
    return analyze_soil(analysis, layer)


def dem_label(path: str | Path | None) -> str:
    """How error messages name a DEM: its file name, or the preset's."""
    return Path(path).name if path is not None else "the preset DEM"


__all__ = ["SoilSpec", "dem_label", "soil_analysis"]
