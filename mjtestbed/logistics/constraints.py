"""ConstraintManager: threat level and logistics friction → concrete friction coefficients.

Tables (``data/constraints.toml`` by default) give, per ``ThreatLevel``, the interdiction rate p,
the latency δ in ticks, a fuel leak per tick and a speed-limit factor. Interdiction is *engaged*
at the levels listed in ``engaged_levels`` (default HIGH, the paper's HIGH_THREAT condition) and at
any level once a ``LOGISTICS_FRICTION`` command engages it; otherwise resupply is permissive
(p = 0). A friction command may carry its own interdiction rate, which then overrides the table.
"""

from __future__ import annotations

import logging
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from mjtestbed import icd
from mjtestbed.enums import ThreatLevel
from mjtestbed.errors import ConfigError
from mjtestbed.logistics.shipped import shipped_path
from mjtestbed.runtime.tomlio import read_toml, validate

log = logging.getLogger(__name__)

DEFAULT_CONSTRAINTS_FILE = "constraints.toml"


class ThreatConstraints(BaseModel):
    """Friction coefficients for one threat level."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    interdiction_p: float = Field(
        0.0, ge=0.0, le=1.0, description="Interdiction rate p of a resupply request (share)."
    )
    latency_ticks: int = Field(
        50, ge=1, description="δ: ticks between a LATENCY outcome and its delivery."
    )
    fuel_leak_pct_per_tick: float = Field(
        0.0, ge=0.0, description="Fuel lost every tick at this level, fuel-% per tick."
    )
    speed_limit_factor: float = Field(
        1.0, gt=0.0, le=1.0, description="Share of the vehicle's maximum speed allowed."
    )


class ConstraintConfig(BaseModel):
    """The threat → friction table and the starting state."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    initial_level: ThreatLevel = Field(ThreatLevel.LOW, description="Threat level at tick 0.")
    engaged_levels: tuple[ThreatLevel, ...] = Field(
        (ThreatLevel.HIGH,),
        description="Levels at which interdiction is engaged without a LOGISTICS_FRICTION command.",
    )
    levels: dict[ThreatLevel, ThreatConstraints] = Field(
        description="Friction per threat level; LOW, ELEVATED and HIGH must all be present."
    )

    @model_validator(mode="after")
    def _all_levels(self) -> ConstraintConfig:
        missing = [lv.value for lv in ThreatLevel if lv not in self.levels]
        if missing:
            raise ValueError(f"levels is missing {missing}")
        return self

    @classmethod
    def from_toml(cls, path: str | Path | None = None) -> ConstraintConfig:
        """Load a table from TOML; ``None`` loads the shipped default.

        Raises:
            ConfigError: the file is missing, not TOML, or breaks a field rule.
        """
        p = Path(path) if path is not None else shipped_path(DEFAULT_CONSTRAINTS_FILE)
        return validate(cls, read_toml(p), str(p))


class ConstraintSnapshot(BaseModel):
    """The constraints in force now: what the kernel puts in the manifest."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    threat_level: ThreatLevel = Field(description="Current threat level.")
    interdiction_engaged: bool = Field(description="True when resupply is a random trial.")
    friction_engaged: bool = Field(description="True after a LOGISTICS_FRICTION command engaged.")
    interdiction_p: float = Field(description="Effective interdiction rate p (0 when permissive).")
    latency_ticks: int = Field(description="δ in ticks for a LATENCY outcome.")
    fuel_leak_pct_per_tick: float = Field(description="Fuel leak, fuel-% per tick.")
    speed_limit_factor: float = Field(description="Share of maximum speed allowed.")

    def to_icd(self) -> icd.ActiveConstraints:
        """The manifest's ``constraints`` part (``mjtestbed.icd.ActiveConstraints``)."""
        return icd.ActiveConstraints(
            interdiction_rate=float(self.interdiction_p),
            latency_ticks=int(self.latency_ticks),
            fuel_leak_pct_per_tick=float(self.fuel_leak_pct_per_tick),
            speed_limit_factor=float(self.speed_limit_factor),
        )


class ConstraintManager:
    """Holds the threat level and friction state; answers what constraints are active.

    Args:
        config: the table; ``None`` loads ``data/constraints.toml``.
    """

    def __init__(self, config: ConstraintConfig | None = None) -> None:
        self.config = config if config is not None else ConstraintConfig.from_toml()
        self._level = self.config.initial_level
        self._friction = False
        self._p_override: float | None = None

    @classmethod
    def from_toml(cls, path: str | Path | None = None) -> ConstraintManager:
        """A manager over the table in ``path`` (shipped default when ``None``)."""
        return cls(ConstraintConfig.from_toml(path))

    @property
    def threat_level(self) -> ThreatLevel:
        """Current threat level."""
        return self._level

    def set_threat(self, level: ThreatLevel | str) -> ThreatLevel:
        """Set the threat level; returns the new level.

        Raises:
            ConfigError: ``level`` is not a ThreatLevel name.
        """
        try:
            self._level = ThreatLevel(level)
        except ValueError:
            raise ConfigError(
                f"threat_level={level!r} is not one of {[t.value for t in ThreatLevel]}"
            ) from None
        return self._level

    def shift_threat(self, steps: int) -> ThreatLevel:
        """Move the threat level ``steps`` up or down, clamped to LOW..HIGH; returns it."""
        self._level = self._level.shifted(steps)
        return self._level

    def engage_friction(self, interdiction_p: float | None = None) -> None:
        """Engage interdiction at every level (LOGISTICS_FRICTION).

        Args:
            interdiction_p: a rate that overrides the table while engaged; ``None`` uses the table.

        Raises:
            ConfigError: ``interdiction_p`` is outside [0, 1].
        """
        if interdiction_p is not None and not 0.0 <= interdiction_p <= 1.0:
            raise ConfigError(f"interdiction_p={interdiction_p} is outside [0.0, 1.0]")
        self._friction = True
        self._p_override = interdiction_p

    def release_friction(self) -> None:
        """Return to the table's engagement rule (interdiction only at ``engaged_levels``)."""
        self._friction = False
        self._p_override = None

    @property
    def table(self) -> ThreatConstraints:
        """The table row of the current threat level."""
        return self.config.levels[self._level]

    @property
    def interdiction_engaged(self) -> bool:
        """Whether a resupply request is a random trial now."""
        return self._friction or self._level in self.config.engaged_levels

    @property
    def interdiction_p(self) -> float:
        """Effective interdiction rate: 0 when permissive, else the override or the table's p."""
        if not self.interdiction_engaged:
            return 0.0
        if self._friction and self._p_override is not None:
            return self._p_override
        return self.table.interdiction_p

    def snapshot(self) -> ConstraintSnapshot:
        """The constraints in force now; ``.to_icd()`` gives the manifest part."""
        row = self.table
        return ConstraintSnapshot(
            threat_level=self._level,
            interdiction_engaged=self.interdiction_engaged,
            friction_engaged=self._friction,
            interdiction_p=self.interdiction_p,
            latency_ticks=row.latency_ticks,
            fuel_leak_pct_per_tick=row.fuel_leak_pct_per_tick,
            speed_limit_factor=row.speed_limit_factor,
        )
