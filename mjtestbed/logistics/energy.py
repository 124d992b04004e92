"""Terrain-coupled energy consumption per tick (paper eq. 5) and powertrain profiles.

``C_e = R_base · v · (1 + θ/30)`` with ``v = |speed|`` and ``θ`` the terrain slope in degrees.
Profiles (``data/powertrains.toml``) scale the flat rate, move the slope at which the burn
doubles and, for ``hybrid_electric``, multiply the burn by a state-of-charge curve.

Sign convention: the burn uses ``|θ|``. The slope the terrain analysis produces
(``θ = atan(|∇E|)``, paper eq. 3) is already a non-negative magnitude, so ``|θ|`` gives the paper's
number for it; a caller that passes a signed pitch gets the same cost up and down hill. Nothing here
ever returns fuel: driving backwards or downhill costs at least the flat-ground burn, and
``C_e ≥ 0`` always.

On soil (``docs/soil.md``, "Fuel on soil") the bracket gains the soil's extra motion
resistance: ``C_e = R_base · v · (1 + θ/30 + ΔR/R_firm)``, with ``ΔR = R/W(x) − R/W(x_firm)``
the NRMM tracked motion resistance (Haley et al. 1979) above the firm ground's, over the firm
ground's ``R/W(x_firm)`` (:class:`mjtestbed.terrain.soil.traction.SoilTraction`). The burn
follows the work against the resistance and eq. 5's flat term is taken as the firm ground's, so
a soil term of 0 (firm soil, or no soil) is eq. 5 exactly.
"""

from __future__ import annotations

import bisect
import itertools
import math
import tomllib
from functools import cache
from importlib import resources

from pydantic import BaseModel, ConfigDict, Field, field_validator

from mjtestbed.errors import ConfigError

DEFAULT_PROFILE = "tracked_diesel"
MAX_SLOPE_DEG = 90.0


class PowertrainProfile(BaseModel):
    """How one powertrain turns speed and slope into fuel burn."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = Field(description="Profile name, e.g. 'tracked_diesel'.")
    description: str = Field("", description="One line for people.")
    rate_scale: float = Field(
        1.0, gt=0.0, description="Multiplier on R_base for flat ground (dimensionless)."
    )
    slope_ref_deg: float = Field(
        30.0, gt=0.0, description="Slope in degrees at which the burn doubles against flat."
    )
    soc_curve: tuple[tuple[float, float], ...] = Field(
        (),
        description=(
            "State-of-charge discharge curve: (SoC %, burn multiplier) points sorted by SoC, "
            "linearly interpolated, held constant outside; empty means multiplier 1."
        ),
    )

    @field_validator("soc_curve")
    @classmethod
    def _check_curve(
        cls, curve: tuple[tuple[float, float], ...]
    ) -> tuple[tuple[float, float], ...]:
        socs = [p[0] for p in curve]
        if any(b <= a for a, b in itertools.pairwise(socs)):
            raise ValueError(f"soc_curve SoC values {socs} must be strictly increasing")
        for soc, factor in curve:
            if not 0.0 <= soc <= 100.0:
                raise ValueError(f"soc_curve SoC {soc} is outside [0, 100]")
            if not factor > 0.0:
                raise ValueError(f"soc_curve multiplier {factor} must be > 0")
        return curve

    def soc_factor(self, soc_pct: float) -> float:
        """Burn multiplier at state of charge ``soc_pct`` (1.0 without a curve)."""
        curve = self.soc_curve
        if not curve:
            return 1.0
        socs = [p[0] for p in curve]
        if soc_pct <= socs[0]:
            return curve[0][1]
        if soc_pct >= socs[-1]:
            return curve[-1][1]
        i = bisect.bisect_right(socs, soc_pct)
        (s0, f0), (s1, f1) = curve[i - 1], curve[i]
        return f0 + (f1 - f0) * (soc_pct - s0) / (s1 - s0)


@cache
def _shipped_profiles() -> dict[str, PowertrainProfile]:
    text = resources.files("mjtestbed.logistics").joinpath("data/powertrains.toml").read_text()
    raw = tomllib.loads(text)
    return {name: PowertrainProfile(name=name, **body) for name, body in raw.items()}


def list_profiles() -> list[str]:
    """Names of the shipped powertrain profiles."""
    return sorted(_shipped_profiles())


def get_profile(profile: str | PowertrainProfile) -> PowertrainProfile:
    """Resolve a profile name (or pass a profile through).

    Raises:
        ConfigError: the name is not a shipped profile.
    """
    if isinstance(profile, PowertrainProfile):
        return profile
    profiles = _shipped_profiles()
    if profile not in profiles:
        raise ConfigError(f"profile={profile!r} is not one of {sorted(profiles)}")
    return profiles[profile]


def consumption(
    r_base: float,
    speed_mps: float,
    slope_deg: float,
    profile: str | PowertrainProfile = DEFAULT_PROFILE,
    *,
    soc_pct: float = 100.0,
    idle_burn: float = 0.0,
    soil_term: float = 0.0,
) -> float:
    """Fuel burnt in one tick (paper eq. 5), in the units of ``r_base``.

    Args:
        r_base: nominal flat-ground rate, fuel-% per (m/s) per tick; ≥ 0.
        speed_mps: vehicle speed in m/s; its magnitude is used (backwards costs the same).
        slope_deg: terrain slope in degrees; its magnitude is used, clamped to 90°.
        profile: a shipped profile name or a ``PowertrainProfile``.
        soc_pct: current fuel / state of charge in %, read by profiles with a ``soc_curve``.
        idle_burn: burn added every tick regardless of speed (engine running), fuel-% per tick.
        soil_term: the soil's ``ΔR/R_firm`` under the vehicle (≥ 0; 0 on firm or no soil).

    Returns:
        ``C_e ≥ 0``: ``idle_burn + r_base·rate_scale·|v|·(1 + |θ|/slope_ref + soil_term)·
        soc_factor``.

    Raises:
        ConfigError: a value is negative where it must not be, or not finite.
    """
    for name, value in (
        ("r_base", r_base),
        ("speed_mps", speed_mps),
        ("slope_deg", slope_deg),
        ("soc_pct", soc_pct),
        ("idle_burn", idle_burn),
        ("soil_term", soil_term),
    ):
        if not math.isfinite(value):
            raise ConfigError(f"{name}={value} is not a finite number")
    if r_base < 0.0:
        raise ConfigError(f"r_base={r_base} is below 0.0")
    if idle_burn < 0.0:
        raise ConfigError(f"idle_burn={idle_burn} is below 0.0")
    if soil_term < 0.0:
        raise ConfigError(f"soil_term={soil_term} is below 0.0")
    return burn_unchecked(
        r_base, speed_mps, slope_deg, get_profile(profile), soc_pct, idle_burn, soil_term
    )


def burn_unchecked(
    r_base: float,
    speed_mps: float,
    slope_deg: float,
    profile: PowertrainProfile,
    soc_pct: float,
    idle_burn: float,
    soil_term: float = 0.0,
) -> float:
    """``consumption`` without argument checks, for callers that validated once (the manager)."""
    theta = min(abs(slope_deg), MAX_SLOPE_DEG)
    bracket = 1.0 + theta / profile.slope_ref_deg
    if soil_term:
        bracket += soil_term
    moving = r_base * profile.rate_scale * abs(speed_mps) * bracket
    if moving == 0.0:
        return idle_burn
    return idle_burn + moving * profile.soc_factor(soc_pct)
