"""The twin's calibration on soft soil: how MuJoCo's vehicle drives and turns there, as factors.

The kinematic twin drives a soft cell at the **equivalent grade** of the soil
(:class:`~mjtestbed.terrain.soil.traction.SoilTraction`) on the firm-ground mobility table
(:mod:`mjtestbed.physics.mobility`), and turns as on firm ground. MuJoCo's vehicle on the same
soil (its tracks' force capped, its wheels' friction the soil's, its hull resisted:
:meth:`~mjtestbed.physics.vehicle.TrackedVehicle.set_soil`) is measured on level ground at
a grid of the soil's **excess share** ``s = (RCI - VCI1) / x_firm`` (0: the soil just carries
the vehicle; 1: firm, where nothing changes), and the table holds two factors:

* ``speed_factor[s][command]``: MuJoCo's steady speed on the soil over its speed on firm
  ground, divided by the same ratio of the uncalibrated twin (what the equivalent grade gets
  wrong on the level);
* ``yaw_factor[s][turn_speed][yaw_command]``: MuJoCo's steady yaw rate on the soil over its
  yaw rate on firm ground (the firm mobility table's turning is firm ground's).

The twin multiplies its target speed and its yaw-rate target on a soft cell by the factors read
bilinearly (trilinearly for the yaw) at the cell's share and the command, clamped to the axes;
at ``s = 1`` both are 1 by definition. Only the soil depends on them: without a soil layer the
twin is the paper's. Measured and written by ``python -m mjtestbed.experiments.soil_twin``.
"""

from __future__ import annotations

import itertools
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from mjtestbed.errors import ConfigError, format_validation_error
from mjtestbed.paths import data_dir
from mjtestbed.physics.mobility import bilinear, interval, trilinear
from mjtestbed.runtime.tomlio import toml_value

FORMAT = "mjtestbed.soil_mobility"


class SoilMobilityTable(BaseModel):
    """The soil calibration of one vehicle (fields as in the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: str = Field(FORMAT, pattern=f"^{FORMAT}$")
    format_version: int = Field(1, ge=1, le=1)
    vehicle: str = "tracked_vehicle"
    generated_by: str = ""
    excess_share: tuple[float, ...] = Field(min_length=2)
    command_mps: tuple[float, ...] = Field(min_length=1)
    turn_speed_mps: tuple[float, ...] = Field(min_length=1)
    yaw_command_rps: tuple[float, ...] = Field(min_length=1)
    speed_factor: tuple[tuple[float, ...], ...]
    yaw_factor: tuple[tuple[tuple[float, ...], ...], ...]

    @model_validator(mode="after")
    def _check(self) -> SoilMobilityTable:
        for name in ("excess_share", "command_mps", "turn_speed_mps", "yaw_command_rps"):
            axis = getattr(self, name)
            if any(b <= a for a, b in itertools.pairwise(axis)) or axis[0] < 0.0:
                raise ValueError(f"{name} must rise strictly from a value >= 0")
        if self.excess_share[-1] != 1.0:
            raise ValueError("excess_share must end at 1.0 (firm soil, where both factors are 1)")
        shape = (len(self.excess_share), len(self.command_mps))
        if len(self.speed_factor) != shape[0] or {len(r) for r in self.speed_factor} != {shape[1]}:
            raise ValueError(f"speed_factor must be [excess_share][command_mps], {shape}")
        rows = {len(r) for r in self.yaw_factor} | {0}
        cells = {len(c) for r in self.yaw_factor for c in r}
        if len(self.yaw_factor) != shape[0] or rows - {0} != {len(self.turn_speed_mps)}:
            raise ValueError("yaw_factor must be [excess_share][turn_speed_mps][yaw_command_rps]")
        if cells != {len(self.yaw_command_rps)}:
            raise ValueError("yaw_factor must be [excess_share][turn_speed_mps][yaw_command_rps]")
        values = [v for r in self.speed_factor for v in r]
        values += [v for r in self.yaw_factor for c in r for v in c]
        if not all(0.0 <= v <= 10.0 for v in values):
            raise ValueError("every factor must lie in [0, 10]")
        if set(self.speed_factor[-1]) != {1.0} or {v for c in self.yaw_factor[-1] for v in c} != {
            1.0
        }:
            raise ValueError("the factors at excess_share 1.0 (firm) must all be 1.0")
        return self

    def to_toml(self) -> str:
        """The table as the TOML file :func:`load_soil_mobility` reads."""
        head = [
            "# The kinematic twin's calibration on soft soil, measured in MuJoCo on level ground.",
            "# Fields: mjtestbed/physics/soil_mobility.py. Regenerate with",
            "#   python -m mjtestbed.experiments.soil_twin --out FILE",
        ]
        body = [f"{k} = {toml_value(v, float_digits=5)}" for k, v in self.model_dump().items()]
        return "\n".join(head + body) + "\n"


def default_soil_mobility_path() -> Path:
    """The shipped vehicle's table, ``models/tracked_vehicle/soil_mobility.toml``."""
    return data_dir("models") / "tracked_vehicle" / "soil_mobility.toml"


