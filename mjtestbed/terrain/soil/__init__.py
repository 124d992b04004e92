"""The soil layer: USCS type, moisture and strength per cell, and the NRMM mobility on it.

Opt-in: without a soil layer (or with ``climate="paper"``) every analysis is the paper's
slope-only one. Guide: ``docs/soil.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil.classes import CAUSES, SoilClasses, apply_soil
from mjtestbed.terrain.soil.layer import NO_SOIL, SoilLayer, layer_from_codes, rci_at
from mjtestbed.terrain.soil.moisture import step_wetness, wetness_after
from mjtestbed.terrain.soil.nrmm import NrmmFigures, NrmmVehicle, tracked_vehicle_figures
from mjtestbed.terrain.soil.procedural import SOIL_SPAWN_KEY, procedural_soil, soil_rng
from mjtestbed.terrain.soil.raster import (
    broken_source_rule,
    load_lookup,
    soil_from_classes,
    soil_from_texture,
    texture_to_uscs,
)
from mjtestbed.terrain.soil.table import SoilTable, load_soil_table

PAPER = "paper"
"""The climate name that means "no soil layer": the paper's slope-only classes."""


def build_soil(
    hm: Heightmap,
    climate: str = "temperate",
    *,
    soil_file: str | Path | None = None,
    lookup: str | Path | None = None,
    texture: tuple[str | Path, str | Path, str | Path] | None = None,
    table: SoilTable | str | Path | None = None,
    rng: np.random.Generator | int | None = None,
    dem_name: str = "the DEM",
) -> SoilLayer:
    """The soil layer of ``hm``: from a class raster, from texture rasters, or procedural.

    Args:
        hm: the DEM the layer belongs to.
        climate: a climate of the table (``arid``, ``temperate``, ``wet`` in the shipped one).
        soil_file: a GeoTIFF of soil classes (values = the table's codes, or ``lookup``'s keys).
        lookup: a TOML ``[codes]`` table mapping raster values to USCS types.
        texture: sand, silt and clay GeoTIFFs (g/kg, SoilGrids) instead of ``soil_file``.
        table: a :class:`SoilTable` or a TOML path (the shipped ``terrain/soil/uscs.toml``).
        rng: the procedural source's stream (``soil_rng(seed)`` in the CLI).
        dem_name: how error messages name the DEM (its file name).

    Raises:
        ConfigError: both a class file and texture, a lookup without a class file, ``paper``.
        TerrainError: a raster that does not align with the DEM (CRS, extent) or bad codes.
    """
    if climate == PAPER:
        raise ConfigError("soil climate 'paper' means no soil layer; do not build one")
    why = broken_source_rule(soil_file, lookup, texture)
    if why is not None:
        raise ConfigError(why)
    tab = table if isinstance(table, SoilTable) else load_soil_table(table)
    tab.climate(climate)
    if soil_file is not None:
        lut = load_lookup(lookup, tab) if lookup is not None else None
        return soil_from_classes(soil_file, hm, tab, climate, lut, dem_name)
    if texture is not None:
        return soil_from_texture(texture, hm, tab, climate, dem_name)
    return procedural_soil(hm, tab, climate, rng)


def analyze_soil(
    analysis: TerrainAnalysis, layer: SoilLayer, vehicle: NrmmFigures | None = None
) -> TerrainAnalysis:
    """:func:`apply_soil` with the shipped tracked vehicle's NRMM figures by default."""
    return apply_soil(analysis, layer, vehicle or tracked_vehicle_figures())


__all__ = [
    "CAUSES",
    "NO_SOIL",
    "PAPER",
    "SOIL_SPAWN_KEY",
    "NrmmFigures",
    "NrmmVehicle",
    "SoilClasses",
    "SoilLayer",
    "SoilTable",
    "analyze_soil",
    "apply_soil",
    "build_soil",
    "layer_from_codes",
    "load_soil_table",
    "procedural_soil",
    "rci_at",
    "soil_from_classes",
    "soil_from_texture",
    "soil_rng",
    "step_wetness",
    "texture_to_uscs",
    "tracked_vehicle_figures",
    "wetness_after",
]
