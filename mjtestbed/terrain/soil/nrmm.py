"""NRMM relations of a tracked vehicle: mobility index, VCI1/VCI50, traction, motion resistance.

Sources (see ``docs/soil.md``): the tracked mobility index and the vehicle cone indices are
Rula & Nuttall (1971), WES TR M-71-4; the drawbar-pull and motion-resistance curves against the
excess ``x = RCI - VCI1`` are the NATO Reference Mobility Model, Edition I Users Guide (Haley et
al. 1979, TARADCOM TR 12503), for fine-grained soils. Everything is in NRMM's inch-pound units
inside (``psi`` cone index); the inputs are SI.

On a slope θ the vehicle's weight splits into ``W cos θ`` on the ground and ``W sin θ`` down
the slope, so the net pull left is ``(D/W)(x) cos θ - sin θ`` and the gradeability on a soil
is ``atan((D/W)(x))``, capped by the firm-ground limit (θ_max).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from mjtestbed.errors import ConfigError, format_validation_error
from mjtestbed.paths import data_dir

LB_PER_KG = 1.0 / 0.45359237
IN_PER_M = 1.0 / 0.0254
HP_PER_KW = 1.0 / 0.745699872
LOW_PRESSURE_PSI = 4.0
"""NRMM splits the tracked drawbar-pull curve at a nominal ground pressure of 4 psi."""
DRAWBAR_COEFFICIENTS = {"low": (0.544, 0.0463, 0.0702), "high": (0.455, 0.0392, 0.0526)}
"""``(a, b, c)`` of ``D/W = t - sqrt(t^2 - c x)``, ``t = a + b x``: tracked, ground pressure
below 4 psi (``low``) and at or above it (``high``) (NRMM Edition I Users Guide)."""
RESISTANCE_A, RESISTANCE_B, RESISTANCE_C = 0.045, 2.3075, 6.5
"""Tracked motion resistance ``R/W = 0.045 + 2.3075 / (x + 6.5)`` (NRMM Edition I)."""


class NrmmVehicle(BaseModel):
    """The inputs of the tracked mobility index (SI; see ``models/tracked_vehicle/nrmm.toml``)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    mass_kg: float = Field(gt=0, description="Gross mass W, kg.")
    track_length_on_ground_m: float = Field(gt=0, description="Track length on the ground, m.")
    track_width_m: float = Field(gt=0, description="Track (shoe) width b, m.")
    grouser_height_m: float = Field(ge=0, description="Grouser height, m (GF 1.1 at >= 1.5 in).")
    road_wheels: int = Field(gt=0, description="Road wheels (bogies) in contact, both sides.")
    shoe_area_m2: float = Field(gt=0, description="Area of one track shoe, m^2.")
    ground_clearance_m: float = Field(ge=0, description="Minimum ground clearance, m.")
    engine_power_kw: float = Field(gt=0, description="Net engine power, kW.")
    manual_transmission: bool = Field(False, description="TrF 1.05 for a manual gearbox.")


@dataclass(frozen=True)
class MobilityIndex:
    """The factors of the tracked mobility index (Rula & Nuttall 1971), inch-pound units.

    ``mi = ((cpf * wf) / (tf * gf) + bf - cf) * ef * trf``.
    """

    cpf: float  # contact pressure factor W / (2 L b), psi
    wf: float  # weight factor
    tf: float  # track factor b / 100 (b in inches)
    gf: float  # grouser factor
    bf: float  # bogie factor (W / 10) / (road wheels x shoe area)
    cf: float  # clearance factor, clearance (in) / 10
    ef: float  # engine factor
    trf: float  # transmission factor
    mi: float

    @property
    def vci1(self) -> float:
        """One-pass vehicle cone index, psi."""
        return float(vci1(self.mi))

    @property
    def vci50(self) -> float:
        """Fifty-pass vehicle cone index, psi."""
        return float(vci50(self.mi))


