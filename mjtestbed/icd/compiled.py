"""Compiled checks of the fast codec's column path (numba, cached on disk, no fast-math).

Imported by :mod:`mjtestbed.icd.fast` on first use (a receiver that only decodes never loads
numba). Each check is the models' own rule, operation by operation in its order (IEEE double),
so it decides as the rule does.
"""

from __future__ import annotations

import math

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
def rows_within(rows, ge, gt, le, lt, found):  # pragma: no cover - compiled
    """Whether each row of ``rows`` (``(k, n)``, ``n >= 1``) lies within its bounds: its
    smallest value ``lo >= ge`` and ``lo > gt``, its largest ``hi <= le`` and ``hi < lt`` (a
    NaN fails every bound). ``found`` (``(2, k)``) gets each row's ``lo`` and ``hi``
    (complete only when True)."""
    k, n = rows.shape
    for r in range(k):
        a = rows[r, 0]
        b = a
        for c in range(n):
            v = rows[r, c]
            if v != v:
                return False
            if v < a:
                a = v
            elif v > b:
                b = v
        if not (a >= ge[r] and a > gt[r] and b <= le[r] and b < lt[r]):
            return False
        found[0, r] = a
        found[1, r] = b
    return True
