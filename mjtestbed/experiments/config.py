"""Experiment configs (A, B, C, sensitivity): pydantic models loaded from
``experiments/*.toml``."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from mjtestbed.errors import ConfigError
from mjtestbed.paths import data_dir
from mjtestbed.runtime.tomlio import deep_merge  # noqa: F401  (re-exported)
from mjtestbed.terrain.mobility import MobilityConfig

_FROZEN = ConfigDict(frozen=True, extra="forbid")

Physics = Literal["mujoco", "kinematic", "warp"]
"""The physics backend of supply-run episodes."""


AoBbox = Annotated[
    tuple[float, float, float, float] | None,
    Field(description="AO (W, S, E, N) of file, in bbox_crs units (deg for lonlat)."),
]
AoBboxCrs = Annotated[
    Literal["lonlat", "file"],
    Field(description="CRS of bbox: WGS-84 lon/lat degrees, or the file's own CRS."),
]
AoResample = Annotated[
    float | None, Field(gt=0, description="Resample the AO to this analysis cell size, m.")
]
"""The fields of an area of operations cut from a DEM (Experiment A's terrain and C's)."""


class TerrainSpec(BaseModel):
    """The one synthetic map an experiment runs on (paper section 7: one heightmap for all)."""

    model_config = _FROZEN

    preset: str = Field("high_relief", description="Shipped terrain preset (terrain/*.toml).")
    seed: int = Field(7, ge=0, description="Terrain seed (fixed for the whole experiment).")
    size: int | None = Field(
        None, ge=8, le=4096, description="Grid posts per side (None: the preset's size)."
    )
    method: Literal["central", "horn"] = Field(
        "central", description="Slope method: central differences (paper eq. 1-3) or Horn."
    )
    file: str | None = Field(
        None, description="An AO from a DEM instead of the preset (GeoTIFF, DTED, SRTM .hgt)."
    )
    bbox: AoBbox = None
    bbox_crs: AoBboxCrs = "lonlat"
    resample_m: AoResample = None


class PhysicsCheckConfig(BaseModel):
    """Experiment A beyond the paper: spawn a subset of both sets in MuJoCo and watch it."""

    model_config = _FROZEN

    n: int = Field(40, ge=0, description="Spawns per method checked in MuJoCo (0 = skip).")
    patch_m: float = Field(
        48.0, gt=8, description="Side of the square terrain patch around the spawn, m."
    )
    cell_size_m: float | None = Field(
        None, gt=0, description="Physics heightfield cell size, m (None: the map's own)."
    )
    hold_s: float = Field(
        3.0, gt=0, description="Zero command after settling; skid above slide_m = slid, s."
    )
    drive_s: float = Field(4.0, gt=0, description="Then drive uphill at drive_speed_mps, s.")
    drive_speed_mps: float = Field(2.0, gt=0, description="Commanded forward speed, m/s.")
    slide_m: float = Field(
        0.5, gt=0, description="Skid (ground motion the tracks do not explain) = sliding, m."
    )
    clearance_m: float = Field(
        3.0,
        ge=0,
        description="Beyond the paper: a third set, terrain-aware with this clearance from "
        "NO_GO (about the hull's half-diagonal), is probed too; 0 = skip it, m.",
    )
    climb_m: float = Field(
        1.0,
        gt=0,
        description="Uphill progress (along the gradient) during the drive that counts as "
        "mobile, m; less is immobilised.",
    )


class ExperimentAConfig(BaseModel):
    """Experiment A: initialization validity, uniform random vs terrain-aware spawns."""

    model_config = _FROZEN

    seed: int = Field(2026, ge=0, description="Root seed of the SeedSequence tree.")
    runs: int = Field(1000, ge=1, description="Spawns per method.")
    terrain: TerrainSpec = Field(default_factory=TerrainSpec)
    slope_max_deg: float = Field(30.0, gt=0, lt=90, description="NO_GO threshold θ_max, °.")
    extra_slope_max_deg: tuple[float, ...] = Field(
        (45.0,), description="Further θ_max values the same spawns are judged at, °."
    )
    key_percentile: float = Field(80.0, ge=0, le=100, description="KEY_TERRAIN percentile, %.")
    classes: tuple[str, ...] = Field(
        ("MOBILITY_CORRIDOR", "KEY_TERRAIN"),
        description="Classes the terrain-aware sampler draws from (paper eq. 4: all traversable).",
    )
    clearance_m: float = Field(
        0.0, ge=0, description="Terrain-aware spawns keep this distance from NO_GO, m."
    )
    mobility: MobilityConfig = Field(
        default_factory=MobilityConfig,
        description="Mobility classifier the spawns are judged and drawn with: footprint-aware "
        "(default, consistent with the physics) or 'point' (the paper's Table 1 exactly).",
    )
    physics: PhysicsCheckConfig = Field(default_factory=PhysicsCheckConfig)

    @field_validator("classes")
    @classmethod
    def _known_classes(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        from mjtestbed.enums import TerrainClass

        for name in v:
            if name not in TerrainClass.__members__ or name == "NO_GO":
                raise ValueError(f"class {name!r} is not KEY_TERRAIN or MOBILITY_CORRIDOR")
        return v


class Condition(BaseModel):
    """One arm of Experiment B."""

    model_config = _FROZEN

    name: str = Field(min_length=1, description="Arm name, e.g. permissive or contested.")
    interdiction_rate: float = Field(ge=0, le=1, description="Interdiction probability p.")


class ExperimentBConfig(BaseModel):
    """Experiment B: logistics stress, permissive vs contested supply runs."""

    model_config = _FROZEN

    seed: int = Field(2026, ge=0, description="Root seed of the SeedSequence tree.")
    runs: int = Field(100, ge=1, description="Supply runs per condition.")
    sut: str = Field("greedy", description="Planner under test (the paper's baseline: greedy).")
    physics: Physics = Field(
        "mujoco", description="Physics backend of the episodes (mujoco: the reference)."
    )
    paired: bool = Field(
        True,
        description="Run i of every condition uses the same episode seed (same start, goal and "
        "random stream), so conditions differ only in their parameters.",
    )
    conditions: tuple[Condition, ...] = Field(
        (
            Condition(name="permissive", interdiction_rate=0.0),
            Condition(name="contested", interdiction_rate=0.4),
        ),
        min_length=1,
    )
    episode: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides (nested tables) on top of the shipped supply-run episode config.",
    )


class SensitivityConfig(BaseModel):
    """Sensitivity sweeps (paper section 6.4) plus a second planner."""

    model_config = _FROZEN

    seed: int = Field(2026, ge=0, description="Root seed of the SeedSequence tree.")
    runs: int = Field(100, ge=1, description="Supply runs per interdiction rate and planner.")
    terrain: TerrainSpec = Field(default_factory=TerrainSpec)
    slope_max_deg: tuple[float, ...] = Field(
        (15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0), min_length=2, description="θ_max sweep, °."
    )
    key_percentile: tuple[float, ...] = Field(
        (50.0, 60.0, 70.0, 80.0, 90.0, 95.0), min_length=2, description="P_k sweep, %."
    )
    spawn_probe_n: int = Field(
        1000, ge=1, description="Uniform-random spawns judged at each θ_max of the sweep."
    )
    interdiction_rate: tuple[float, ...] = Field(
        (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6), min_length=2, description="Interdiction sweep."
    )
    suts: tuple[str, ...] = Field(("greedy", "risk_aware"), min_length=1, description="Planners.")
    physics: Physics = Field("kinematic", description="Physics backend of the episodes.")
    paired: bool = Field(True, description="Run i of every sweep point shares its episode seed.")
    episode: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides (nested tables) on top of the shipped supply-run episode config.",
    )


class ThreatTemplate(BaseModel):
    """The threats of Experiment C: each drawn on the map (``xy = "sampled"``) with these."""

    model_config = _FROZEN

    radius_m: float = Field(30.0, gt=0, description="Reach: range of sight and fire, m.")
    hazard_per_s: float = Field(0.02, ge=0, description="Interdiction rate per second of exposure.")
    height_m: float = Field(3.0, ge=0, description="Sensor height above the ground, m.")
    targets: Literal["all", "supply"] = Field(
        "supply",
        description="What the threats interdict: supply (tankers only, an ambush on the "
        "supply lines, so that the logistics planner's choices decide) or all.",
    )


class CTerrain(BaseModel):
    """One terrain of Experiment C: the episode's own map, or an AO cut from a DEM."""

    model_config = _FROZEN

    name: str = Field(
        pattern=r"^[a-z][a-z0-9_]*$",
        description="Terrain name (lower case, digits, _): the condition prefix and the "
        "episodes' terrain column.",
    )
    file: str | None = Field(
        None,
        description="A DEM (GeoTIFF, DTED, SRTM .hgt): a path, or the name of one shipped in "
        "terrain/; None: the episode's own map (the supply run's procedural hills).",
    )
    bbox: AoBbox = None
    bbox_crs: AoBboxCrs = "lonlat"
    resample_m: AoResample = None
    runs: int | None = Field(
        None, ge=1, description="Episodes per condition on this ground (None: the experiment's)."
    )
    threat: ThreatTemplate | None = Field(
        None,
        description="The threats on this ground (its omitted fields take ThreatTemplate's "
        "defaults); None: the experiment's threat.",
    )
    episode: dict[str, Any] = Field(
        default_factory=dict,
        description="Episode overrides on this ground, merged over the experiment's episode "
        "(mission distance, tick budget, logistics scale, rendezvous reach).",
    )

    @model_validator(mode="after")
    def _ao_needs_a_file(self) -> CTerrain:
        if self.file is None and (self.bbox is not None or self.resample_m is not None):
            raise ValueError(f"terrain {self.name!r}: bbox and resample_m cut an AO from file")
        return self


