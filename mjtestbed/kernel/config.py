"""Episode configuration: one pydantic model, loaded from TOML, that fixes a supply run."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mjtestbed.enums import EventTopic
from mjtestbed.errors import ConfigError
from mjtestbed.fleet.config import FleetConfig
from mjtestbed.fleet.resupply import ResupplyConfig
from mjtestbed.kernel.weather import WeatherConfig
from mjtestbed.logistics.constraints import ConstraintConfig
from mjtestbed.logistics.manager import LogisticsConfig as _ManagerLogisticsConfig
from mjtestbed.paths import data_dir
from mjtestbed.runtime.tomlio import deep_merge
from mjtestbed.terrain.ao import DEFAULT_MAX_MEMORY_MB
from mjtestbed.terrain.geo import GeoConfig
from mjtestbed.terrain.mobility import MobilityConfig
from mjtestbed.terrain.presets import TerrainPreset
from mjtestbed.terrain.soil.spec import SoilSpec

DEFAULT_CONFIG_NAME = "supply_run.toml"
"""File name of the shipped default episode config in ``data_dir("experiments")``."""

# allow_inf_nan=False: "inf"/"nan" (TOML, JSON Infinity) fail as "Input should be a finite number"
_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class TerrainConfig(BaseModel):
    """Where the map comes from and how it is classified."""

    model_config = _FROZEN

    preset: str | None = Field(
        None, description="Name of a shipped terrain preset (terrain/*.toml); or use procedural."
    )
    procedural: TerrainPreset | None = Field(
        None, description="An inline terrain preset (same fields as terrain/*.toml)."
    )
    file: str | None = Field(
        None, description="A heightmap file (PNG + sidecar, .npy, GeoTIFF) instead of a preset."
    )
    size: int | None = Field(
        None, ge=8, le=4096, description="Grid posts per side, overriding the preset's size."
    )
    seed: int | None = Field(
        None,
        ge=0,
        description="Fixed terrain seed; None derives the terrain from the episode seed.",
    )
    slope_max_deg: float = Field(
        30.0, gt=0, lt=90, description="NO_GO threshold θ_max and the vehicle's traction limit, °."
    )
    key_percentile: float = Field(
        80.0, ge=0, le=100, description="Elevation percentile P_k above which is KEY_TERRAIN, %."
    )
    physics_cell_size_m: float | None = Field(
        0.4,
        gt=0,
        description="Cell size the MuJoCo heightfield is resampled to, m (None keeps the map's).",
    )
    bbox: tuple[float, float, float, float] | None = Field(
        None,
        description="Area of operations cut from terrain.file: (W, S, E, N) in bbox_crs units "
        "(deg for lonlat); the file is read windowed, only these pixels.",
    )
    bbox_crs: Literal["lonlat", "file"] = Field(
        "lonlat",
        description="CRS of bbox: 'lonlat' = WGS-84 lon/lat degrees, 'file' = the file's own "
        "CRS (metres for UTM, world metres for PNG/.npy).",
    )
    window: tuple[int, int, int, int] | None = Field(
        None,
        description="Pixel window (row0, col0, rows, cols) of terrain.file, inside the bbox crop "
        "when a bbox is given.",
    )
    resample_m: float | None = Field(
        None, gt=0, description="Resample the AO to this uniform analysis cell size, m."
    )
    max_memory_mb: float = Field(
        DEFAULT_MAX_MEMORY_MB,
        gt=0,
        description="Refuse an AO whose estimated grid and analysis memory exceeds this, MB.",
    )
    physics_window_posts: int | None = Field(
        None,
        ge=64,
        le=2048,
        description="MuJoCo: posts per side of a paged hfield window that follows the vehicles; "
        "None pages only when the AO at physics_cell_size_m exceeds 1024 posts a side.",
    )
    geo: GeoConfig = Field(
        default_factory=GeoConfig,
        description="Geodetic origin of a map without a CRS, and the height datum (DIS).",
    )
    mobility: MobilityConfig = Field(
        default_factory=MobilityConfig,
        description="Mobility classifier: footprint-aware (default, consistent with the "
        "physics) or the paper's point classifier.",
    )
    soil: SoilSpec | None = Field(
        None,
        description="A soil layer (docs/soil.md): the classes become soil- and moisture-aware "
        "for the planners, samplers and outcome; None or climate 'paper': slope alone.",
    )

    @model_validator(mode="after")
    def _one_source(self) -> TerrainConfig:
        given = [k for k in ("preset", "procedural", "file") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                f"terrain needs exactly one of preset, procedural, file; got {given or 'none'}"
            )
        return self

    @model_validator(mode="after")
    def _ao_from_a_file(self) -> TerrainConfig:
        ao = [k for k in ("bbox", "window", "resample_m") if getattr(self, k) is not None]
        if ao and self.file is None:
            raise ValueError(f"terrain.{', terrain.'.join(ao)} cut an AO from terrain.file: set it")
        if self.bbox is not None:
            w, s, e, n = self.bbox
            if not (w < e and s < n):
                raise ValueError(f"terrain.bbox={self.bbox} must be (W, S, E, N) with W < E, S < N")
        return self


_AO_DEFAULTS = {
    "bbox": None,
    "bbox_crs": "lonlat",
    "window": None,
    "resample_m": None,
    "max_memory_mb": DEFAULT_MAX_MEMORY_MB,
    "physics_window_posts": None,
}


class MissionConfig(BaseModel):
    """The supply run: start on a corridor, goal in key terrain, time limit."""

    model_config = _FROZEN

    min_distance_m: float = Field(
        80.0, ge=0, description="Minimum straight-line start-goal distance, m."
    )
    goal_radius_m: float = Field(4.0, gt=0, description="Arrival radius around the goal, m.")
    clearance_m: float = Field(
        3.0, ge=0, description="Minimum distance of start and goal from NO_GO cells, m."
    )
    max_ticks: int = Field(1200, ge=1, description="Episode length limit (TIMEOUT), ticks.")
    control_rate_hz: float = Field(
        10.0, gt=0, le=1000, description="Kernel tick rate (SUT commands, logistics), Hz."
    )


class VehicleConfig(BaseModel):
    """Platform limits shared by both physics backends and the planners."""

    model_config = _FROZEN

    max_speed_mps: float = Field(
        5.0, gt=0, le=30, description="Top forward speed, m/s (the ICD command limit, 30)."
    )
    max_yaw_rate_rps: float = Field(
        0.8, gt=0, le=10, description="Top yaw rate, rad/s (the ICD command limit, 10)."
    )
    immobilised_time_s: float = Field(
        3.0, gt=0, description="Commanded to move but not moving this long = immobilised, s."
    )
    immobilised_speed_mps: float = Field(
        0.1, gt=0, description="Below this speed while commanded to move counts as stuck, m/s."
    )
    immobilised_command_mps: float = Field(
        0.2,
        ge=0,
        description="A track command (v ∓ ω·gauge/2) faster than this counts as 'commanded to "
        "move', m/s (both backends).",
    )
    immobilised_progress_m: float = Field(
        2.0,
        ge=0,
        description="Commanded to move for the whole progress window with less forward "
        "progress than this = immobilised, m (both backends; 0 disables the rule).",
    )
    immobilised_progress_window_s: float = Field(
        45.0,
        gt=0,
        description="Window over which forward progress is measured, s (both backends).",
    )
    kinematic_model: Literal["table", "linear"] = Field(
        "table",
        description="Kinematic backend speed rule: 'table' (the MuJoCo vehicle's mobility "
        "table: grade along the heading, side slope, command; stalls above gradeability) or "
        "'linear' (the pre-issue-14 twin: speed falls linearly with slope, NO_GO is a wall).",
    )
    mobility_table: str | None = Field(
        None,
        description="Kinematic 'table' model: a mobility table TOML (mjtestbed vehicle "
        "characterize --out DIR); None uses models/tracked_vehicle/mobility.toml.",
    )
    slope_speed_factor: float = Field(
        0.7,
        ge=0,
        le=1,
        description="Kinematic 'linear' model: top speed falls linearly by this share at θ_max.",
    )
    traction_margin_deg: float = Field(
        2.0,
        ge=0,
        le=15,
        description="MuJoCo backend: friction angle above θ_max, ° (μ = tan(θ_max + margin); "
        "2° is measured to make every traversable slope drivable; 0 is the pre-issue-20 μ).",
    )


class LogisticsConfig(_ManagerLogisticsConfig):
    """The LogisticsManager's parameters plus the episode's interdiction switch."""

    model_config = ConfigDict(allow_inf_nan=False)  # merged with the manager config's

    interdiction_rate: float | None = Field(
        None,
        ge=0,
        le=1,
        description="If set, LOGISTICS_FRICTION is engaged from tick 0 with this interdiction "
        "rate p (0.0 = permissive: every request succeeds); None leaves resupply to the threat "
        "level, the constraints table and events.",
    )
    tank_l: float | None = Field(
        None, gt=0, description="Fuel tank capacity, L (fuel-% in litres: pct * tank_l / 100)."
    )
    burn_l_per_km: float | None = Field(
        None,
        gt=0,
        description="Flat-ground burn, L/km; when set, r_base is derived from it, tank_l and the "
        "tick rate (r_base = burn / 1000 / tank_l * 100 / control_rate_hz), under eq. 5's "
        "slope term.",
    )

    def manager_config(self) -> _ManagerLogisticsConfig:
        """The part the LogisticsManager takes."""
        return _ManagerLogisticsConfig(**self.model_dump(exclude=_EPISODE_ONLY_LOGISTICS))

    def litres(self, fuel_pct: float) -> float | None:
        """A fuel share in litres of this tank (None without ``tank_l``)."""
        return None if self.tank_l is None else fuel_pct * self.tank_l / 100.0


_EPISODE_ONLY_LOGISTICS = {"interdiction_rate", "tank_l", "burn_l_per_km"}


def _derive_r_base(data: Any) -> Any:
    """Raw config data with ``logistics.r_base`` derived from ``burn_l_per_km`` when given."""
    if not isinstance(data, Mapping) or not isinstance(data.get("logistics"), Mapping):
        return data
    logi = data["logistics"]
    if logi.get("burn_l_per_km") is None:
        return data
    mission = data.get("mission") if isinstance(data.get("mission"), Mapping) else {}
    rate = mission.get("control_rate_hz", MissionConfig.model_fields["control_rate_hz"].default)
    try:
        burn, tank, rate = float(logi["burn_l_per_km"]), float(logi["tank_l"]), float(rate)
    except KeyError:
        raise ValueError("logistics.burn_l_per_km needs logistics.tank_l (L)") from None
    except (TypeError, ValueError):
        return data  # the field validators name the bad value
    if not (burn > 0 and tank > 0 and rate > 0):
        return data
    return {**data, "logistics": {**logi, "r_base": burn / 1000.0 / tank * 100.0 / rate}}


class EnvironmentConfig(BaseModel):
    """Initial environment of the operating area (events change it during the run)."""

    model_config = _FROZEN

    time_of_day_h: float = Field(10.0, ge=0, lt=24, description="Local solar time at tick 0, h.")
    visibility_m: float = Field(10_000.0, gt=0, description="Meteorological visibility, m.")
    fog_density: float = Field(0.0, ge=0, le=1, description="Fog density, 0 clear to 1 opaque.")


class SensingConfig(BaseModel):
    """Partial observability: what the SUT's sensor sees of each manifest (``[sensing]``).

    When on, the SUT observes only itself, the goal marker and the entities in line of sight
    (:func:`mjtestbed.sensing.observed_manifest`: terrain masking between a sensor
    ``sensor_height_m`` above the ground under the SUT and a point ``target_height_m`` above the
    ground under each entity, within ``min(max_range_m, visibility_m)``, ``visibility_m`` from
    the manifest's environment, which WEATHER_DEGRADATION events lower). The published and
    recorded manifests stay complete.
    """

    model_config = _FROZEN

    partial_observability: bool = Field(
        False, description="Filter the SUT's observation to the entities its sensor sees."
    )
    sensor_height_m: float = Field(
        2.0, ge=0, description="Sensor height above the terrain under the SUT's vehicle, m."
    )
    target_height_m: float = Field(
        1.0, ge=0, description="Height above the terrain of the point seen on an entity, m."
    )
    max_range_m: float = Field(
        2000.0, gt=0, description="Sensor range, m (capped further by the visibility)."
    )


class ScriptedEvent(BaseModel):
    """One event of the scripted timeline (same shape as the ZeroMQ ``Event`` payload)."""

    model_config = _FROZEN

    tick: int = Field(ge=0, description="Tick at which the event is applied.")
    topic: EventTopic = Field(EventTopic.THREAT_VECTOR, description="Event topic.")
    event_type: str = Field(description="Upper-snake event type, e.g. THREAT_LEVEL_INCREASE.")
    payload: dict[str, Any] = Field(
        default_factory=dict, description="Event payload (threat_level, interdiction_rate, ...)."
    )

    @model_validator(mode="after")
    def _payload_is_an_event_payload(self) -> ScriptedEvent:
        from mjtestbed.icd import EventPayload, format_validation_error

        try:  # refused here, naming the field, rather than at its tick mid-episode
            EventPayload.model_validate(self.payload, strict=False)
        except ValidationError as exc:
            raise ValueError(f"payload: {format_validation_error(exc)}") from None
        return self


class EpisodeConfig(BaseModel):
    """Everything that fixes a supply-run episode apart from the seed."""

    model_config = _FROZEN

    scenario_id: str = Field("supply-run", min_length=1, description="Scenario identifier.")
    sut: Literal["greedy", "replanning", "risk_aware", "direct"] = Field(
        "greedy", description="Built-in SUT driving the lead vehicle."
    )
    backend: Literal["mujoco", "kinematic", "warp"] = Field(
        "mujoco", description="Physics backend (warp: MuJoCo Warp, the gpu extra)."
    )
    entities: int = Field(
        1,
        ge=1,
        le=1000,
        description="Convoy size: entity 0 is the SUT's vehicle (physical under mujoco), the "
        "others follow its trail (physical_followers of them in the backend, the rest "
        "kinematic).",
    )
    physical_followers: int = Field(
        0,
        ge=0,
        le=20,
        description="How many followers (the first behind the lead) the physics backend drives "
        "as vehicles of their own, steering to their trail slot; the rest are kinematic.",
    )
    greedy_request_pct: float = Field(
        10.0, ge=0, le=100, description="Greedy SUT asks for resupply below this fuel share, %."
    )
    risk_aware_request_pct: float = Field(
        30.0, ge=0, le=100, description="Risk-aware SUT asks for resupply below this share, %."
    )
    terrain: TerrainConfig = Field(
        default_factory=lambda: TerrainConfig(preset="rolling"), description="Map source."
    )
    mission: MissionConfig = Field(
        default_factory=MissionConfig, description="Start, goal, arrival and time limits."
    )
    vehicle: VehicleConfig = Field(
        default_factory=VehicleConfig, description="Platform speed and immobilisation limits."
    )
    logistics: LogisticsConfig = Field(
        default_factory=LogisticsConfig, description="Fuel burn, status and resupply parameters."
    )
    constraints: ConstraintConfig | None = Field(
        None, description="Threat level -> friction table; None uses the shipped table."
    )
    environment: EnvironmentConfig = Field(
        default_factory=EnvironmentConfig, description="Initial environment of the area."
    )
    sensing: SensingConfig = Field(
        default_factory=SensingConfig, description="Partial observability of the SUT."
    )
    events: tuple[ScriptedEvent, ...] = Field(
        (), description="Scripted event timeline, applied in (tick, order) order."
    )
    fleet: FleetConfig = Field(
        default_factory=FleetConfig,
        description="Independent vehicles (units) and the mission rule; none: one vehicle.",
    )
    resupply: ResupplyConfig = Field(
        default_factory=ResupplyConfig,
        description="The resupply model: the paper's trial, or tankers, depots and threats.",
    )
    weather: WeatherConfig | None = Field(
        None,
        description="Rain during the episode, moving the soil's moisture (needs terrain.soil); "
        "None: the moisture stays as it was at tick 0.",
    )

    @model_validator(mode="before")
    @classmethod
    def _fuel_in_litres(cls, data: Any) -> Any:
        return _derive_r_base(data)

    @model_validator(mode="after")
    def _followers_exist(self) -> EpisodeConfig:
        if self.physical_followers > self.entities - 1:
            raise ValueError(
                f"physical_followers={self.physical_followers} exceeds entities - 1 = "
                f"{self.entities - 1} (entities={self.entities} is the lead and its followers)"
            )
        if self.fleet.active and self.entities != 1:
            raise ValueError(
                f"entities={self.entities} with fleet.units: a fleet's vehicles are its units "
                "(a convoy is units with role='follower'); set entities = 1"
            )
        tankers = [u for u in self.fleet.units or () if u.role == "tanker"]
        if self.resupply.physical and not tankers:
            raise ValueError(
                "resupply.model='rendezvous' needs tankers: fleet units with role='tanker' "
                "and a home depot"
            )
        if tankers and not self.resupply.physical:
            raise ValueError(
                f"unit {tankers[0].id!r} is a tanker: set resupply.model = 'rendezvous'"
            )
        if self.weather is not None and (self.terrain.soil is None or not self.terrain.soil.active):
            raise ValueError(
                "weather moves the soil's moisture: give terrain.soil a climate other than "
                "'paper' (arid, temperate, wet), or drop the [weather] section"
            )
        depots = {d.id for d in self.resupply.depots}
        for u in tankers:
            if u.home not in depots:
                raise ValueError(
                    f"unit {u.id!r}: home={u.home!r} is not one of resupply.depots {sorted(depots)}"
                )
        return self

    @property
    def dt_s(self) -> float:
        """Control period (one tick), s."""
        return 1.0 / self.mission.control_rate_hz

    def config_hash(self) -> str:
        """First 16 hex digits of the SHA-256 of the canonical JSON of this config.

        ``sensing``, ``terrain.geo``, ``terrain.soil``, ``fleet``, ``resupply`` and ``weather``
        are left out while they have their defaults, so configs written before those sections
        existed keep their hash.
        """
        data = self.model_dump(mode="json")
        if self.sensing == SensingConfig():
            del data["sensing"]
        if self.terrain.geo == GeoConfig():
            del data["terrain"]["geo"]
        if self.terrain.soil is None:
            del data["terrain"]["soil"]
        elif self.terrain.soil.wetness is None:  # issue 29's field, hashed when set
            del data["terrain"]["soil"]["wetness"]
        if self.fleet == FleetConfig():
            del data["fleet"]
        if self.resupply == ResupplyConfig():
            del data["resupply"]
        if self.weather is None:
            del data["weather"]
        for key, default in _AO_DEFAULTS.items():  # AO fields (issue 19), hashed when set
            if data["terrain"].get(key) == default:
                del data["terrain"][key]
        for key in ("tank_l", "burn_l_per_km"):
            if data["logistics"].get(key) is None:
                del data["logistics"][key]
        canon = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canon.encode()).hexdigest()[:16]

    def override(self, updates: Mapping[str, Any]) -> EpisodeConfig:
        """A validated copy with dotted-key updates, e.g. ``{"logistics.interdiction_rate": 0.4}``.

        Raises:
            ConfigError: unknown key or invalid value.
        """
        data = self.model_dump(mode="json")
        for key, value in updates.items():
            node = data
            parts = key.split(".")
            for part in parts[:-1]:
                if not isinstance(node.get(part), dict):
                    node[part] = {} if node.get(part) is None else node[part]
                    if not isinstance(node[part], dict):
                        raise ConfigError(f"override {key!r}: {part!r} is not a table")
                node = node[part]
            node[parts[-1]] = value
        return parse_config(data, source="override")


def _format_errors(exc: ValidationError) -> str:
    parts = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        got = e.get("input")
        # a model-level rule names its fields itself; its input is the whole section
        if isinstance(got, Mapping):
            parts.append(f"{loc}: {msg}" if loc else msg)
        else:
            parts.append(f"{loc}: {msg} (got {got!r})")
    return "; ".join(parts)


def _non_finite(node: Any, path: str = "") -> list[tuple[str, float]]:
    """Dotted paths of the inf/nan floats anywhere in parsed TOML/JSON (nested sections too)."""
    if isinstance(node, float):
        return [] if math.isfinite(node) else [(path or "<root>", node)]
    if isinstance(node, Mapping):
        return [b for k, v in node.items() for b in _non_finite(v, f"{path}.{k}" if path else k)]
    if isinstance(node, (list, tuple)):
        return [b for i, v in enumerate(node) for b in _non_finite(v, f"{path}[{i}]")]
    return []


def parse_config(data: Mapping[str, Any], *, source: str = "config") -> EpisodeConfig:
    """Validate a mapping (parsed TOML or JSON) into an :class:`EpisodeConfig`.

    Raises:
        ConfigError: naming each bad field and its rule.
    """
    bad = _non_finite(data)
    if bad:
        raise ConfigError(
            f"{source}: "
            + "; ".join(
                f"{k}={v!r} is not a finite number (inf and nan are refused)" for k, v in bad
            )
        )
    try:
        return EpisodeConfig.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_format_errors(exc)}") from exc


def load_config(path: str | Path | None = None) -> EpisodeConfig:
    """Load an episode config from TOML; ``None`` loads the shipped default.

    Raises:
        ConfigError: missing file, bad TOML, or invalid field.
    """
    path = default_config_path() if path is None else Path(path)
    data = _read_with_base(path, ())
    terrain = data.get("terrain")
    if isinstance(terrain, dict) and isinstance(terrain.get("file"), str):
        # A relative heightmap path is relative to the TOML file, not to the working directory.
        f = Path(terrain["file"])
        if not f.is_absolute():
            terrain["file"] = str((path.parent / f).resolve())
    return parse_config(data, source=str(path))


def _read_with_base(path: Path, seen: tuple[Path, ...]) -> dict[str, Any]:
    """The TOML at ``path``; a top-level ``base = "other.toml"`` (relative to the file) names
    a config whose values this one overrides, table by table."""
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from exc
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: base={base!r} must be the path of a config TOML")
    base_path = (path.parent / base).resolve()
    if base_path in seen or base_path == path.resolve():
        raise ConfigError(f"{path}: base={base!r} makes a cycle of base configs")
    return deep_merge(_read_with_base(base_path, (*seen, path.resolve())), data)


def default_config_path() -> Path:
    """The shipped default supply-run config (``experiments/supply_run.toml``)."""
    return data_dir("experiments") / DEFAULT_CONFIG_NAME


def as_config(config: EpisodeConfig | Mapping[str, Any] | str | Path | None) -> EpisodeConfig:
    """Normalise a config argument: a model, a mapping, a TOML path, or None (the default)."""
    if isinstance(config, EpisodeConfig):
        return config
    if isinstance(config, Mapping):
        return parse_config(config)
    return load_config(config)
