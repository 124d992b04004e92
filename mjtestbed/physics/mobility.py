"""The vehicle's mobility table: what the MuJoCo vehicle does on a plane, by grade and command.

A *mobility table* is measured by :func:`mjtestbed.physics.characterize.mobility_grid` (the
command ``mjtestbed vehicle characterize --out DIR``) on tilted planes, and read by the kinematic
twin (:class:`mjtestbed.kernel.backends.KinematicBackend` with ``kinematic_model = "table"``).
Its axes are

* ``grade_deg``: the grade along the vehicle's heading, degrees, positive uphill;
* ``side_slope_deg``: the slope across the heading, degrees, ≥ 0 (its sign does not matter);
* ``command_mps``: the commanded forward speed, m/s;

and every field is an array of shape ``(grade, side_slope, command)``:

* ``speed_ratio``: steady ground speed along the commanded line over the command (horizontal
  metres per second over commanded m/s); negative when the vehicle slides back;
* ``stopped``: the drive failed (too little progress, drift off the line, immobilised, rolled);
* ``drift_mps``: steady down-slope drift across the line, m/s;
* ``slip``: mean track slip magnitude, 0..1;
* ``speed_reading_ratio``: the hull speed MuJoCo reports (3-D, what the logistics formula
  burns on) over the horizontal ground speed; 1 where stopped;
* ``fuel_per_m_pct``: fuel burnt per horizontal metre by the logistics formula (eq. 5, the
  table's ``r_base`` and profile) from the simulated motion, %/m; NaN where stopped;
* ``rise_time_s``: time from rest to 90 % of the steady speed, s.

The file is TOML (``models/tracked_vehicle/mobility.toml`` for the shipped vehicle, described
field by field in ``models/tracked_vehicle/mobility.md``). :func:`load_table` refuses a table
that breaks a rule (missing grades, non-monotone where physics requires it, wrong units) with
a :class:`~mjtestbed.errors.ConfigError` naming the field.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from mjtestbed.errors import ConfigError
from mjtestbed.paths import data_dir
from mjtestbed.runtime.tomlio import toml_value

FORMAT = "mjtestbed.mobility"
"""The ``format`` string of a mobility table file."""
FORMAT_VERSION = 1
"""The table format this code reads and writes."""

UNITS: dict[str, str] = {
    "grade_deg": "deg",
    "side_slope_deg": "deg",
    "command_mps": "m/s",
    "speed_ratio": "1",
    "stopped": "bool",
    "drift_mps": "m/s",
    "slip": "1",
    "speed_reading_ratio": "1",
    "fuel_per_m_pct": "%/m",
    "rise_time_s": "s",
    "turn_speed_mps": "m/s",
    "yaw_command_rps": "rad/s",
    "yaw_rate_ratio": "1",
    "yaw_rise_time_s": "s",
}
"""Unit of every axis and field (the ``[units]`` table must say exactly these)."""

AXES = ("grade_deg", "side_slope_deg", "command_mps")
FIELDS = (
    "speed_ratio",
    "stopped",
    "drift_mps",
    "slip",
    "speed_reading_ratio",
    "fuel_per_m_pct",
    "rise_time_s",
)

TURN_AXES = ("turn_speed_mps", "yaw_command_rps")
TURN_FIELDS = ("yaw_rate_ratio", "yaw_rise_time_s")

CALIBRATION_KEYS = ("side_slope_scale", "yaw_rate_scale", "speed_reading_scale")
"""Corrections the twin applies on top of the plane measurements: the side slope it reads the
table at (a transient side slope on hills drifts less than the steady one on a plane), its
achieved yaw rate (skid steering on slopes turns less than on the flat turning table), and the
speed MuJoCo reports (the hull bounces more on rolling ground than on a plane)."""

MIN_DOWNHILL_DEG = 20.0
"""The grade axis must reach at least this far downhill, degrees."""
MONOTONE_TOL = 1e-9
"""Slack of the monotonicity rules (the generator enforces them exactly)."""


class MobilityTable(BaseModel):
    """A validated mobility table (see the module docstring for the axes and fields).

    Arrays are nested lists ``[grade][side_slope][command]`` in the file; :meth:`array` gives
    them as float64 numpy arrays.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    format: str = Field(FORMAT, description=f"Always {FORMAT!r}.")
    format_version: int = Field(FORMAT_VERSION, description="Table format version.")
    vehicle: str = Field("tracked_vehicle", description="Model folder the table belongs to.")
    generated_by: str = Field("", description="The command that measured it.")
    notes: str = Field("", description="Free text.")
    conditions: dict[str, Any] = Field(
        default_factory=dict,
        description="How it was measured: drive time, tick, plane, r_base and profile, the "
        "VehicleConfig (vehicle_config).",
    )
    calibration: dict[str, Any] = Field(
        default_factory=dict,
        description="Twin corrections fitted on episodes (CALIBRATION_KEYS, each in (0, 2]; "
        "default 1) and the seeds they were fitted on (seeds: text).",
    )
    units: dict[str, str] = Field(description="Unit of every axis and field (UNITS).")
    grade_deg: tuple[float, ...] = Field(description="Grade along the heading, deg, up > 0.")
    side_slope_deg: tuple[float, ...] = Field(description="Slope across the heading, deg, ≥ 0.")
    command_mps: tuple[float, ...] = Field(description="Commanded forward speed, m/s, > 0.")
    speed_ratio: list[list[list[float]]]
    stopped: list[list[list[bool]]]
    drift_mps: list[list[list[float]]]
    slip: list[list[list[float]]]
    speed_reading_ratio: list[list[list[float]]]
    fuel_per_m_pct: list[list[list[float]]]
    rise_time_s: list[list[list[float]]]
    turn_speed_mps: tuple[float, ...] = Field(
        description="Forward speed of the turning table, m/s, ≥ 0 (flat ground)."
    )
    yaw_command_rps: tuple[float, ...] = Field(description="Commanded yaw rate, rad/s, > 0.")
    yaw_rate_ratio: list[list[float]] = Field(
        description="Steady yaw rate achieved / commanded, [turn_speed][yaw_command]."
    )
    yaw_rise_time_s: list[list[float]] = Field(
        description="Time to 90 % of the steady yaw rate, s, [turn_speed][yaw_command]."
    )

    @field_validator("format")
    @classmethod
    def _format(cls, v: str) -> str:
        if v != FORMAT:
            raise ValueError(f"must be {FORMAT!r}")
        return v

    @field_validator("format_version")
    @classmethod
    def _version(cls, v: int) -> int:
        if v != FORMAT_VERSION:
            raise ValueError(f"is {v}; this mjtestbed reads version {FORMAT_VERSION}")
        return v

    @field_validator("units")
    @classmethod
    def _units(cls, v: dict[str, str]) -> dict[str, str]:
        for name, unit in UNITS.items():
            if name not in v:
                raise ValueError(f"{name} is missing (expected {unit!r})")
            if v[name] != unit:
                raise ValueError(f"{name}={v[name]!r} must be {unit!r}")
        return v

    @field_validator("calibration")
    @classmethod
    def _calibration(cls, v: dict[str, Any]) -> dict[str, Any]:
        for key, value in v.items():
            if key == "seeds":
                if not isinstance(value, str):
                    raise ValueError(f"seeds={value!r} must be text")
                continue
            if key not in CALIBRATION_KEYS:
                raise ValueError(f"{key} is unknown; known: seeds, {', '.join(CALIBRATION_KEYS)}")
            if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= 2):
                raise ValueError(f"{key}={value!r} must be a number in (0, 2]")
        return v

    def scale(self, key: str) -> float:
        """A calibration factor (1.0 when the table has none)."""
        return float(self.calibration.get(key, 1.0))

    @field_validator(*AXES, *TURN_AXES)
    @classmethod
    def _axis(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) < 1:
            raise ValueError("is empty")
        if not all(math.isfinite(x) for x in v):
            raise ValueError("holds a value that is not finite")
        if any(b <= a for a, b in itertools.pairwise(v)):
            raise ValueError(f"must be strictly increasing, got {list(v)}")
        return v

    @model_validator(mode="after")
    def _rules(self) -> MobilityTable:
        g, s, c = self.grade_deg, self.side_slope_deg, self.command_mps
        if 0.0 not in g:
            raise ValueError(f"grade_deg: must include 0 (flat), got {list(g)}")
        if g[0] > -MIN_DOWNHILL_DEG:
            raise ValueError(
                f"grade_deg: must reach {-MIN_DOWNHILL_DEG:g}° downhill, lowest is {g[0]:g}°"
            )
        if max(abs(x) for x in g) > 89.0:
            raise ValueError(f"grade_deg: {list(g)} holds a grade beyond ±89°")
        if s[0] != 0.0 or s[-1] > 89.0:
            raise ValueError(f"side_slope_deg: must start at 0 and stay below 89°, got {list(s)}")
        if c[0] <= 0.0:
            raise ValueError(f"command_mps: must be > 0 m/s, got {list(c)}")
        shape = (len(g), len(s), len(c))
        arrays = {}
        for name in FIELDS:
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape:
                raise ValueError(
                    f"{name}: shape {a.shape} does not match the axes (grade, side_slope, "
                    f"command) = {shape}"
                )
            arrays[name] = a
        stopped = arrays["stopped"].astype(bool)
        moving = ~stopped
        bounds = {
            "speed_ratio": (-20.0, 20.0),
            "drift_mps": (0.0, 50.0),
            "slip": (0.0, 1.0),
            "speed_reading_ratio": (0.5, 3.0),
            "rise_time_s": (0.0, 600.0),
        }
        for name, (lo, hi) in bounds.items():
            a = arrays[name]
            bad = ~np.isfinite(a) | (a < lo) | (a > hi)
            if bad.any():
                i = tuple(int(k) for k in np.argwhere(bad)[0])
                raise ValueError(f"{name}{list(i)}={a[i]!r} is outside [{lo:g}, {hi:g}]")
        fuel = arrays["fuel_per_m_pct"]
        bad = moving & (~np.isfinite(fuel) | (fuel < 0.0))
        if bad.any():
            i = tuple(int(k) for k in np.argwhere(bad)[0])
            raise ValueError(
                f"fuel_per_m_pct{list(i)}={fuel[i]!r} must be a finite burn ≥ 0 where the "
                "vehicle moves"
            )
        up = np.asarray(g) >= 0.0
        ratio_up = arrays["speed_ratio"][up]
        stop_up = stopped[up]
        # Physics: on a steeper uphill grade the vehicle is never faster, and once it stalls it
        # stays stalled (at every side slope and command).
        drop = np.diff(ratio_up, axis=0) > MONOTONE_TOL
        if drop.any():
            k, j, m = (int(v) for v in np.argwhere(drop)[0])
            g0 = [x for x in g if x >= 0.0]
            raise ValueError(
                f"speed_ratio: rises uphill from grade {g0[k]:g}° to {g0[k + 1]:g}° at side "
                f"slope {s[j]:g}°, command {c[m]:g} m/s; it must not increase with uphill grade"
            )
        unstall = stop_up[:-1] & ~stop_up[1:]
        if unstall.any():
            k, j, m = (int(v) for v in np.argwhere(unstall)[0])
            g0 = [x for x in g if x >= 0.0]
            raise ValueError(
                f"stopped: stalled at grade {g0[k]:g}° but not at the steeper {g0[k + 1]:g}° "
                f"(side slope {s[j]:g}°, command {c[m]:g} m/s); a stall must persist uphill"
            )
        tv, tw = self.turn_speed_mps, self.yaw_command_rps
        if tv[0] < 0.0:
            raise ValueError(f"turn_speed_mps: must be >= 0 m/s, got {list(tv)}")
        if tw[0] <= 0.0:
            raise ValueError(f"yaw_command_rps: must be > 0 rad/s, got {list(tw)}")
        for name, (lo, hi) in (("yaw_rate_ratio", (0.0, 1.5)), ("yaw_rise_time_s", (0.0, 600.0))):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != (len(tv), len(tw)):
                raise ValueError(
                    f"{name}: shape {a.shape} does not match the axes (turn_speed, "
                    f"yaw_command) = {(len(tv), len(tw))}"
                )
            bad = ~np.isfinite(a) | (a < lo) | (a > hi)
            if bad.any():
                i = tuple(int(k) for k in np.argwhere(bad)[0])
                raise ValueError(f"{name}{list(i)}={a[i]!r} is outside [{lo:g}, {hi:g}]")
        if not stopped[-1, 0, :].all():
            raise ValueError(
                f"grade_deg: the steepest grade {g[-1]:g}° is driven on the fall line: the "
                "table must reach past the gradeability (a stopped row at side slope 0)"
            )
        return self

    # ------------------------------------------------------------------------------ access
    def array(self, name: str) -> np.ndarray:
        """A field as a float64 array ``(grade, side_slope, command)``."""
        if name not in FIELDS:
            raise ConfigError(f"mobility table has no field {name!r}; fields: {', '.join(FIELDS)}")
        return np.asarray(getattr(self, name), dtype=np.float64)

    def gradeability_deg(self, command_index: int | None = None) -> float:
        """The lowest uphill grade stopped on the fall line (side slope 0), degrees.

        Args:
            command_index: one command of the axis; None takes the lowest over all commands.
        """
        stopped = self.array("stopped")[:, 0, :].astype(bool)
        cols = range(len(self.command_mps)) if command_index is None else [command_index]
        best = math.inf
        for m in cols:
            for i, gd in enumerate(self.grade_deg):
                if gd > 0.0 and stopped[i, m]:
                    best = min(best, gd)
                    break
        return best

    def to_toml(self) -> str:
        """The table as TOML text (the format :func:`load_table` reads)."""
        return _to_toml(self)

    def write(self, path: str | Path) -> Path:
        """Write the table as TOML; returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_toml(), encoding="utf-8")
        return path


def _fmt(v: Any) -> str:
    return toml_value(v, float_digits=6)  # a table meant for reading: 6 decimals


def _table_lines(prefix: str, data: Mapping[str, Any]) -> list[str]:
    lines = [f"[{prefix}]"]
    subs = []
    for k, v in data.items():
        if isinstance(v, Mapping):
            subs.append((k, v))
        elif v is not None:
            lines.append(f"{k} = {_fmt(v)}")
    for k, v in subs:
        lines.append("")
        lines.extend(_table_lines(f"{prefix}.{k}", v))
    return lines


def _to_toml(t: MobilityTable) -> str:
    out = [
        "# Mobility table of the tracked vehicle, measured in MuJoCo on tilted planes.",
        "# Fields and units: models/tracked_vehicle/mobility.md. Regenerate with",
        "#   mjtestbed vehicle characterize --out DIR",
        f"format = {_fmt(t.format)}",
        f"format_version = {t.format_version}",
        f"vehicle = {_fmt(t.vehicle)}",
        f"generated_by = {_fmt(t.generated_by)}",
        f"notes = {_fmt(t.notes)}",
        "",
        f"grade_deg = {_fmt(list(t.grade_deg))}",
        f"side_slope_deg = {_fmt(list(t.side_slope_deg))}",
        f"command_mps = {_fmt(list(t.command_mps))}",
        "",
    ]
    out.append("# Fields: [grade][side_slope][command]")
    for name in FIELDS:
        grid = getattr(t, name)
        out.append(f"{name} = [")
        for plane in grid:
            out.append("  " + _fmt(plane) + ",")
        out.append("]")
    out.append("")
    out.append("# Turning on flat ground: [turn_speed][yaw_command]")
    out.append(f"turn_speed_mps = {_fmt(list(t.turn_speed_mps))}")
    out.append(f"yaw_command_rps = {_fmt(list(t.yaw_command_rps))}")
    for name in TURN_FIELDS:
        out.append(f"{name} = [")
        for row in getattr(t, name):
            out.append("  " + _fmt(row) + ",")
        out.append("]")
    out.append("")
    if t.calibration:
        out.extend(_table_lines("calibration", t.calibration))
        out.append("")
    out.extend(_table_lines("units", t.units))
    out.append("")
    out.extend(_table_lines("conditions", t.conditions))
    return "\n".join(out) + "\n"


def _format_error(exc: ValidationError, source: str) -> str:
    parts = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}" if loc else msg)
    return f"mobility table {source}: " + "; ".join(parts)


def parse_table(data: Mapping[str, Any], *, source: str = "data") -> MobilityTable:
    """Validate a mapping (parsed TOML) into a :class:`MobilityTable`.

    Raises:
        ConfigError: naming the field and the rule it breaks.
    """
    try:
        return MobilityTable.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(_format_error(exc, source)) from None


def load_table(path: str | Path | None = None) -> MobilityTable:
    """Load and validate a mobility table; None loads the shipped vehicle's.

    Raises:
        ConfigError: missing file, bad TOML, or a rule broken (the field is named).
    """
    path = default_table_path() if path is None else Path(path)
    if not path.is_file():
        raise ConfigError(f"mobility table {path} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"mobility table {path} is not valid TOML: {exc}") from None
    return parse_table(data, source=str(path))


def default_table_path() -> Path:
    """The shipped vehicle's table, ``models/tracked_vehicle/mobility.toml``."""
    return data_dir("models") / "tracked_vehicle" / "mobility.toml"


