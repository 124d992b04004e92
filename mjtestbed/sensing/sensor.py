"""The sensor of line of sight (heights above ground, range) and its range under visibility."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from mjtestbed.errors import ConfigError

__all__ = ["SensorParams", "effective_range_m"]


class SensorParams(BaseModel):
    """Sensor geometry for line of sight (all heights above ground level)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    sensor_height_m: float = Field(
        2.0, ge=0.0, description="Sensor height above the terrain under the observer, metres."
    )
    target_height_m: float = Field(
        1.0, ge=0.0, description="Height above the terrain of the point that must be seen, metres."
    )
    max_range_m: float = Field(
        2000.0, gt=0.0, description="Sensor range in metres; capped further by visibility."
    )
    step_m: float | None = Field(
        None,
        gt=0.0,
        description="Sample spacing along entity-to-entity rays in metres (default: one cell).",
    )
    max_samples: int = Field(
        64, ge=1, le=4096, description="Cap on samples per entity-to-entity ray."
    )


def effective_range_m(params: SensorParams, visibility_m: float | Any | None = None) -> float:
    """``min(max_range_m, visibility_m)``.

    Args:
        params: the sensor.
        visibility_m: a distance in metres, an object with a ``visibility_m`` attribute (the
            ICD's ``EnvironmentState``), or None for no visibility limit.
    """
    vis = getattr(visibility_m, "visibility_m", visibility_m)
    if vis is None:
        return float(params.max_range_m)
    vis = float(vis)
    if not vis >= 0.0:
        raise ConfigError(f"visibility_m={vis!r} must be >= 0 m")
    return min(float(params.max_range_m), vis)
