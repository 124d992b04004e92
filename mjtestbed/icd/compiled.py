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