_CACHE: dict[str, MobilityTable] = {}


def cached_table(path: str | Path | None = None) -> MobilityTable:
    """:func:`load_table`, cached per resolved path (the table is immutable)."""
    key = str(Path(path).resolve()) if path is not None else "<shipped>"
    if key not in _CACHE:
        _CACHE[key] = load_table(path)
    return _CACHE[key]


@njit(cache=True)
def interval(axis: np.ndarray, x: float) -> tuple[int, int, float]:
    """``(i, j, t)``: ``x`` lies between ``axis[i]`` and ``axis[j]`` at share ``t`` (clamped to
    the axis' ends, where ``i == j`` and ``t == 0``): a linear interpolation's corners.

    Compiled (numba, no fast-math), so the kinematic backend's kernel and the Python look-ups
    share it; ``axis`` is a strictly increasing ``(n,)`` float64 array.

    Raises:
        ValueError: ``x`` is NaN.
    """
    n = len(axis)
    if x <= axis[0] or n == 1:
        return 0, 0, 0.0
    if x >= axis[n - 1]:
        return n - 1, n - 1, 0.0
    if x != x:
        raise ValueError("interval: x is NaN")
    lo, hi = 0, n  # bisect.bisect_right: the first index whose value is above x
    while lo < hi:
        mid = (lo + hi) // 2
        if x < axis[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    return i, lo, (x - axis[i]) / (axis[lo] - axis[i])


@njit(cache=True)
def bilinear(a: np.ndarray, i0: int, i1: int, ti: float, j0: int, j1: int, tj: float) -> float:
    """Linear interpolation of the ``(n, m)`` array ``a`` between rows ``i0``, ``i1`` at share
    ``ti`` and columns ``j0``, ``j1`` at ``tj`` (the columns first)."""
    lo = a[i0, j0] * (1.0 - tj) + a[i0, j1] * tj
    hi = a[i1, j0] * (1.0 - tj) + a[i1, j1] * tj
    return lo * (1.0 - ti) + hi * ti


@njit(cache=True)
def trilinear(
    a: np.ndarray,
    i0: int,
    i1: int,
    ti: float,
    j0: int,
    j1: int,
    tj: float,
    k0: int,
    k1: int,
    tk: float,
) -> float:
    """Linear interpolation of the ``(n, m, p)`` array ``a`` at the corners of its three axes
    (the last axis first, then the middle one, then the first)."""
    lo = bilinear(a[i0], j0, j1, tj, k0, k1, tk)
    hi = bilinear(a[i1], j0, j1, tj, k0, k1, tk)
    return lo * (1.0 - ti) + hi * ti


@njit(cache=True)
def turn_rate(
    speeds: np.ndarray,
    commands: np.ndarray,
    ratio: np.ndarray,
    rise: np.ndarray,
    speed_mps: float,
    yaw_command_rps: float,
) -> tuple[float, float]:
    """``(achieved yaw rate, rise time)`` of a commanded twist on the turning table (axes
    ``speeds``, ``commands``; fields ``ratio``, ``rise``): :meth:`MobilityLookup.yaw`."""
    v0, v1, tv = interval(speeds, abs(speed_mps))
    w0, w1, tw = interval(commands, abs(yaw_command_rps))
    return (
        yaw_command_rps * bilinear(ratio, v0, v1, tv, w0, w1, tw),
        bilinear(rise, v0, v1, tv, w0, w1, tw),
    )


@njit(cache=True)
def corners(
    grades: np.ndarray,
    sides: np.ndarray,
    commands: np.ndarray,
    grade_deg: float,
    side_deg: float,
    command_mps: float,
) -> tuple:
    """Interpolation corners of a query on the axes of a table: :meth:`MobilityLookup.weights`."""
    return (
        interval(grades, grade_deg),
        interval(sides, abs(side_deg)),
        interval(commands, abs(command_mps)),
    )


@njit(cache=True)
def at_corners(a: np.ndarray, w: tuple) -> float:
    """Trilinear interpolation of ``a`` at the corners ``w`` of :func:`corners`."""
    (g0, g1, tg), (s0, s1, ts), (c0, c1, tc) = w
    return trilinear(a, g0, g1, tg, s0, s1, ts, c0, c1, tc)


class MobilityLookup:
    """Fast scalar look-ups of a table: linear interpolation in grade, side slope and command.

    Values outside an axis are clamped to its ends (the grade axis reaches past the
    gradeability, so a steeper grade reads the stalled row). The arithmetic is the compiled
    :func:`interval`, :func:`turn_rate`, :func:`corners` and :func:`at_corners`, the ones the
    kinematic backend's kernel reads the table with.

    Args:
        table: the mobility table.
    """

    def __init__(self, table: MobilityTable) -> None:
        self.table = table
        self.g = np.asarray(table.grade_deg, np.float64)
        self.s = np.asarray(table.side_slope_deg, np.float64)
        self.c = np.asarray(table.command_mps, np.float64)
        stopped = table.array("stopped").astype(bool)
        # The measured ratio already is the stall: it creeps near the gradeability and turns
        # negative (slides back) above it; a side-slope "stop" (drift off the line) still moves.
        self._ratio = table.array("speed_ratio")
        self._drift = table.array("drift_mps")
        self._reading = table.array("speed_reading_ratio")
        self._rise = table.array("rise_time_s")
        self._slip = table.array("slip")
        self._stopped = stopped.astype(np.float64)
        self.tv = np.asarray(table.turn_speed_mps, np.float64)
        self.tw = np.asarray(table.yaw_command_rps, np.float64)
        self._yaw = np.asarray(table.yaw_rate_ratio, dtype=np.float64)
        self._yaw_rise = np.asarray(table.yaw_rise_time_s, dtype=np.float64)

    def yaw(self, speed_mps: float, yaw_command_rps: float) -> tuple[float, float]:
        """``(achieved yaw rate, rise time)`` for a commanded twist (bilinear, clamped; below
        the lowest yaw command the ratio of the lowest is used)."""
        return turn_rate(self.tv, self.tw, self._yaw, self._yaw_rise, speed_mps, yaw_command_rps)

    def weights(self, grade_deg: float, side_deg: float, command_mps: float) -> tuple:
        """Interpolation corners of a query (pass to :meth:`interp`)."""
        return corners(self.g, self.s, self.c, grade_deg, side_deg, command_mps)

    @staticmethod
    def interp(a: np.ndarray, w: tuple) -> float:
        """Trilinear interpolation of ``a`` at the corners ``w`` of :meth:`weights`."""
        return at_corners(a, w)

    def query(self, grade_deg: float, side_deg: float, command_mps: float) -> dict[str, float]:
        """All look-ups at one point: ``speed_ratio``, ``drift_mps``, ``speed_reading_ratio``,
        ``rise_time_s``, ``slip``, ``stopped`` (the interpolated stall share 0..1)."""
        w = self.weights(grade_deg, side_deg, command_mps)
        return {
            "speed_ratio": self.interp(self._ratio, w),
            "drift_mps": self.interp(self._drift, w),
            "speed_reading_ratio": self.interp(self._reading, w),
            "rise_time_s": self.interp(self._rise, w),
            "slip": self.interp(self._slip, w),
            "stopped": self.interp(self._stopped, w),
        }
