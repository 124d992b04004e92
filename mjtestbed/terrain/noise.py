"""Fractal Perlin (gradient) noise in vectorised numpy, seeded only by a numpy Generator."""

from __future__ import annotations

import numpy as np

from mjtestbed.errors import ConfigError

_SQRT2 = float(np.sqrt(2.0))


def _fade(t: np.ndarray) -> np.ndarray:
    """Perlin's quintic fade ``6t^5 - 15t^4 + 10t^3`` (C2-continuous across lattice cells)."""
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def perlin(
    shape: tuple[int, int],
    *,
    cell_size_m: float | tuple[float, float] = 1.0,
    scale_m: float = 64.0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """One octave of 2-D Perlin gradient noise sampled on a regular grid.

    The lattice has one random unit gradient per node, ``scale_m`` metres apart, and a
    random sub-lattice offset so that grid posts do not fall on lattice nodes (where Perlin
    noise is always zero).

    Args:
        shape: ``(rows, cols)`` of the output grid.
        cell_size_m: grid spacing in metres, one value or ``(dx, dy)``.
        scale_m: lattice spacing (feature wavelength) in metres, > 0.
        rng: the only source of randomness.

    Returns:
        ``(rows, cols)`` float64 noise, scaled by sqrt(2) so it lies in ``[-1, 1]``.
    """
    rng = np.random.default_rng(rng)
    rows, cols = int(shape[0]), int(shape[1])
    dx, dy = (cell_size_m, cell_size_m) if np.isscalar(cell_size_m) else cell_size_m
    if rows < 1 or cols < 1:
        raise ConfigError(f"shape={shape!r} must have rows >= 1 and cols >= 1")
    if not (np.isfinite(scale_m) and scale_m > 0):
        raise ConfigError(f"scale_m={scale_m!r} must be finite and > 0 m")
    off_x, off_y = rng.random(2)
    u = np.arange(cols, dtype=np.float64) * (float(dx) / scale_m) + off_x
    v = np.arange(rows, dtype=np.float64) * (float(dy) / scale_m) + off_y
    ix = np.floor(u).astype(np.intp)
    iy = np.floor(v).astype(np.intp)
    tx = u - ix
    ty = v - iy
    n_lat_x = int(ix[-1]) + 2
    n_lat_y = int(iy[-1]) + 2
    angle = rng.uniform(0.0, 2.0 * np.pi, size=(n_lat_y, n_lat_x))
    gx = np.cos(angle)
    gy = np.sin(angle)

    # Dot products of corner gradients with the offset vectors, one corner at a time.
    # Gathers are (rows, cols); the per-axis offsets broadcast from (1, cols) and (rows, 1).
    r0 = iy[:, None]
    r1 = r0 + 1
    c0 = ix[None, :]
    c1 = c0 + 1
    txb = tx[None, :]
    tyb = ty[:, None]
    n00 = gx[r0, c0] * txb + gy[r0, c0] * tyb
    n10 = gx[r0, c1] * (txb - 1.0) + gy[r0, c1] * tyb
    n01 = gx[r1, c0] * txb + gy[r1, c0] * (tyb - 1.0)
    n11 = gx[r1, c1] * (txb - 1.0) + gy[r1, c1] * (tyb - 1.0)
    fx = _fade(txb)
    fy = _fade(tyb)
    n10 -= n00
    n10 *= fx
    n00 += n10  # bottom edge, lerp along x
    n11 -= n01
    n11 *= fx
    n01 += n11  # top edge, lerp along x
    n01 -= n00
    n01 *= fy
    n00 += n01  # lerp along y
    n00 *= _SQRT2
    return n00


def fractal_perlin(
    shape: tuple[int, int],
    *,
    cell_size_m: float | tuple[float, float] = 1.0,
    scale_m: float = 256.0,
    octaves: int = 6,
    lacunarity: float = 2.0,
    persistence: float = 0.5,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Fractal (fBm) sum of Perlin octaves.

    Octave ``k`` has lattice spacing ``scale_m / lacunarity**k`` and amplitude
    ``persistence**k``; the sum is divided by the sum of amplitudes, so the result stays in
    ``[-1, 1]`` (in practice it rarely leaves ``[-0.7, 0.7]``). The same generator state gives a
    byte-identical array.

    Args:
        shape: ``(rows, cols)`` of the output grid.
        cell_size_m: grid spacing in metres, one value or ``(dx, dy)``.
        scale_m: lattice spacing of the first (coarsest) octave in metres.
        octaves: number of octaves, >= 1.
        lacunarity: frequency ratio between successive octaves, > 1.
        persistence: amplitude ratio between successive octaves, in (0, 1].
        rng: the only source of randomness.

    Returns:
        ``(rows, cols)`` float64, row 0 north.
    """
    if octaves < 1:
        raise ConfigError(f"octaves={octaves!r} must be >= 1")
    if not lacunarity > 1.0:
        raise ConfigError(f"lacunarity={lacunarity!r} must be > 1")
    if not 0.0 < persistence <= 1.0:
        raise ConfigError(f"persistence={persistence!r} must be in (0, 1]")
    rng = np.random.default_rng(rng)
    total = np.zeros((int(shape[0]), int(shape[1])), np.float64)
    amp_sum = 0.0
    amp = 1.0
    scale = float(scale_m)
    for _ in range(octaves):
        layer = perlin(shape, cell_size_m=cell_size_m, scale_m=scale, rng=rng)
        layer *= amp
        total += layer
        amp_sum += amp
        amp *= persistence
        scale /= lacunarity
    total /= amp_sum
    return total