def mobility_index(v: NrmmVehicle) -> MobilityIndex:
    """The tracked mobility index of ``v`` (Rula & Nuttall 1971, as transcribed in FACTS.md)."""
    w_lb = v.mass_kg * LB_PER_KG
    length_in = v.track_length_on_ground_m * IN_PER_M
    width_in = v.track_width_m * IN_PER_M
    cpf = w_lb / (2.0 * length_in * width_in)
    if w_lb < 50_000:
        wf = 1.0
    elif w_lb <= 70_000:
        wf = 1.2
    elif w_lb <= 100_000:
        wf = 1.4
    else:
        wf = 1.8
    tf = width_in / 100.0
    gf = 1.1 if v.grouser_height_m * IN_PER_M >= 1.5 else 1.0
    bf = (w_lb / 10.0) / (v.road_wheels * v.shoe_area_m2 * IN_PER_M**2)
    cf = v.ground_clearance_m * IN_PER_M / 10.0
    hp_per_ton = v.engine_power_kw * HP_PER_KW / (w_lb / 2000.0)
    ef = 1.05 if hp_per_ton < 10.0 else 1.0
    trf = 1.05 if v.manual_transmission else 1.0
    mi = ((cpf * wf) / (tf * gf) + bf - cf) * ef * trf
    return MobilityIndex(cpf, wf, tf, gf, bf, cf, ef, trf, mi)


def vci1(mi: float | np.ndarray) -> float | np.ndarray:
    """Tracked one-pass VCI: ``7.0 + 0.2 MI - 39.2 / (MI + 5.6)`` (psi)."""
    return 7.0 + 0.2 * np.asarray(mi) - 39.2 / (np.asarray(mi) + 5.6)


def vci50(mi: float | np.ndarray) -> float | np.ndarray:
    """Tracked fifty-pass VCI: ``19.27 + 0.43 MI - 125.79 / (MI + 7.08)`` (psi)."""
    return 19.27 + 0.43 * np.asarray(mi) - 125.79 / (np.asarray(mi) + 7.08)


def _coefficients(contact_pressure_psi: float) -> tuple[float, float, float]:
    return DRAWBAR_COEFFICIENTS["low" if contact_pressure_psi < LOW_PRESSURE_PSI else "high"]


def pull_coefficient(excess: np.ndarray | float, contact_pressure_psi: float) -> np.ndarray:
    """Drawbar pull over weight ``D/W`` on level ground at excess ``x = RCI - VCI1`` (psi).

    ``D/W = t - sqrt(t^2 - c x)``, ``t = a + b x``; below the VCI (``x < 0``) the vehicle is
    immobilised and this returns 0. It rises from 0 at ``x = 0`` towards ``c / (2 b)``.
    """
    a, b, c = _coefficients(contact_pressure_psi)
    x = np.maximum(np.asarray(excess, np.float64), 0.0)
    t = a + b * x
    return t - np.sqrt(t * t - c * x)


def drawbar_pull_coefficient(
    excess: np.ndarray | float, slope_deg: np.ndarray | float, contact_pressure_psi: float
) -> np.ndarray:
    """Net drawbar pull over weight uphill on a slope: ``(D/W)(x) cos θ - sin θ``.

    Negative where the soil cannot carry the vehicle up ``slope_deg``.
    """
    th = np.radians(np.asarray(slope_deg, np.float64))
    return pull_coefficient(excess, contact_pressure_psi) * np.cos(th) - np.sin(th)


def motion_resistance_coefficient(
    excess: np.ndarray | float, slope_deg: np.ndarray | float = 0.0
) -> np.ndarray:
    """Soil motion resistance over weight: ``(0.045 + 2.3075 / (x + 6.5)) cos θ``.

    The resistance acts on the normal load ``W cos θ``; the grade term ``sin θ`` is separate
    (see :func:`drawbar_pull_coefficient`). ``x < 0`` (immobilised) returns the value at 0.
    """
    x = np.maximum(np.asarray(excess, np.float64), 0.0)
    th = np.radians(np.asarray(slope_deg, np.float64))
    return (RESISTANCE_A + RESISTANCE_B / (x + RESISTANCE_C)) * np.cos(th)