def load_soil_mobility(path: str | Path | None = None) -> SoilMobilityTable:
    """Load and validate a soil calibration table; None loads the shipped vehicle's.

    Raises:
        ConfigError: a missing file, bad TOML, or a rule broken (the field is named).
    """
    path = default_soil_mobility_path() if path is None else Path(path)
    if not path.is_file():
        raise ConfigError(f"soil mobility table {path} does not exist")
    try:
        data: dict[str, Any] = tomllib.loads(path.read_text(encoding="utf-8"))
        return SoilMobilityTable.model_validate(data)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"soil mobility table {path} is not valid TOML: {exc}") from None
    except ValidationError as exc:
        raise ConfigError(f"soil mobility table {path}: {format_validation_error(exc)}") from None


@njit(cache=True)
def speed_factor_at(
    shares: np.ndarray, commands: np.ndarray, factor: np.ndarray, share: float, command_mps: float
) -> float:
    """The target-speed factor of ``factor[share][command]`` (axes ``shares``, ``commands``)
    at ``share`` and ``|command_mps|``: :meth:`SoilMobility.speed_factor`."""
    s0, s1, ts = interval(shares, share)
    c0, c1, tc = interval(commands, abs(command_mps))
    return bilinear(factor, s0, s1, ts, c0, c1, tc)


@njit(cache=True)
def yaw_factor_at(
    shares: np.ndarray,
    speeds: np.ndarray,
    commands: np.ndarray,
    factor: np.ndarray,
    share: float,
    speed_mps: float,
    yaw_command_rps: float,
) -> float:
    """The yaw-rate factor of ``factor[share][turn_speed][yaw_command]`` at ``share``,
    ``|speed_mps|`` and ``|yaw_command_rps|``: :meth:`SoilMobility.yaw_factor`."""
    s0, s1, ts = interval(shares, share)
    v0, v1, tv = interval(speeds, abs(speed_mps))
    w0, w1, tw = interval(commands, abs(yaw_command_rps))
    return trilinear(factor, s0, s1, ts, v0, v1, tv, w0, w1, tw)


class SoilMobility:
    """Scalar look-ups of a :class:`SoilMobilityTable` (clamped linear interpolation).

    The axes and factors are also float64 arrays (what the kinematic backend's kernel reads):
    ``shares``, ``commands``, ``turn_speeds``, ``yaw_commands`` (``(n,)``), ``speed``
    (``(share, command)``) and ``yaw`` (``(share, turn_speed, yaw_command)``).
    """

    def __init__(self, table: SoilMobilityTable) -> None:
        self.table = table
        self.shares = np.asarray(table.excess_share, np.float64)
        self.commands = np.asarray(table.command_mps, np.float64)
        self.turn_speeds = np.asarray(table.turn_speed_mps, np.float64)
        self.yaw_commands = np.asarray(table.yaw_command_rps, np.float64)
        self.speed = np.asarray(table.speed_factor, np.float64)
        self.yaw = np.asarray(table.yaw_factor, np.float64)

    def speed_factor(self, share: float, command_mps: float) -> float:
        """The target-speed factor at excess share ``share`` and command ``|command_mps|``."""
        return speed_factor_at(self.shares, self.commands, self.speed, share, command_mps)

    def yaw_factor(self, share: float, speed_mps: float, yaw_command_rps: float) -> float:
        """The yaw-rate factor at ``share``, ``|speed_mps|`` and ``|yaw_command_rps|``."""
        return yaw_factor_at(
            self.shares,
            self.turn_speeds,
            self.yaw_commands,
            self.yaw,
            share,
            speed_mps,
            yaw_command_rps,
        )


_CACHE: dict[str, SoilMobility] = {}


def cached_soil_mobility(path: str | Path | None = None) -> SoilMobility:
    """:class:`SoilMobility` of :func:`load_soil_mobility`, cached per resolved path."""
    key = str(Path(path).resolve()) if path is not None else "<shipped>"
    if key not in _CACHE:
        _CACHE[key] = SoilMobility(load_soil_mobility(path))
    return _CACHE[key]


__all__ = [
    "SoilMobility",
    "SoilMobilityTable",
    "cached_soil_mobility",
    "default_soil_mobility_path",
    "load_soil_mobility",
]
