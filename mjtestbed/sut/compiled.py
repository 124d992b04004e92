"""The compiled search of :class:`~mjtestbed.sut.planning.PurePursuit` (numba, cached on disk).

Imported by the follower on its first command (route planning alone never loads numba). The
search is the numpy code's, operation by operation (IEEE double, no fast-math), so the
follower's commands have the same bits.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def pursuit_target(route, s, idx, x, y, lookahead):  # pragma: no cover - compiled
    """The route point closest to ``(x, y)`` among the 60 from ``idx`` on (the first of
    equals; the first NaN if any: ``np.argmin``), then the index of the first point at least
    ``lookahead`` further along the route (``np.searchsorted(s, ., "left")``; ``len(s)`` for a
    NaN target).

    Returns:
        ``(closest, target)`` indices.
    """
    n = route.shape[0]
    hi = min(n, idx + 60)
    best = idx
    least = 0.0
    for i in range(idx, hi):
        dx = route[i, 0] - x
        dy = route[i, 1] - y
        d = dx * dx + dy * dy
        if d != d:
            best = i
            break
        if i == idx or d < least:
            best = i
            least = d
    target = s[best] + lookahead
    if target != target:
        return best, s.shape[0]
    lo, up = 0, s.shape[0]
    while lo < up:
        mid = (lo + up) // 2
        if s[mid] < target:
            lo = mid + 1
        else:
            up = mid
    return best, lo