def gradeability_deg(
    excess: np.ndarray | float, contact_pressure_psi: float, firm_limit_deg: float = 90.0
) -> np.ndarray:
    """The steepest slope the vehicle climbs on a soil: ``min(atan(D/W(x)), firm_limit_deg)``.

    ``x < 0`` gives 0 (immobilised on the level).
    """
    g = np.degrees(np.arctan(pull_coefficient(excess, contact_pressure_psi)))
    return np.minimum(g, firm_limit_deg)


def required_excess(tan_slope: np.ndarray | float, contact_pressure_psi: float) -> np.ndarray:
    """The least excess ``x`` whose ``D/W`` equals ``tan θ`` (inverse of the pull curve).

    ``t - sqrt(t^2 - c x) = g`` gives ``x = g (2a - g) / (c - 2 g b)``; ``inf`` where ``g`` is at
    or above the curve's limit ``c / (2 b)`` (no soil carries the vehicle up that slope).
    """
    a, b, c = _coefficients(contact_pressure_psi)
    g = np.asarray(tan_slope, np.float64)
    den = c - 2.0 * g * b
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(den > 0.0, g * (2.0 * a - g) / den, np.inf)
    return x


@dataclass(frozen=True)
class NrmmFigures:
    """A vehicle's NRMM figures, ready for the soil classes.

    Attributes:
        vehicle: the inputs.
        index: the mobility index and its factors.
        vci1, vci50: vehicle cone indices (psi).
        contact_pressure_psi: nominal ground pressure (the CPF), psi.
    """

    vehicle: NrmmVehicle
    index: MobilityIndex
    vci1: float
    vci50: float
    contact_pressure_psi: float

    @classmethod
    def of(cls, vehicle: NrmmVehicle) -> NrmmFigures:
        """Compute the figures of ``vehicle``."""
        idx = mobility_index(vehicle)
        return cls(vehicle, idx, idx.vci1, idx.vci50, idx.cpf)

    def to_dict(self) -> dict:
        """JSON-ready figures (``mobility_index``, ``vci1``, ``vci50``, the factors)."""
        i = self.index
        return {
            "mobility_index": i.mi,
            "vci1": self.vci1,
            "vci50": self.vci50,
            "contact_pressure_psi": self.contact_pressure_psi,
            "factors": {
                "cpf": i.cpf,
                "wf": i.wf,
                "tf": i.tf,
                "gf": i.gf,
                "bf": i.bf,
                "cf": i.cf,
                "ef": i.ef,
                "trf": i.trf,
            },
        }


def default_nrmm_path() -> Path:
    """``models/tracked_vehicle/nrmm.toml``."""
    return data_dir("models") / "tracked_vehicle" / "nrmm.toml"


def load_nrmm_vehicle(path: str | Path | None = None) -> NrmmVehicle:
    """Load the NRMM inputs from TOML (the tracked vehicle's by default).

    Raises:
        ConfigError: a missing file, bad TOML or an invalid field (named).
    """
    path = default_nrmm_path() if path is None else Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"nrmm vehicle file {path}: cannot read it ({exc.strerror})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"nrmm vehicle file {path} is not valid TOML: {exc}") from exc
    try:
        return NrmmVehicle.model_validate(data.get("values", {}))
    except ValidationError as exc:
        raise ConfigError(f"nrmm vehicle file {path.name}: {format_validation_error(exc)}") from exc


def tracked_vehicle_figures() -> NrmmFigures:
    """The NRMM figures of the shipped tracked vehicle."""
    return NrmmFigures.of(load_nrmm_vehicle())


__all__ = [
    "MobilityIndex",
    "NrmmFigures",
    "NrmmVehicle",
    "drawbar_pull_coefficient",
    "gradeability_deg",
    "load_nrmm_vehicle",
    "mobility_index",
    "motion_resistance_coefficient",
    "pull_coefficient",
    "required_excess",
    "tracked_vehicle_figures",
    "vci1",
    "vci50",
]
