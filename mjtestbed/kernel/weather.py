"""Weather during an episode: rain moves the soil's moisture, and the soil classes follow.

Rain comes from the scenario (``[[weather.rain]]`` spells: ``rate_mm_h`` from ``onset_s`` for
``duration_s`` of simulated time) and from ``ENVIRONMENT_UPDATE`` events whose trigger rule sets
the environment's ``precipitation_mm_h``; the two add up. The kernel calls
:meth:`SoilWeather.advance` once a tick: it adds the tick's rain to a window, and every
``update_s`` of simulated time steps the wetness of every cell once by the window's mean rate
(:func:`~mjtestbed.terrain.soil.moisture.step_wetness`; ``time_scale`` weather hours pass per
simulated hour) and rebuilds the soil-aware classes from the slope-only analysis. When a cell's
class changes, the terrain gets a new revision: a
:class:`~mjtestbed.sut.protocol.Reclassification`.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mjtestbed.sut.protocol import Reclassification
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.soil import apply_soil

MAX_RAIN_MM_H = 500.0
"""Highest rain rate accepted, mm/h (the heaviest rain on record is about 300 mm in an hour)."""

_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class RainSpell(BaseModel):
    """Rain at a constant rate for a while, in simulated (episode) time."""

    model_config = _FROZEN

    onset_s: float = Field(ge=0, description="When the rain starts, s after tick 0.")
    duration_s: float = Field(gt=0, description="How long it rains, s of simulated time.")
    rate_mm_h: float = Field(ge=0, le=MAX_RAIN_MM_H, description="Rain rate, mm/h.")


class WeatherConfig(BaseModel):
    """``[weather]``: rain during the episode, and how often the soil's moisture moves."""

    model_config = _FROZEN

    update_s: float = Field(
        10.0, gt=0, description="Simulated seconds between moisture updates (and class rebuilds)."
    )
    time_scale: float = Field(
        1.0,
        gt=0,
        le=10_000,
        description="Weather hours per simulated hour: a storm of hours fits a minutes-long "
        "episode (the moisture step of an update is update_s * time_scale).",
    )
    rain: tuple[RainSpell, ...] = Field((), description="Rain spells; overlapping spells add.")


class SoilWeather:
    """The moisture state of one episode's soil under its weather.

    Args:
        config: the episode's weather.
        base: the slope-only analysis the soil classes are built on.
        analysis: the soil-aware analysis at tick 0 (``analysis.soil`` set).
        dt_s: the control period, s.
    """

    def __init__(
        self, config: WeatherConfig, base: TerrainAnalysis, analysis: TerrainAnalysis, dt_s: float
    ) -> None:
        assert analysis.soil is not None and base.soil is None
        self.config = config
        self.analysis = analysis
        self._base = base
        self._dt_s = float(dt_s)
        self._every = max(1, round(config.update_s / self._dt_s))
        self._window_h = self._every * self._dt_s * config.time_scale / 3600.0
        self._wetness = np.asarray(analysis.soil.layer.wetness, np.float64)
        self._window_mm = 0.0
        self.rate_mm_h = 0.0
        self.revision = 0
        self.updates = 0
        self.rain_mm = 0.0
        self.reclassifications: list[dict] = []
        self._start = (analysis.fraction(0), self.mean_wetness())

    def mean_wetness(self) -> float:
        """Mean wetness of the soil cells now."""
        layer = self.analysis.soil.layer  # type: ignore[union-attr]
        n = int(np.count_nonzero(layer.type_code))
        return float(layer.wetness.sum(dtype=np.float64) / max(n, 1))

    def spell_rate_mm_h(self, tick: int) -> float:
        """The scenario's rain rate over tick ``tick`` (at its mid-point), mm/h."""
        t = (tick - 0.5) * self._dt_s
        return float(
            sum(s.rate_mm_h for s in self.config.rain if s.onset_s <= t < s.onset_s + s.duration_s)
        )

    def advance(self, tick: int, injected_mm_h: float) -> tuple[bool, Reclassification | None]:
        """Tick ``tick`` with ``injected_mm_h`` of event rain: whether the moisture moved (an
        update), and the reclassification when a class changed."""
        self.rate_mm_h = self.spell_rate_mm_h(tick) + float(injected_mm_h)
        self._window_mm += self.rate_mm_h * self._dt_s * self.config.time_scale / 3600.0
        if tick % self._every:
            return False, None
        return True, self._update(tick)

    def _update(self, tick: int) -> Reclassification | None:
        from mjtestbed.terrain.soil.moisture import step_wetness

        soil = self.analysis.soil
        assert soil is not None
        clim = soil.layer.climate_preset
        rate = self._window_mm / self._window_h
        self._wetness = step_wetness(
            self._wetness, rate, self._window_h, clim.storage_mm, clim.drying_e_fold_h
        )
        self.rain_mm += self._window_mm
        self._window_mm = 0.0
        self.updates += 1
        old = self.analysis.classes
        layer = soil.layer.with_wetness(self._wetness)
        self.analysis = apply_soil(self._base, layer, soil.vehicle)
        changed = np.flatnonzero(self.analysis.classes != old)
        if not changed.size:
            return None
        self.revision += 1
        event = Reclassification(
            tick=tick,
            revision=self.revision,
            classes=self.analysis.classes,
            changed=changed,
            no_go_fraction=self.analysis.fraction(0),
        )
        self.reclassifications.append(event.record())
        return event

    def summary(self) -> dict:
        """The ``weather`` object of the episode summary."""
        return {
            "updates": self.updates,
            "update_s": self._every * self._dt_s,
            "time_scale": self.config.time_scale,
            "rain_mm": self.rain_mm,
            "terrain_revision": self.revision,
            "no_go_fraction": {"start": self._start[0], "end": self.analysis.fraction(0)},
            "wetness_mean": {"start": self._start[1], "end": self.mean_wetness()},
            "reclassifications": list(self.reclassifications),
        }


__all__ = ["MAX_RAIN_MM_H", "RainSpell", "SoilWeather", "WeatherConfig"]
