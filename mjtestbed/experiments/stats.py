"""Statistics of the experiments: binomial checks, means and paired differences with their
intervals, monotone trends."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

MIN_SAMPLES = 20
"""Fewest samples (runs, requests, draws) a statistical check judges: with fewer, its verdict
would be the luck of a handful of seeds, so it neither passes nor fails."""
NOT_JUDGED = "not enough runs to judge"
"""What a report says of a check with fewer than :data:`MIN_SAMPLES` samples."""


def judged(check: dict[str, Any], n: int) -> dict[str, Any]:
    """``check`` (``{name, passed, detail}``), with ``passed`` None when ``n < MIN_SAMPLES``.

    Args:
        check: a statistical shape check.
        n: the samples it rests on.
    """
    if n >= MIN_SAMPLES:
        return check
    why = f"{n} samples, fewer than the {MIN_SAMPLES} a verdict needs"
    return {**check, "passed": None, "detail": f"{why}; {check['detail']}"}


def share(k: int, n: int) -> float:
    """``k / n``, or 0.0 when ``n`` is 0."""
    return k / n if n else 0.0


def binomial_check(k: int, n: int, p: float, confidence: float = 0.95) -> dict[str, Any]:
    """Is ``k`` successes in ``n`` trials consistent with probability ``p``?

    Uses the exact (Clopper-Pearson) interval of the observed share and the exact two-sided
    binomial test.

    Args:
        k: observed count.
        n: trials.
        p: configured (expected) probability in [0, 1].
        confidence: level of the interval.

    Returns:
        ``{"k", "n", "observed", "expected", "ci_low", "ci_high", "p_value", "inside"}``;
        ``inside`` is True when ``p`` lies inside the interval (always True for ``n == 0``).
    """
    if n == 0:
        return {
            "k": 0,
            "n": 0,
            "observed": 0.0,
            "expected": float(p),
            "ci_low": 0.0,
            "ci_high": 1.0,
            "p_value": 1.0,
            "inside": True,
        }
    res = stats.binomtest(int(k), int(n), float(p))
    ci = res.proportion_ci(confidence_level=confidence, method="exact")
    return {
        "k": int(k),
        "n": int(n),
        "observed": k / n,
        "expected": float(p),
        "ci_low": float(ci.low),
        "ci_high": float(ci.high),
        "p_value": float(res.pvalue),
        "inside": bool(ci.low <= p <= ci.high),
    }


def service_share_checks(
    counts: dict[str, int], interdiction_rate: float, confidence: float = 0.95
) -> dict[str, Any]:
    """Binomial checks of the service outcome shares against paper eq. 6.

    With interdiction rate p a request succeeds with 1 - p, is denied with p/2 and is delayed
    with p/2.

    Args:
        counts: ``{"success", "denial", "latency"}`` request counts.
        interdiction_rate: p.

    Returns:
        One :func:`binomial_check` per outcome, plus ``"requests"`` and ``"all_inside"``.
    """
    p = float(interdiction_rate)
    expected = {"success": 1.0 - p, "denial": p / 2.0, "latency": p / 2.0}
    n = sum(int(counts.get(k, 0)) for k in expected)
    out: dict[str, Any] = {"requests": n}
    for name, prob in expected.items():
        out[name] = binomial_check(int(counts.get(name, 0)), n, prob, confidence)
    out["all_inside"] = all(out[name]["inside"] for name in expected)
    return out


def monotone(values: Sequence[float], *, increasing: bool, strict: bool = False) -> bool:
    """True when ``values`` never move against the stated direction."""
    pairs = list(itertools.pairwise(values))
    if increasing:
        return all((b > a) if strict else (b >= a) for a, b in pairs)
    return all((b < a) if strict else (b <= a) for a, b in pairs)


def trend(xs: Sequence[float], ys: Sequence[float]) -> dict[str, Any]:
    """Kendall's tau of ``ys`` against ``xs`` and the steps that go against its sign.

    Returns:
        ``{"kendall_tau", "p_value", "reversals": [[x_from, x_to, y_from, y_to], ...]}``.
    """
    if len(xs) < 2 or len(set(ys)) < 2:
        return {"kendall_tau": 0.0, "p_value": 1.0, "reversals": []}
    res = stats.kendalltau(xs, ys)
    sign = -1.0 if res.statistic < 0 else 1.0
    rev = [
        [xs[i], xs[i + 1], ys[i], ys[i + 1]]
        for i in range(len(xs) - 1)
        if (ys[i + 1] - ys[i]) * sign < 0
    ]
    return {"kendall_tau": float(res.statistic), "p_value": float(res.pvalue), "reversals": rev}


def mean_ci(
    values: Sequence[float],
    confidence: float = 0.95,
    bounds: tuple[float, float] = (-math.inf, math.inf),
) -> dict[str, Any]:
    """Mean of ``values`` with its Student-t interval, clipped to ``bounds`` (a share's
    interval stays in [0, 1]); ``None`` bounds below two values."""
    x = np.asarray(values, np.float64)
    if x.size == 0:
        return {"n": 0, "mean": None, "ci_low": None, "ci_high": None}
    mean = float(x.mean())
    if x.size < 2:
        return {"n": 1, "mean": mean, "ci_low": None, "ci_high": None}
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    lo, hi = max(mean - half, bounds[0]), min(mean + half, bounds[1])
    return {"n": int(x.size), "mean": mean, "ci_low": lo, "ci_high": hi}


def paired_difference(
    a: dict[int, float], b: dict[int, float], confidence: float = 0.95
) -> dict[str, Any]:
    """Mean of ``b[i] - a[i]`` over the runs both have, with its Student-t interval."""
    runs = sorted(set(a) & set(b))
    out = mean_ci([b[i] - a[i] for i in runs], confidence, bounds=(-1.0, 1.0))
    excludes = out["ci_low"] is not None and (out["ci_low"] > 0 or out["ci_high"] < 0)
    return {**out, "excludes_zero": bool(excludes)}


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial share ``k / n``."""
    if n == 0:
        return 0.0, 1.0
    z = stats.norm.ppf(0.5 + confidence / 2)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return float(max(0.0, mid - half)), float(min(1.0, mid + half))
