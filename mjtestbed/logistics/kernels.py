"""The compiled loops of :class:`LogisticsManager`'s tick (numba, cached on disk).

One pass over the entities instead of some forty numpy calls on arrays of a hundred values
(each call costs more than its arithmetic there): the burn of
:meth:`~LogisticsManager.tick_arrays` and the search of :meth:`~LogisticsManager.may_request`.
The arithmetic is
:func:`~mjtestbed.logistics.energy.burn_unchecked`'s, operation by operation in its order
(IEEE double, no fast-math, no fused multiply-add), so the fuel has the same bits as the
per-entity path; ``tests/transport/test_wire_scale.py`` holds it to the one-at-a-time loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def burn_tick(
    tick,
    speed,
    slope,
    immob,
    soil,
    code,
    due,
    curve,
    wait,
    rate_scale,
    slope_ref,
    r_base,
    idle,
    leak,
    critical,
    max_slope,
    fuel,
    immob_now,
    new_fuel,
    charged,
    todo,
    todo_slow,
):  # pragma: no cover - compiled (its Python body is not what runs)
    """Burn one tick of every entity that is not DISABLED (status code 0) and whose burn
    needs no per-entity path, in place in ``fuel`` and ``immob_now``.

    Entities with a delivery due at ``tick`` or a state-of-charge curve (``curve``), and those
    whose status would change, are left as they are: their indices go into ``todo`` in
    registration order (``todo_slow`` says which are of the first kind; ``new_fuel`` holds the
    burnt fuel of the others) for the caller's per-entity path. ``soil`` is empty on firm
    ground. ``charged`` gets each entity's burn plus the leak (0 when DISABLED); the caller
    fills in those of the per-entity path's first kind. Nothing is changed when the speed or
    slope of an entity that is not DISABLED is not finite.

    Returns:
        The number of indices in ``todo``, or ``-1 - i`` for the first entity ``i`` whose
        speed or slope is not finite.
    """
    n = fuel.shape[0]
    for i in range(n):
        if code[i] != 0 and not (np.isfinite(speed[i]) and np.isfinite(slope[i])):
            return -1 - i
    with_soil = soil.shape[0] == n
    m = 0
    for i in range(n):
        charged[i] = 0.0
        if code[i] == 0:
            continue
        if due[i] <= tick or curve[i]:
            todo[m] = i
            todo_slow[m] = True
            m += 1
            continue
        theta = abs(slope[i])
        if not theta <= max_slope:
            theta = max_slope
        bracket = 1.0 + theta / slope_ref[i]
        if with_soil:
            bracket = bracket + soil[i]
        moving = r_base * rate_scale[i] * abs(speed[i]) * bracket
        burn = idle if moving == 0.0 else idle + moving
        charged[i] = burn + leak
        left = fuel[i] - burn - leak
        after = left if left > 0.0 else 0.0
        if after <= 0.0:
            status = 0
        elif np.isfinite(due[i]) or wait[i]:
            status = 1
        elif after < critical or immob[i]:
            status = 2
        else:
            status = 3
        if status != code[i]:
            new_fuel[i] = after
            todo[m] = i
            todo_slow[m] = False
            m += 1
        else:
            fuel[i] = after
            immob_now[i] = immob[i]
    return m


@njit(cache=True)
def below(fuel, code, below_pct, out):  # pragma: no cover - compiled
    """The indices, in registration order, of the entities with fuel below ``below_pct`` that
    are neither DISABLED (status code 0) nor RESUPPLYING (1), into ``out``; their number."""
    m = 0
    for i in range(fuel.shape[0]):
        if fuel[i] < below_pct and code[i] != 0 and code[i] != 1:
            out[m] = i
            m += 1
    return m
