"""Physics and vehicle configuration: pydantic models with units, loaded from TOML."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from mjtestbed.errors import ConfigError, format_validation_error

GRAVITY_MPS2 = 9.81
"""Gravity used by the scene (MuJoCo's default magnitude)."""

# Figures fixed by models/tracked_vehicle/vehicle.xml; the config scales around them.
_XML_MASS_KG = 11000.0
_XML_WHEEL_MASS_KG = 80.0
_XML_N_WHEELS = 14

_T = TypeVar("_T", bound=BaseModel)


class VehicleConfig(BaseModel):
    """The tracked vehicle's tunable parameters (defaults: M113-class carrier, θ_max = 30°).

    The traction limit follows the NO_GO slope: wheels and terrain both get the friction
    coefficient ``μ = tan(slope_max_deg + traction_margin_deg)``, so a platform with another
    limit is one value. The margin is measured (``models/tracked_vehicle/README.md``): a
    tracked vehicle climbs about 1° less than its friction angle, and on a side or diagonal
    slope it loses the line about 2° below it, so a friction angle 2° above θ_max is what
    makes every slope the classes call traversable drivable at every heading, while a slope
    2° above θ_max still cannot be climbed.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    slope_max_deg: float = Field(
        30.0,
        gt=0.0,
        lt=75.0,
        description=(
            "NO_GO slope θ_max the vehicle must traverse at every heading, degrees; sets "
            "μ = tan(θ_max + traction_margin_deg)."
        ),
    )
    traction_margin_deg: float = Field(
        2.0,
        ge=0.0,
        le=15.0,
        description=(
            "Friction angle above θ_max, degrees: 2° makes θ_max - 1° drivable at every heading "
            "and keeps θ_max + 2° unclimbable (measured); 0 is the old μ = tan θ_max, whose "
            "gradeability is 29.1° for θ_max = 30°."
        ),
    )
    mass_kg: float = Field(
        11000.0,
        gt=2000.0,
        le=100000.0,
        description="Total mass in kg (hull plus 14 x 80 kg wheels); suspension scales with it.",
    )
    max_track_speed_mps: float = Field(
        17.8,
        gt=0.0,
        le=40.0,
        description="Track speed limit in m/s (M113 road speed 64 km/h); the actuator ctrlrange.",
    )
    tractive_margin: float = Field(
        1.5,
        ge=1.0,
        le=5.0,
        description=(
            "Track force limit over the friction-limited traction μ·m·g, dimensionless; "
            "> 1 so that friction, not the engine, limits a climb."
        ),
    )
    saturation_speed_error_mps: float = Field(
        0.5,
        gt=0.0,
        description=(
            "Track speed error in m/s at which the velocity actuator reaches its force limit "
            "(kv = force limit / this)."
        ),
    )
    immobile_command_mps: float = Field(
        0.2,
        ge=0.0,
        description="A track command faster than this (m/s) counts as 'commanded to move'.",
    )
    immobile_speed_mps: float = Field(
        0.1,
        ge=0.0,
        description="Hull ground speed below this (m/s) counts as 'barely moving'.",
    )
    immobile_time_s: float = Field(
        5.0,
        gt=0.0,
        description="Seconds commanded-but-barely-moving before `immobilised` is raised.",
    )
    immobile_progress_m: float = Field(
        2.0,
        ge=0.0,
        description=(
            "Forward progress (m, hull displacement along its heading, signed by the command "
            "direction) below which a vehicle commanded to move for the whole "
            "`immobile_progress_window_s` is immobilised, even if it slides or slews; 0 disables."
        ),
    )
    immobile_progress_window_s: float = Field(
        45.0,
        gt=0.0,
        description=(
            "Window (s of sim time) over which forward progress is measured; long enough that "
            "a stall the vehicle recovers from on its own (up to ~40 s in Experiment B) passes."
        ),
    )
    immobile_progress_samples: int = Field(
        45,
        ge=2,
        le=1000,
        description=(
            "Positions sampled over the window (a ring buffer); one every "
            "window / samples seconds of sim time."
        ),
    )
    tip_over_deg: float = Field(
        60.0,
        gt=0.0,
        le=180.0,
        description="Hull tilt from vertical (degrees) beyond which the vehicle is tipped over.",
    )

    @property
    def friction_angle_deg(self) -> float:
        """Friction angle atan(μ) in degrees: θ_max plus the traction margin."""
        return self.slope_max_deg + self.traction_margin_deg

    @property
    def friction(self) -> float:
        """Sliding friction coefficient μ = tan(θ_max + margin) of wheels, hull and terrain."""
        return math.tan(math.radians(self.friction_angle_deg))

    @property
    def hull_mass_kg(self) -> float:
        """Sprung hull mass in kg (total minus the wheels)."""
        return self.mass_kg - _XML_N_WHEELS * _XML_WHEEL_MASS_KG

    @property
    def track_force_limit_n(self) -> float:
        """Tractive force limit of one track in N: margin × μ × m × g / 2."""
        return self.tractive_margin * self.friction * self.mass_kg * GRAVITY_MPS2 / 2.0

    @property
    def track_kv_ns_per_m(self) -> float:
        """Velocity-actuator gain in N per (m/s) of track speed error."""
        return self.track_force_limit_n / self.saturation_speed_error_mps

    @property
    def mass_scale(self) -> float:
        """Mass relative to the XML's 11 t (scales inertia and suspension)."""
        return self.mass_kg / _XML_MASS_KG


class PhysicsConfig(BaseModel):
    """Solver, timestep and terrain-to-physics settings of a scene."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    timestep_s: float = Field(
        0.005,
        gt=0.0,
        le=0.02,
        description="MuJoCo timestep in seconds (one physics sub-step; 20 per 10 Hz tick).",
    )
    integrator: Literal["implicitfast", "implicit", "Euler", "RK4"] = Field(
        "implicitfast",
        description="MuJoCo integrator; implicitfast treats the stiff track actuators implicitly.",
    )
    cone: Literal["elliptic", "pyramidal"] = Field(
        "elliptic", description="Friction cone; elliptic is the exact Coulomb cone μ."
    )
    jacobian: Literal["sparse", "dense", "auto"] = Field(
        "sparse",
        description=(
            "Constraint Jacobian layout; sparse exploits the 14 wheel branches of each vehicle "
            "(1.8x faster than MuJoCo's 'auto', which picks dense below 60 dofs)."
        ),
    )
    physics_cell_size_m: float | None = Field(
        None,
        gt=0.0,
        description=(
            "Resample the heightmap to this cell size (m) before building the hfield; None keeps "
            "the map's own cells. 0.2-0.4 m suits the 0.305 m road wheels."
        ),
    )
    nodata_wall_height_m: float = Field(
        4.0,
        gt=0.0,
        description=(
            "Nodata cells become a wall this many metres above their nearest valid elevation "
            "(impassable: higher than the hull's 1.85 m roof), never a hole."
        ),
    )
    boundary_walls: bool = Field(
        True,
        description=(
            "Put 1 m thick walls just outside the map edges (nodata_wall_height_m above the "
            "highest point) so a vehicle cannot drive off the world and fall; geoms "
            "boundary_west/east/south/north."
        ),
    )
    hfield_base_m: float = Field(
        1.0,
        gt=0.0,
        description="Depth in metres of the hfield's solid base below its lowest point.",
    )
    settle_time_s: float = Field(
        1.0, ge=0.0, description="Seconds simulated with tracks braked after a spawn."
    )
    spawn_clearance_m: float = Field(
        0.03, ge=0.0, description="Gap in metres left under the wheels when a vehicle is placed."
    )


def load_config(cls: type[_T], path: str | Path, table: str | None = None) -> _T:
    """Load a config model from a TOML file (optionally one table of it).

    Raises:
        ConfigError: if the file is unreadable or a value breaks a rule.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc
    if table is not None:
        data = data.get(table, {})
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        where = f"{path} [{table}]" if table is not None else str(path)
        raise ConfigError(f"{where}: {format_validation_error(exc)}") from exc
