"""Compiled checks of the fast codec's column path (numba, cached on disk, no fast-math).

Imported by :mod:`mjtestbed.icd.fast` on first use (a receiver that only decodes never loads
numba). Each check is the models' own rule, operation by operation in its order (IEEE double),
so it decides as the rule does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def unit_rows(q, tol):  # pragma: no cover - compiled (its Python body is not what runs)
    """Whether every quaternion of ``q`` (``(4, n)``: rows w, x, y, z) passes
    ``models._unit_quat``: ``|sqrt(w*w + x*x + y*y + z*z) - 1| <= tol`` (a NaN or an
    infinity fails)."""
    for c in range(q.shape[1]):
        w = q[0, c]
        x = q[1, c]
        y = q[2, c]
        z = q[3, c]
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not abs(norm - 1.0) <= tol:
            return False
    return True


@njit(cache=True)
def rows_within(rows, ge, gt, le, lt):  # pragma: no cover - compiled
    """The smallest and largest value of each row of ``rows`` (``(k, n)``, ``n >= 1``), and
    whether each row lies within its bounds: ``lo >= ge``, ``lo > gt``, ``hi <= le``,
    ``hi < lt`` (a NaN fails every bound).

    Returns:
        ``(within, lo, hi)``; ``lo`` and ``hi`` are complete only when ``within``.
    """
    k, n = rows.shape
    lo = np.empty(k)
    hi = np.empty(k)
    for r in range(k):
        a = rows[r, 0]
        b = a
        for c in range(n):
            v = rows[r, c]
            if v != v:
                return False, lo, hi
            if v < a:
                a = v
            elif v > b:
                b = v
        if not (a >= ge[r] and a > gt[r] and b <= le[r] and b < lt[r]):
            return False, lo, hi
        lo[r] = a
        hi[r] = b
    return True, lo, hi
