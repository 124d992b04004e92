"""STL robustness: analytic cases, the numpy fragment equals rtamt, errors name the column."""

from __future__ import annotations

import numpy as np
import pytest

from mjtestbed.campaigns.stl import Formula
from mjtestbed.errors import ConfigError

SIG = ("x", "y")


def rob(text: str, **signals: list[float]) -> float:
    data = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
    return Formula(text, SIG).robustness(data)


@pytest.mark.parametrize(
    ("text", "x", "y", "expected"),
    [
        ("x >= 5", [7, 0], [0, 0], 2.0),  # value at the first tick only
        ("x <= 5", [7, 0], [0, 0], -2.0),
        ("x == 5", [3, 5], [0, 0], -2.0),
        ("x != 5", [3, 5], [0, 0], 2.0),
        ("always (x >= 5)", [9, 7, 6, 8], [0] * 4, 1.0),  # min margin
        ("eventually (x >= 5)", [1, 2, 4, 3], [0] * 4, -1.0),  # best margin
        ("always[1:2] (x >= 5)", [0, 9, 6, 1], [0] * 4, 1.0),  # ticks 1..2 only
        ("eventually[0:1] (y <= 4)", [0] * 4, [10, 6, 0, 0], -2.0),  # goal too late
        ("eventually[2:9] (y <= 4)", [0] * 3, [9, 9, 1], 3.0),  # window past the end
        ("always[5:9] (x >= 100)", [0, 0, 0], [0] * 3, np.inf),  # empty window: vacuous
        ("eventually[5:9] (x >= 0)", [0, 0, 0], [0] * 3, -np.inf),  # never observed
        ("always (x >= 1) and eventually (y <= 2)", [3, 2, 4], [5, 3, 4], -1.0),
        ("always (x >= 1) or eventually (y <= 2)", [3, 2, 4], [5, 3, 4], 1.0),
        ("not (x >= 1)", [3], [0], -2.0),
        ("(x >= 4) implies (y >= 1)", [5], [0], -1.0),
        ("(x >= 6) -> (y >= 1)", [5], [0], 1.0),
        ("always (abs(x - y) <= 1)", [1, 2, 6], [1, 3, 3], -2.0),
        ("always (x - 2 * y >= 0)", [4, 5], [1, 2], 1.0),
        ("G[0:1] F[0:1] (x >= 5)", [0, 6, 0, 0], [0] * 4, 1.0),
    ],
)
def test_analytic_robustness(text, x, y, expected):
    assert rob(text, x=x, y=y) == expected


def _random_formula(rng: np.random.Generator, depth: int) -> str:
    if depth == 0 or rng.random() < 0.2:
        lhs = rng.choice(["x", "y", "x - y", "abs(x)", "2 * y + 1"])
        op = rng.choice([">=", "<=", ">", "<", "==", "!=", "!=="])
        return f"({lhs} {op} {rng.normal():.3f})"
    kind = rng.integers(6)
    a = _random_formula(rng, depth - 1)
    if kind < 2:
        b = _random_formula(rng, depth - 1)
        return f"({a} {['and', 'or', 'implies'][rng.integers(3)]} {b})"
    if kind == 2:
        return f"(not {a})"
    op = ["always", "eventually"][rng.integers(2)]
    if rng.random() < 0.3:
        return f"({op} {a})"
    lo = int(rng.integers(0, 6))
    hi = lo + int(rng.integers(0, 12))
    return f"({op}[{lo}:{hi}] {a})"


def test_numpy_fragment_equals_rtamt_on_random_signals():
    rng = np.random.default_rng(13)
    checked = 0
    for _ in range(120):
        text = _random_formula(rng, 3)
        n = int(rng.integers(2, 40))
        sig = {"x": rng.normal(size=n), "y": rng.normal(size=n)}
        f = Formula(text, SIG)
        assert f.engine == "numpy", text
        ours, ref = f.trace(sig), f.rtamt_trace(sig)
        np.testing.assert_array_equal(ours, ref, err_msg=text)
        checked += 1
    assert checked == 120


def test_precedence_matches_rtamt_without_parentheses():
    rng = np.random.default_rng(5)
    sig = {"x": rng.normal(size=25), "y": rng.normal(size=25)}
    for text in (
        "always x >= 0 and y <= 1 or x < -1",
        "not x >= 0 and eventually[0:3] y > 0",
        "x >= 0 implies y >= 0 implies x <= 1",
        "eventually always[0:2] x >= -1",
    ):
        f = Formula(text, SIG)
        np.testing.assert_array_equal(f.trace(sig), f.rtamt_trace(sig), err_msg=text)


def test_operators_outside_the_fragment_use_rtamt():
    f = Formula("(x >= 0) until[0:3] (y >= 1)", SIG)
    assert f.engine == "rtamt"
    sig = {"x": np.array([1.0, 1.0, -1.0, 0.0]), "y": np.array([0.0, 0.0, 3.0, 0.0])}
    # y reaches 1 at tick 2 with x held (>= 0) at ticks 0 and 1 before it: min(1, 1, 2) = 1
    assert f.robustness(sig) == 1.0
    with pytest.raises(ConfigError, match="outside the numpy fragment"):
        Formula("(x >= 0) until (y >= 1)", SIG, engine="numpy")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("always (x >= )", "syntax error at column 14"),
        ("always (fuel >= 3)", "unknown signal 'fuel' at column 9"),
        ("eventually[5:2] (x >= 1)", r"time bound \[5:2\] at column 11 is empty"),
        ("eventually[0:1.5] (x >= 1)", "must be whole ticks"),
        ("always (x >= 1) and and", "syntax error at column 21"),
        ("x >= 1 $", "unexpected character '\\$' at column 8"),
        ("always (x)", "expected a comparison .* at column 10"),
        ("   ", "formula is empty"),
    ],
)
def test_bad_formulas_name_the_column(text, match):
    with pytest.raises(ConfigError, match=match):
        Formula(text, SIG)


def test_top_level_clauses():
    f = Formula("always (x >= 1) and eventually[0:5] (y <= 2) and x < 3", SIG)
    assert f.conjuncts == ["always (x >= 1)", "eventually[0:5] (y <= 2)", "x < 3"]
    assert Formula("x >= 1 and y >= 1 or x < 0", SIG).conjuncts == ["x >= 1 and y >= 1 or x < 0"]


def test_engines_agree_on_real_episode_signals():
    """Signals recorded from a real (kinematic) episode; every shipped requirement, both engines."""
    from mjtestbed.campaigns.signals import SIGNALS, SignalRecorder
    from mjtestbed.campaigns.space import load_space
    from mjtestbed.kernel import run_episode

    rec = SignalRecorder()
    overrides = {"mission.max_ticks": 200, "logistics.interdiction_rate": 0.4}
    summary = run_episode(None, 4, backend="kinematic", overrides=overrides, on_tick=rec)
    sig = rec.arrays()
    assert all(v.shape == (summary.ticks,) for v in sig.values())
    assert sig["fuel_pct"][-1] == pytest.approx(summary.final_fuel_pct)
    texts = [
        r.formula
        for name in ("supply_run", "terrain_stress", "soil_weather")
        for r in load_space(name)[0].requirements
    ]
    texts += ["eventually[0:150] (dist_to_goal_m <= 4) and always (slip <= 0.9 or speed_mps < 1)"]
    for text in texts:
        f = Formula(text, SIGNALS)
        np.testing.assert_array_equal(f.trace(sig), f.rtamt_trace(sig), err_msg=text)
