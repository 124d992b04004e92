"""The soil table: cone index by USCS type and moisture, soil climates, the texture rule (TOML)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mjtestbed.errors import ConfigError, format_validation_error
from mjtestbed.paths import data_dir

CLIMATES_DOC = "arid, temperate, wet (the shipped table's [climates])"
_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class SoilType(BaseModel):
    """One soil type: its code, strength at the two ends of the moisture state, colour."""

    model_config = _FROZEN

    code: int = Field(ge=1, le=254, description="uint8 code in soil rasters (0 = no soil).")
    name: str = Field(description="Long name.")
    ci_dry: float = Field(gt=0, description="Cone index at w = 0 (dry), psi.")
    ci_saturated: float = Field(gt=0, description="Cone index at w = 1 (saturated), psi.")
    remolding_index: float = Field(gt=0, le=1.5, description="RI: RCI = CI x RI.")
    colour: tuple[int, int, int] = Field(description="RGB of soil.png, 0-255.")
    source: str = Field(description="Where the values come from.")


class SoilClimate(BaseModel):
    """A soil climate preset: initial wetness, its moisture dynamics, the procedural shares."""

    model_config = _FROZEN

    description: str = ""
    wetness_base: float = Field(ge=0, le=1, description="Mean initial wetness w.")
    wetness_twi_gain: float = Field(ge=0, le=1, description="dw per standard deviation of TWI.")
    storage_mm: float = Field(gt=0, description="Rain (mm) that takes dry soil to 1 - 1/e.")
    drying_e_fold_h: float = Field(gt=0, description="Dry hours that take w down by 1/e.")
    type_shares: dict[str, float] = Field(description="Share of the map by type (sum 1).")
    source: str = ""

    @model_validator(mode="after")
    def _shares(self) -> Self:
        if any(v < 0 for v in self.type_shares.values()):
            raise ValueError("type_shares must be >= 0")
        total = sum(self.type_shares.values())
        if abs(total - 1.0) > 1e-6:
            raise ValueError(f"type_shares sum to {total:g}, not 1")
        return self


class TextureRule(BaseModel):
    """The sand/silt/clay to USCS rule (:func:`mjtestbed.terrain.soil.raster.texture_to_uscs`)."""

    model_config = _FROZEN

    fine_grained_min_fines_pct: float = Field(50.0, ge=0, le=100)
    fat_clay_min_clay_pct: float = Field(40.0, ge=0, le=100)
    lean_clay_min_clay_pct: float = Field(15.0, ge=0, le=100)
    clean_sand_max_fines_pct: float = Field(12.0, ge=0, le=100)
    source: str = ""


class SoilTable(BaseModel):
    """The whole table (``terrain/soil/uscs.toml``); user-replaceable with ``--soil-table``."""

    model_config = _FROZEN

    format: str = "mjtestbed.soil_table"
    format_version: int = 1
    description: str = ""
    twi_order: list[str] = Field(description="Type names from ridge (dry) to valley (wet).")
    sources: dict[str, str] = Field(default_factory=dict)
    types: dict[str, SoilType]
    climates: dict[str, SoilClimate]
    texture: TextureRule = TextureRule()

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        codes = [t.code for t in self.types.values()]
        if len(set(codes)) != len(codes):
            raise ValueError(f"types: codes {codes} must be distinct")
        if sorted(self.twi_order) != sorted(self.types):
            raise ValueError(f"twi_order {self.twi_order} must list every type once")
        for name, clim in self.climates.items():
            unknown = set(clim.type_shares) - set(self.types)
            if unknown:
                raise ValueError(f"climates.{name}.type_shares: unknown types {sorted(unknown)}")
        for name in ("CH", "ML", "SP"):
            if name not in self.types:
                raise ValueError(f"types: {name} is needed by the texture rule")
        return self

    def climate(self, name: str) -> SoilClimate:
        """The named climate preset.

        Raises:
            ConfigError: an unknown name (the message lists the known ones).
        """
        try:
            return self.climates[name]
        except KeyError:
            known = ", ".join(self.climates)
            raise ConfigError(f"soil climate={name!r} is unknown; known: {known}") from None

    def code_of(self, name: str) -> int:
        """The uint8 code of a type name."""
        return self.types[name].code

    def lut(self, field: str) -> np.ndarray:
        """A 256-entry float64 lookup of a per-type number by code (NaN where no type)."""
        out = np.full(256, np.nan)
        for t in self.types.values():
            out[t.code] = float(getattr(t, field))
        return out

    def name_by_code(self) -> dict[int, str]:
        """``{code: type name}``."""
        return {t.code: name for name, t in self.types.items()}


def default_table_path() -> Path:
    """``terrain/soil/uscs.toml``."""
    return data_dir("terrain") / "soil" / "uscs.toml"


def load_soil_table(path: str | Path | None = None) -> SoilTable:
    """Load and validate a soil table (the shipped one by default).

    Raises:
        ConfigError: a missing file, bad TOML, or an invalid field (named).
    """
    path = default_table_path() if path is None else Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"soil table {path}: cannot read it ({exc.strerror})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"soil table {path} is not valid TOML: {exc}") from exc
    try:
        return SoilTable.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"soil table {path.name}: {format_validation_error(exc)}") from exc


__all__ = ["SoilClimate", "SoilTable", "SoilType", "TextureRule", "load_soil_table"]
