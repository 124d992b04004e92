"""Procedural soil: types ranked by topographic wetness (coarse ridges, fine valleys), seeded."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.soil import _kernels
from mjtestbed.terrain.soil.layer import SoilLayer, strength_luts, twi_blocks
from mjtestbed.terrain.soil.table import SoilTable

NOISE_CELL_M = 64.0
"""Correlation length of the soil's random part, metres (one coarse noise post per 64 m)."""
NOISE_AMPLITUDE = 0.6
"""Weight of the random part against the standardised TWI (1 = one TWI standard deviation)."""
QUANTILE_SAMPLE = 65536
"""The type quantiles come from about this many cells (every n-th row and column)."""
SOIL_SPAWN_KEY = 4
"""The soil's ``SeedSequence`` child of an episode seed: the next after the scenario's four
streams (terrain, sampling, service, events, ``mjtestbed.kernel.scenario.STREAMS``)."""


def soil_rng(seed: int) -> np.random.Generator:
    """The soil stream of ``seed``: ``SeedSequence(seed, spawn_key=(SOIL_SPAWN_KEY,))``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(SOIL_SPAWN_KEY,)))


def procedural_soil(
    hm: Heightmap,
    table: SoilTable,
    climate: str = "temperate",
    rng: np.random.Generator | int | None = None,
) -> SoilLayer:
    """A soil layer correlated with the terrain and seeded like the heightmap.

    Each cell gets a score ``z + NOISE_AMPLITUDE * n``: ``z`` the standardised topographic
    wetness index on blocks (:func:`mjtestbed.terrain.soil.layer.twi_blocks`) and ``n`` smooth
    noise (standard normal on a grid of ``NOISE_CELL_M`` posts, bilinear); both are read
    bilinearly at every cell. Types are assigned by score quantile
    in the table's ``twi_order`` (ridge to valley) with the climate's ``type_shares``, so the
    shares hold to within a sampling error (quantiles from a strided sample of the cells). The
    wetness is the climate's ``base + gain * z``, clipped to [0, 1]. The same ``rng`` (an int
    seed or a Generator) gives a byte-identical layer.
    """
    clim = table.climate(climate)
    rng = np.random.default_rng(rng)
    z, k = twi_blocks(hm)
    nr, nc = z.shape
    dx, dy = hm.cell_size_m
    # noise posts every NOISE_CELL_M, read bilinearly at the block centres
    gr = max(2, int(np.ceil(nr * k * dy / NOISE_CELL_M)) + 1)
    gc = max(2, int(np.ceil(nc * k * dx / NOISE_CELL_M)) + 1)
    noise = rng.standard_normal((gr, gc))
    rr = np.linspace(0.0, gr - 1.0, nr) if nr > 1 else np.zeros(1)
    cc = np.linspace(0.0, gc - 1.0, nc) if nc > 1 else np.zeros(1)
    grid = np.meshgrid(rr, cc, indexing="ij")
    score = z + np.float32(NOISE_AMPLITUDE) * ndimage.map_coordinates(noise, grid, order=1)
    score = np.ascontiguousarray(score, np.float32)
    shares = np.array([clim.type_shares.get(name, 0.0) for name in table.twi_order])
    nodata = np.ascontiguousarray(hm.nodata)
    stride = max(1, int(np.sqrt(nodata.size / QUANTILE_SAMPLE)))
    sample = _kernels.score_sample(score, k, nodata, stride)
    edges = np.quantile(sample, np.clip(np.cumsum(shares)[:-1], 0.0, 1.0)).astype(np.float32)
    codes = np.array([table.code_of(name) for name in table.twi_order], np.uint8)
    type_code, w, rci, counts = _kernels.procedural(
        z, score, k, nodata, np.float32(clim.wetness_twi_gain),
        np.float32(clim.wetness_base), edges, codes, *strength_luts(table),
    )  # fmt: skip
    return SoilLayer(type_code, w, rci, table, climate, "procedural", counts)


__all__ = ["NOISE_AMPLITUDE", "NOISE_CELL_M", "SOIL_SPAWN_KEY", "procedural_soil", "soil_rng"]
