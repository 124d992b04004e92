"""Soil moisture: a pure per-step model of the wetness state w in [0, 1] under rain and drying.

The state is the dimensionless wetness ``w`` (0 = dry, 1 = saturated). One step of ``dt_h``
hours with rain rate ``P`` mm/h:

* rain (``P > 0``) fills the remaining storage: ``w + (1 - w) (1 - exp(-P dt / S))``, S the
  soil climate's storage in mm (a saturating bucket: the wetter the soil, the less a millimetre
  adds);
* dry hours (``P = 0``) decay it: ``w exp(-dt / τ)``, τ the climate's e-folding drying time.

Both maps send [0, 1] into [0, 1], so w stays within [dry, saturated] under any rain sequence.
The exponential decay in dry weather is the antecedent precipitation index's (Kohler & Linsley
1951, U.S. Weather Bureau Research Paper 34); the WES soil-moisture-strength models (SMSP, Smith
& Meyer 1973; FASST, Frankenstein & Koenig 2004) resolve layers, drainage and evaporation and
are the references for a finer model. The kernel calls :func:`step_wetness` once every
``weather.update_s`` of an episode with weather (:mod:`mjtestbed.kernel.weather`).
"""

from __future__ import annotations

import numpy as np

from mjtestbed.errors import ConfigError


def _check(name: str, value, *, positive: bool = False) -> np.ndarray:
    arr = np.asarray(value, np.float64)
    bad = ~np.isfinite(arr) | ((arr <= 0.0) if positive else (arr < 0.0))
    if bad.any():
        first = arr[bad].ravel()[0] if arr.ndim else float(arr)
        rule = "finite and > 0" if positive else "finite and >= 0"
        raise ConfigError(f"{name}={float(first)!r} must be {rule}")
    return arr


def step_wetness(
    wetness: np.ndarray | float,
    rain_mm_h: np.ndarray | float,
    dt_h: float,
    storage_mm: float,
    drying_e_fold_h: float,
) -> np.ndarray:
    """One step of the moisture model (pure: returns a new array).

    Args:
        wetness: current state w, any shape, values in [0, 1].
        rain_mm_h: rain rate in mm/h (>= 0), a scalar or an array broadcast with ``wetness``.
        dt_h: step length in hours (>= 0).
        storage_mm: rain that takes a dry soil to ``1 - 1/e`` (> 0 mm).
        drying_e_fold_h: dry hours that take w down by ``1/e`` (> 0 h).

    Returns:
        float64 array of the new w, clipped to [0, 1] (the clip only absorbs rounding).

    Raises:
        ConfigError: a negative or non-finite rate or time, or w outside [0, 1].
    """
    w = np.asarray(wetness, np.float64)
    if w.size and not (w.min() >= 0.0 and w.max() <= 1.0):  # NaN fails both comparisons
        raise ConfigError("wetness must be finite and within [0, 1] (dry .. saturated)")
    rain = _check("rain_mm_h", rain_mm_h)
    dt = float(_check("dt_h", dt_h))
    s = float(_check("storage_mm", storage_mm, positive=True))
    tau = float(_check("drying_e_fold_h", drying_e_fold_h, positive=True))
    if rain.ndim == 0:  # one rate for every cell (the kernel's case): only its branch
        out = w + (1.0 - w) * -np.expm1(-rain * dt / s) if rain > 0.0 else w * np.exp(-dt / tau)
    else:
        wet = w + (1.0 - w) * -np.expm1(-rain * dt / s)
        out = np.where(rain > 0.0, wet, w * np.exp(-dt / tau))
    return np.clip(out, 0.0, 1.0, out=out) if out.ndim else np.clip(out, 0.0, 1.0)  # a new array


def wetness_after(
    wetness: np.ndarray | float,
    rain_mm_h: list[float] | np.ndarray,
    dt_h: float,
    storage_mm: float,
    drying_e_fold_h: float,
) -> np.ndarray:
    """The state after a sequence of steps of ``dt_h`` hours with the given rain rates."""
    w = np.asarray(wetness, np.float64)
    for p in np.asarray(rain_mm_h, np.float64).ravel():
        w = step_wetness(w, p, dt_h, storage_mm, drying_e_fold_h)
    return w


__all__ = ["step_wetness", "wetness_after"]
