"""The terrain as line of sight reads it: flat float32 posts, bilinear heights, block maxima.

Internal to :mod:`mjtestbed.sensing` (shared by the entity-to-entity and viewshed code).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.terrain.heightmap import Heightmap


class Grid:
    """Flat float32 elevation, the world-to-grid affine map and a block range-max table.

    Cached per Heightmap. The range-max table (a 2-D sparse table over blocks of ``block``
    posts) bounds the terrain under any axis-aligned box in O(1): a sight line whose lower end
    clears the maximum under the segment's bounding box is certainly clear.
    """

    def __init__(self, hm: Heightmap) -> None:
        self.rows, self.cols = hm.shape
        self.elev = hm.elevation_m
        self.flat = np.ascontiguousarray(hm.elevation_m, np.float32).ravel()
        self.dx, self.dy = hm.cell_size_m
        self.x0, self.y0 = hm.origin_m
        self.rmax = self.rows - 1  # row = (rows - 1) - (y - y0) / dy
        self._table: np.ndarray | None = None
        self._coef: np.ndarray | None = None

    @property
    def coef(self) -> np.ndarray:
        """(rows * cols, 4) float32 bilinear coefficients of the cell whose north-west post is i.

        ``z(fr, fc) = a + fc b + fr (c + fc d)`` with ``a = z00, b = z01 - z00, c = z10 - z00,
        d = z11 - z10 - z01 + z00``; one gather of 16 contiguous bytes per sample instead of
        four scattered ones. Cells of the last row/column repeat their edge posts, so a sample
        on the far edge needs no clipping.
        """
        if self._coef is None:
            e = np.asarray(self.elev, np.float32)
            q = np.empty((self.rows, self.cols, 4), np.float32)
            q[..., 0] = e
            q[:, :-1, 1] = e[:, 1:]
            q[:, -1, 1] = e[:, -1]
            q[:-1, :, 2] = e[1:]
            q[-1, :, 2] = e[-1]
            q[:-1, :-1, 3] = e[1:, 1:]
            q[-1, :-1, 3] = e[-1, 1:]
            q[:, -1, 3] = q[:, -1, 2]
            coef = np.empty_like(q)
            coef[..., 0] = q[..., 0]
            coef[..., 1] = q[..., 1] - q[..., 0]
            coef[..., 2] = q[..., 2] - q[..., 0]
            coef[..., 3] = q[..., 3] - q[..., 2] - q[..., 1] + q[..., 0]
            self._coef = coef.reshape(-1, 4)
        return self._coef

    def _build_table(self) -> np.ndarray:
        self.block = max(1, -(-max(self.rows, self.cols) // 128))
        b = self.block
        nbr, nbc = -(-self.rows // b), -(-self.cols // b)
        pad = np.full((nbr * b, nbc * b), -np.inf, np.float32)
        pad[: self.rows, : self.cols] = self.elev
        base = pad.reshape(nbr, b, nbc, b).max(axis=(1, 3))
        li, lj = int(nbr).bit_length(), int(nbc).bit_length()
        table = np.empty((li, lj, nbr, nbc), np.float32)
        table[0, 0] = base
        for i in range(li):
            if i > 0:
                h = 1 << (i - 1)
                prev = table[i - 1, 0]
                table[i, 0] = np.maximum(prev, prev[np.minimum(np.arange(nbr) + h, nbr - 1)])
            for j in range(1, lj):
                h = 1 << (j - 1)
                prev = table[i, j - 1]
                table[i, j] = np.maximum(prev, prev[:, np.minimum(np.arange(nbc) + h, nbc - 1)])
        self.nbr, self.nbc = nbr, nbc
        self.log2 = np.array(
            [0, *(int(n).bit_length() - 1 for n in range(1, 1 + max(nbr, nbc)))], np.int32
        )
        return table

    @property
    def table(self) -> np.ndarray:
        """The (levels_r, levels_c, blocks_r, blocks_c) float32 sparse table of block maxima."""
        if self._table is None:
            self._table = self._build_table()
        return self._table

    def box_max(
        self, r_lo: np.ndarray, r_hi: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray
    ) -> np.ndarray:
        """Upper bound of the bilinear terrain over fractional-post boxes (any shape), float32."""
        t, b = self.table.ravel(), self.block
        nbr, nbc = self.nbr, self.nbc
        br1 = r_lo.astype(np.int32) // b
        br2 = np.minimum(np.ceil(r_hi).astype(np.int32) // b, nbr - 1)
        bc1 = c_lo.astype(np.int32) // b
        bc2 = np.minimum(np.ceil(c_hi).astype(np.int32) // b, nbc - 1)
        i = np.take(self.log2, br2 - br1 + 1)
        j = np.take(self.log2, bc2 - bc1 + 1)
        r2 = br2 + 1 - np.left_shift(1, i)
        c2 = bc2 + 1 - np.left_shift(1, j)
        lev = (i * self._table.shape[1] + j) * (nbr * nbc)
        r1 = lev + br1 * nbc
        r2 = lev + r2 * nbc
        return np.maximum(
            np.maximum(np.take(t, r1 + bc1), np.take(t, r2 + bc1)),
            np.maximum(np.take(t, r1 + c2), np.take(t, r2 + c2)),
        )


_CACHE: dict[int, tuple[Heightmap, Grid]] = {}


def grid_for(hm: Heightmap) -> Grid:
    """The :class:`Grid` of ``hm``, built once per Heightmap object (a few kept)."""
    hit = _CACHE.get(id(hm))
    if hit is not None and hit[0] is hm:
        return hit[1]
    if len(_CACHE) > 8:
        _CACHE.clear()
    g = Grid(hm)
    _CACHE[id(hm)] = (hm, g)
    return g


def to_rc(g: Grid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fractional (row, col) of world points, float64 (n,)."""
    col = (xy[:, 0] - g.x0) / g.dx
    row = g.rmax - (xy[:, 1] - g.y0) / g.dy
    return row, col


def bilinear(g: Grid, row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Bilinear elevation at fractional posts (any shape, clamped to the grid), float32."""
    r = np.clip(row, 0.0, g.rows - 1.0)
    c = np.clip(col, 0.0, g.cols - 1.0)
    r0 = np.minimum(r.astype(np.int32), g.rows - 2)
    c0 = np.minimum(c.astype(np.int32), g.cols - 2)
    fr = (r - r0).astype(np.float32)
    fc = (c - c0).astype(np.float32)
    i = r0 * g.cols + c0
    f = g.flat
    top = f[i]
    top += fc * (f[i + 1] - top)
    bot = f[i + g.cols]
    bot += fc * (f[i + g.cols + 1] - bot)
    top += fr * (bot - top)
    return top


def as_xy(points: np.ndarray | Any, name: str) -> np.ndarray:
    """``points`` as ``(n, 2)`` float64 world ``(x, y)`` (a ``z`` column is dropped).

    Raises:
        ConfigError: not ``(n, 2)``/``(n, 3)`` (or one point), or a non-finite coordinate.
    """
    arr = np.asarray(points, np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ConfigError(f"{name} must have shape (n, 2) or (n, 3), got {arr.shape}")
    if not np.isfinite(arr[:, :2]).all():
        raise ConfigError(f"{name} holds non-finite coordinates")
    return arr[:, :2]
