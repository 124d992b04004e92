"""Resupply trials (paper eq. 6): success 1−p, denial p/2, latency p/2.

One uniform draw per trial decides the outcome: ``u < 1−p`` → SUCCESS, ``u < 1−p/2`` → DENIAL,
else LATENCY. A permissive request (p = 0) is SUCCESS without touching the generator, so turning
interdiction off does not shift the random stream of later trials.
"""

from __future__ import annotations

import numpy as np

from mjtestbed.enums import ServiceOutcome
from mjtestbed.errors import ConfigError

# Codes of draw_outcomes' array, in ServiceOutcome declaration order.
OUTCOME_CODES: tuple[ServiceOutcome, ...] = (
    ServiceOutcome.SUCCESS,
    ServiceOutcome.DENIAL,
    ServiceOutcome.LATENCY,
)


def _check_p(p: float) -> float:
    p = float(p)
    if not 0.0 <= p <= 1.0:  # also rejects NaN
        raise ConfigError(f"interdiction_p={p} is outside [0.0, 1.0]")
    return p


def outcome_probabilities(p: float) -> dict[ServiceOutcome, float]:
    """The categorical distribution for interdiction rate ``p``.

    Raises:
        ConfigError: ``p`` is outside [0, 1].
    """
    p = _check_p(p)
    return {
        ServiceOutcome.SUCCESS: 1.0 - p,
        ServiceOutcome.DENIAL: p / 2.0,
        ServiceOutcome.LATENCY: p / 2.0,
    }


def resupply_trial(p: float, rng: np.random.Generator | int | None = None) -> ServiceOutcome:
    """One resupply request under interdiction rate ``p``.

    Args:
        p: interdiction rate in [0, 1]; 0 is permissive (always SUCCESS, no draw).
        rng: generator (or seed) for the draw.

    Raises:
        ConfigError: ``p`` is outside [0, 1].
    """
    p = _check_p(p)
    if p == 0.0:
        return ServiceOutcome.SUCCESS
    u = np.random.default_rng(rng).random()
    if u < 1.0 - p:
        return ServiceOutcome.SUCCESS
    if u < 1.0 - p / 2.0:
        return ServiceOutcome.DENIAL
    return ServiceOutcome.LATENCY


def draw_outcomes(p: float, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """``n`` independent trials at once: the rule and stream of ``n`` ``resupply_trial`` calls.

    Returns:
        (n,) int8 codes indexing ``OUTCOME_CODES`` (0 SUCCESS, 1 DENIAL, 2 LATENCY).

    Raises:
        ConfigError: ``p`` is outside [0, 1] or ``n`` is negative.
    """
    p = _check_p(p)
    if n < 0:
        raise ConfigError(f"n={n} is below 0")
    if p == 0.0:
        return np.zeros(n, dtype=np.int8)
    u = np.random.default_rng(rng).random(n)
    return ((u >= 1.0 - p).astype(np.int8) + (u >= 1.0 - p / 2.0)).astype(np.int8)