class ExperimentCConfig(BaseModel):
    """Experiment C: the logistics stress test, logistics planners against threat densities."""

    model_config = _FROZEN

    seed: int = Field(2026, ge=0, description="Root seed of the SeedSequence tree.")
    runs: int = Field(40, ge=1, description="Episodes per planner and threat density.")
    physics: Literal["mujoco", "kinematic"] = Field(
        "kinematic", description="Physics backend of the episodes."
    )
    paired: bool = Field(
        True, description="Run i of every condition shares its episode seed (common numbers)."
    )
    planners: tuple[Literal["nearest", "covered", "external"], ...] = Field(
        ("nearest", "covered"),
        min_length=1,
        description="Logistics planners compared (the first is the reference); external: the "
        "lockstep SUT of --sut-cmd or --sut-endpoint plans (protocol 2).",
    )
    threat_densities: tuple[int, ...] = Field(
        (0, 2, 4), min_length=1, description="Threats on the map, one condition each."
    )
    threat: ThreatTemplate = Field(default_factory=ThreatTemplate)
    terrains: tuple[CTerrain, ...] = Field(
        (CTerrain(name="procedural"),),
        min_length=1,
        description="The ground, one set of conditions each (the first keeps the bare "
        "condition names, the others are prefixed <name>-); the paired design holds within one.",
    )
    episode: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides (nested tables) on top of the shipped supply-run episode "
        "config: the fleet, and a [resupply] with model = 'rendezvous'.",
    )

    @field_validator("threat_densities")
    @classmethod
    def _densities(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(d < 0 for d in v) or len(set(v)) != len(v):
            raise ValueError(f"threat_densities={list(v)} must be distinct counts >= 0")
        return v

    @field_validator("planners")
    @classmethod
    def _planners(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(v)) != len(v):
            raise ValueError(f"planners={list(v)} names a planner twice")
        return v

    @field_validator("terrains")
    @classmethod
    def _terrains(cls, v: tuple[CTerrain, ...]) -> tuple[CTerrain, ...]:
        names = [t.name for t in v]
        if len(set(names)) != len(names):
            raise ValueError(f"terrains names {names} must be distinct")
        return v


_MODELS: dict[str, type[BaseModel]] = {
    "a": ExperimentAConfig,
    "b": ExperimentBConfig,
    "c": ExperimentCConfig,
    "sensitivity": SensitivityConfig,
}


def default_config_path(name: str) -> Path:
    """The shipped config of experiment ``name`` (``experiments/<name>.toml``)."""
    return data_dir("experiments") / f"{name}.toml"


def load_experiment_config(name: str, path: str | Path | None = None) -> BaseModel:
    """Load and validate an experiment config.

    Args:
        name: ``a``, ``b``, ``c`` or ``sensitivity``.
        path: a TOML file; None loads the shipped one.

    Raises:
        ConfigError: unknown experiment, missing file, bad TOML or an invalid field (named).
    """
    if name not in _MODELS:
        raise ConfigError(f"experiment={name!r} is not one of {sorted(_MODELS)}")
    path = default_config_path(name) if path is None else Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from exc
    return parse_experiment_config(name, data, source=str(path))


def parse_experiment_config(name: str, data: dict[str, Any], *, source: str = "config") -> Any:
    """Validate a mapping into the config model of experiment ``name``.

    Raises:
        ConfigError: naming each bad field and its rule.
    """
    try:
        return _MODELS[name].model_validate(data)
    except ValidationError as exc:
        errs = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or '<root>'}: {e['msg']} (got {e.get('input')!r})"
            for e in exc.errors()
        )
        raise ConfigError(f"{source}: {errs}") from exc
