"""Search methods: they propose points of the unit cube; the caller evaluates them.

A method never runs an episode: :func:`search` asks it for a batch of cube points, hands the
batch to an ``evaluate(u) -> robustness`` callable (the campaign runner, or a synthetic function
in the benchmark) and tells it the robustness. A point of the cube is mapped to parameter
values by the space's inverse CDFs, so the cube's uniform measure is the space's nominal
distribution and ``P(violation) = P_uniform(robustness(u) < 0)``.

* ``random``: plain Monte Carlo; the estimate is the violation share with a Wilson 95 % CI.
* ``sobol``, ``lhs``: scrambled Sobol' and Latin hypercube designs (``scipy.stats.qmc``); same
  estimate (the binomial CI is conservative for these stratified designs).
* ``optuna-tpe``, ``optuna-cmaes``: falsifiers that minimise robustness; no estimate (their
  samples do not follow the nominal distribution).
* ``local``: a robustness-guided local search (falsifier): a small Latin hypercube, then steps
  from the best point along the gradient of a linear model fitted to its nearest neighbours, to
  the model's predicted zero of robustness, in a trust region that grows on success, shrinks on
  failure and restarts from fresh random points when it collapses.
* ``cross-entropy``: adaptive importance sampling in standard-normal space
  ``z = Φ⁻¹(u)`` with a diagonal Gaussian proposal raised level by level toward the violations
  (Rubinstein's multilevel CE); the estimate is the likelihood-ratio mean of a final sample
  drawn from the frozen proposal, unbiased, with a normal 95 % CI. When that final sample holds
  no violation, there is no estimate: the estimator says so and reports the zero-hit (one-sided
  95 %) upper bound of its draws from the nominal distribution (its first level), never an
  interval of width 0.

A robustness of NaN is a case whose episode raised (an ERROR row): every method leaves it out of
its estimate and its adaptation.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats
from scipy.stats import qmc

from mjtestbed.errors import ConfigError
from mjtestbed.experiments.stats import wilson

METHODS = ("random", "sobol", "lhs", "optuna-tpe", "optuna-cmaes", "local", "cross-entropy")
ALIASES = {
    "optuna": "optuna-tpe",
    "tpe": "optuna-tpe",
    "cmaes": "optuna-cmaes",
    "cma-es": "optuna-cmaes",
    "ce": "cross-entropy",
    "mc": "random",
    "local-search": "local",
}
ROBUSTNESS_CLIP = 1e6
"""Robustness passed to adaptive methods is clipped to ±this (an STL value can be ±inf)."""
_Z = stats.norm.ppf(0.975)


def zero_hit_upper(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound of a binomial share ``k / n`` (1 when n is 0).

    With ``k = 0`` it is ``1 - (1 - confidence) ** (1 / n)``, about ``3 / n`` at 95 % (the rule
    of three).
    """
    if n == 0:
        return 1.0
    if k >= n:
        return 1.0
    return float(stats.beta.ppf(confidence, k + 1, n - k))


@dataclass
class Estimate:
    """A failure probability estimate (``estimate`` None when the method gives none)."""

    estimate: float | None
    ci_low: float | None
    ci_high: float | None
    method: str
    samples: int = 0
    relative_error: float | None = None
    warning: str | None = None
    """Why the estimate is weaker than it looks (no violation seen, samples left out)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "estimate": self.estimate,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "method": self.method,
            "samples": self.samples,
            "relative_error": self.relative_error,
            "warning": self.warning,
        }


@dataclass
class History:
    """Everything a method evaluated, in evaluation order."""

    u: list[np.ndarray] = field(default_factory=list)
    robustness: list[float] = field(default_factory=list)
    stage: list[int] = field(default_factory=list)
    log_weight: list[float] = field(default_factory=list)


class Method:
    """Base class: ``ask`` a batch of cube points, ``tell`` their robustness, ``estimate``."""

    name = "base"

    def __init__(self, dims: int, budget: int, seed: int, **options: Any) -> None:
        if dims < 1:
            raise ConfigError(f"dims={dims} is below 1")
        if budget < 1:
            raise ConfigError(f"budget={budget} is below 1")
        self.dims, self.budget, self.seed = dims, budget, seed
        self.rng = np.random.default_rng(seed)
        self.history = History()
        unknown = set(options) - set(self.option_names)
        if unknown:
            raise ConfigError(
                f"method {self.name!r} has no option {sorted(unknown)[0]!r}; "
                f"options: {', '.join(self.option_names) or 'none'}"
            )
        self.options = options

    option_names: tuple[str, ...] = ()

    def _num(self, name: str, default: Any, kind: type = float) -> Any:
        """Option ``name`` as a finite ``kind`` (int or float), ``default`` when not given.

        Raises:
            ConfigError: the value is not a (whole, for int) finite number.
        """
        v = self.options.get(name, default)
        if v is None:
            return None
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if ok and kind is int and float(v) != int(v):
            ok = False
        if not ok:
            rule = "a whole number" if kind is int else "a finite number"
            raise ConfigError(f"method {self.name!r} option {name}={v!r} is not {rule}")
        return kind(v)

    @property
    def evaluated(self) -> int:
        """Points told so far."""
        return len(self.history.robustness)

    def ask(self, n_left: int) -> np.ndarray:
        """The next batch, ``(k, dims)`` with ``1 <= k <= n_left``."""
        raise NotImplementedError

    def tell(self, u: np.ndarray, robustness: np.ndarray) -> None:
        """Record the robustness of the batch last asked."""
        self._record(u, robustness, stage=0, log_weight=np.zeros(len(u)))

    def _record(self, u: np.ndarray, r: np.ndarray, *, stage: int, log_weight: np.ndarray) -> None:
        h = self.history
        h.u.extend(np.asarray(u, dtype=float))
        h.robustness.extend(float(x) for x in r)
        h.stage.extend([stage] * len(u))
        h.log_weight.extend(float(x) for x in log_weight)

    def estimate(self) -> Estimate:
        """The failure probability estimate after the evaluations so far."""
        return Estimate(
            None, None, None, f"none ({self.name} is a falsifier, not an estimator)", self.evaluated
        )


class _Design(Method):
    """Non-adaptive designs: the whole budget in one batch; binomial estimate."""

    def ask(self, n_left: int) -> np.ndarray:
        return self._points(n_left)

    def _points(self, n: int) -> np.ndarray:
        raise NotImplementedError

    def estimate(self) -> Estimate:
        r = np.array(self.history.robustness, dtype=float)
        errors = int(np.isnan(r).sum())
        r = r[~np.isnan(r)]
        n, k = r.size, int(np.sum(r < 0))
        lo, hi = wilson(k, n)
        p = k / n if n else None
        rel = math.sqrt((1 - p) / (p * n)) if p else None
        notes = []
        if n and k == 0:
            notes.append(
                f"no violation in {n} samples: P(violation) < {zero_hit_upper(0, n):.3g} "
                "(one-sided 95 %, rule of three)"
            )
        if errors:
            notes.append(f"{errors} ERROR case(s) left out")
        return Estimate(
            p,
            lo,
            hi,
            f"{self.name}: violation share, Wilson 95 % CI",
            n,
            rel,
            "; ".join(notes) or None,
        )


class RandomSearch(_Design):
    """Plain Monte Carlo over the nominal distribution."""

    name = "random"

    def _points(self, n: int) -> np.ndarray:
        return self.rng.random((n, self.dims))


class SobolDesign(_Design):
    """Scrambled Sobol' sequence (scipy.stats.qmc.Sobol)."""

    name = "sobol"

    def _points(self, n: int) -> np.ndarray:
        engine = qmc.Sobol(self.dims, scramble=True, rng=self.rng)
        with warnings.catch_warnings():  # n need not be a power of 2 for a search
            warnings.simplefilter("ignore", UserWarning)
            return engine.random(n)


class LatinHypercube(_Design):
    """Latin hypercube design (scipy.stats.qmc.LatinHypercube)."""

    name = "lhs"

    def _points(self, n: int) -> np.ndarray:
        return qmc.LatinHypercube(self.dims, rng=self.rng).random(n)


class OptunaSearch(Method):
    """Optuna TPE or CMA-ES minimising robustness, ``batch`` trials asked at a time.

    Options:
        batch: trials per batch (default 8); fixed, so results do not depend on the workers.
        startup: random trials before the model (default 10 for TPE, 1 for CMA-ES).
        multivariate: TPE only: false for one density per parameter (default optuna's: in
            optuna 5 one joint density).
        sigma0: CMA-ES only: initial step size in cube units (default optuna's, 1/6).
        popsize: CMA-ES only: population size (default optuna's, 4 + 3 ln(dims)).
    """

    option_names = ("batch", "startup", "multivariate", "sigma0", "popsize")

    def __init__(self, dims: int, budget: int, seed: int, *, sampler: str, **options: Any):
        self.name = f"optuna-{sampler}"
        super().__init__(dims, budget, seed, **options)
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.batch = self._num("batch", 8, int)
        if self.batch < 1:
            raise ConfigError(f"batch={self.batch} is below 1")
        s = int(seed) % (2**32)
        own = {"tpe": ("multivariate",), "cmaes": ("sigma0", "popsize")}[sampler]
        foreign = sorted(
            k for k in ("multivariate", "sigma0", "popsize") if k in options and k not in own
        )
        if foreign:
            raise ConfigError(f"method {self.name!r} has no option {foreign[0]!r}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            warnings.simplefilter("ignore", FutureWarning)  # sigma0: deprecated, still works
            if sampler == "tpe":
                smp = optuna.samplers.TPESampler(
                    seed=s,
                    n_startup_trials=self._num("startup", 10, int),
                    multivariate=(
                        None if "multivariate" not in options else bool(options["multivariate"])
                    ),
                )
            else:
                sigma0 = self._num("sigma0", None, float)
                if sigma0 is not None and not 0 < sigma0 <= 1:
                    raise ConfigError(f"sigma0={sigma0} is outside (0, 1]")
                popsize = self._num("popsize", None, int)
                if popsize is not None and popsize < 2:
                    raise ConfigError(f"popsize={popsize} is below 2")
                smp = optuna.samplers.CmaEsSampler(
                    seed=s,
                    n_startup_trials=self._num("startup", 1, int),
                    sigma0=None if sigma0 is None else float(sigma0),
                    popsize=None if popsize is None else int(popsize),
                    warn_independent_sampling=False,
                )
        self.study = optuna.create_study(direction="minimize", sampler=smp)
        self._trials: list[Any] = []

    def ask(self, n_left: int) -> np.ndarray:
        k = min(self.batch, n_left)
        self._trials = [self.study.ask() for _ in range(k)]
        return np.array(
            [[t.suggest_float(f"u{i}", 0.0, 1.0) for i in range(self.dims)] for t in self._trials]
        )

    def tell(self, u: np.ndarray, robustness: np.ndarray) -> None:
        import optuna

        for t, r in zip(self._trials, robustness, strict=True):
            if math.isnan(r):  # an ERROR case: the trial failed, its point tells nothing
                self.study.tell(t, state=optuna.trial.TrialState.FAIL)
            else:
                self.study.tell(t, float(np.clip(r, -ROBUSTNESS_CLIP, ROBUSTNESS_CLIP)))
        super().tell(u, robustness)


class LocalSearch(Method):
    """Robustness-guided local search: a falsifier that follows the robustness downhill.

    After ``startup`` Latin-hypercube points, each step fits a linear model of robustness to the
    ``2 dims + 1`` evaluated points nearest the best one and moves from the best point along the
    model's gradient to where the model predicts robustness 0, overshooting by ``overshoot``
    (past a violation: further down), within a trust radius. A step that lowers the best
    robustness doubles the radius, one that does not halves it; a radius below ``min_radius``
    restarts the search from ``startup`` fresh random points (the model then forgets the earlier
    ones, which stay in the history). ``batch`` > 1 adds ``batch - 1`` Gaussian perturbations of the
    best point (for parallel workers). It knows nothing about the space but the unit cube.

    Options:
        startup: random points before (and at each restart of) the model (default dims + 2).
        batch: points per batch (default 1).
        radius: initial trust radius in cube units (default 0.5).
        overshoot: factor on the model's step to its zero (default 1.5).
        min_radius: the trust radius that triggers a restart (default 0.01).
    """

    name = "local"
    option_names = ("startup", "batch", "radius", "overshoot", "min_radius")

    def __init__(self, dims: int, budget: int, seed: int, **options: Any) -> None:
        super().__init__(dims, budget, seed, **options)
        self.startup = self._num("startup", dims + 2, int)
        self.batch = self._num("batch", 1, int)
        self.radius = self._num("radius", 0.5, float)
        self.overshoot = self._num("overshoot", 1.5, float)
        self.min_radius = self._num("min_radius", 0.01, float)
        for name, v, lo in (("startup", self.startup, 1), ("batch", self.batch, 1)):
            if v < lo:
                raise ConfigError(f"{name}={v} is below {lo}")
        for name, v in (("radius", self.radius), ("min_radius", self.min_radius)):
            if not 0 < v <= 2:
                raise ConfigError(f"{name}={v} is outside (0, 2]")
        if self.overshoot < 1:
            raise ConfigError(f"overshoot={self.overshoot} is below 1")
        self.delta = self.radius
        self.origin = 0  # first evaluation of the current start
        self.restarts = 0
        self._pending_start = True

    _TOP = np.nextafter(1.0, 0.0)

    def _best(self) -> int:
        r = np.array(self.history.robustness[self.origin :], dtype=float)
        if np.isnan(r).all():  # every point since the start raised: any of them will do
            return self.origin
        return self.origin + int(np.nanargmin(r))

    def ask(self, n_left: int) -> np.ndarray:
        if self._pending_start:
            k = min(self.startup, n_left)
            return np.clip(qmc.LatinHypercube(self.dims, rng=self.rng).random(k), 0.0, self._TOP)
        h = self.history
        u, r = np.array(h.u), np.clip(np.array(h.robustness), -ROBUSTNESS_CLIP, ROBUSTNESS_CLIP)
        b = self._best()
        ub, rb = u[b], r[b]
        pool = np.arange(self.origin, len(r))
        pool = pool[~np.isnan(r[pool])]  # ERROR cases carry no robustness to fit
        near = pool[np.argsort(np.linalg.norm(u[pool] - ub, axis=1))][: 2 * self.dims + 1]
        x = np.column_stack([np.ones(near.size), u[near] - ub])
        coef, *_ = np.linalg.lstsq(x, r[near], rcond=None)
        g = coef[1:]
        gn = float(np.linalg.norm(g))
        if near.size < 2 or not np.isfinite(gn) or gn < 1e-12:
            step = self._direction() * self.delta
        elif rb > 0:
            step = -g * (self.overshoot * rb / (gn * gn))  # to the model's zero, and past it
        else:
            step = -g / gn * self.delta  # already violated: keep going down
        n = float(np.linalg.norm(step))
        if n > self.delta:
            step *= self.delta / n
        first = np.clip(ub + step, 0.0, self._TOP)
        if np.min(np.linalg.norm(u - first, axis=1)) < 1e-9:  # a point already evaluated
            first = np.clip(ub + self._direction() * self.delta * 0.5, 0.0, self._TOP)
        k = min(self.batch, n_left)
        rest = ub + self.rng.normal(0.0, self.delta / 2, (k - 1, self.dims))
        return np.vstack([first[None, :], np.clip(rest, 0.0, self._TOP)])

    def _direction(self) -> np.ndarray:
        d = self.rng.standard_normal(self.dims)
        return d / np.linalg.norm(d)

    def tell(self, u: np.ndarray, robustness: np.ndarray) -> None:
        before = None if self._pending_start else float(self.history.robustness[self._best()])
        super().tell(u, robustness)
        if self._pending_start:
            self._pending_start = False
            return
        finite = np.asarray(robustness, dtype=float)
        finite = finite[~np.isnan(finite)]
        if finite.size and (math.isnan(before) or float(finite.min()) < before):
            self.delta = min(2 * self.delta, 2.0)
        else:
            self.delta /= 2
            if self.delta < self.min_radius:  # collapsed on a local minimum: start afresh
                self.origin = self.evaluated
                self.delta = self.radius
                self.restarts += 1
                self._pending_start = True


class CrossEntropy(Method):
    """Multilevel cross-entropy importance sampling for ``P(robustness < 0)``.

    Options:
        level_size: samples per adaptation level (default ``budget // 10`` within 50-500).
        quantile: elite share ρ of each level (default 0.1).
        adapt_share: at most this share of the budget goes to adaptation (default 0.5); the
            rest is the final sample the estimate uses.
        smoothing: weight α of a level's new parameters against the old ones (default 0.8).
        min_std: floor of the proposal's standard deviations in z-space (default 0.05).
        widen: factor on the final proposal's standard deviations (default 1.2).
        final_min_std: floor of the final proposal's standard deviations (default 0.8; above
            1/sqrt(2) the likelihood-ratio weights have a finite variance).
    """

    name = "cross-entropy"
    option_names = (
        "level_size",
        "quantile",
        "adapt_share",
        "smoothing",
        "min_std",
        "widen",
        "final_min_std",
    )

    def __init__(self, dims: int, budget: int, seed: int, **options: Any) -> None:
        super().__init__(dims, budget, seed, **options)
        self.level_size = self._num("level_size", max(50, min(500, budget // 10)), int)
        self.rho = self._num("quantile", 0.1, float)
        self.adapt_share = self._num("adapt_share", 0.5, float)
        self.alpha = self._num("smoothing", 0.8, float)
        self.min_std = self._num("min_std", 0.05, float)
        self.widen = self._num("widen", 1.2, float)
        self.final_min_std = self._num("final_min_std", 0.8, float)
        if self.level_size < 2:
            raise ConfigError(f"level_size={self.level_size} is below 2")
        for name, v in (
            ("quantile", self.rho),
            ("adapt_share", self.adapt_share),
            ("smoothing", self.alpha),
        ):
            if not 0 < v <= 1:
                raise ConfigError(f"{name}={v} is outside (0, 1]")
        self.mu = np.zeros(dims)
        self.sigma = np.ones(dims)
        self.level = 0
        self.final = False
        self.levels: list[dict[str, Any]] = []
        self._z = np.empty((0, dims))

    def _log_weight(self, z: np.ndarray) -> np.ndarray:
        # log φ(z) - log q(z), both diagonal Gaussians (the 2π terms cancel)
        nominal = -0.5 * np.sum(z * z, axis=1)
        q = -0.5 * np.sum(((z - self.mu) / self.sigma) ** 2, axis=1) - np.sum(np.log(self.sigma))
        return nominal - q

    def ask(self, n_left: int) -> np.ndarray:
        adapt_left = int(self.adapt_share * self.budget) - self.evaluated
        if not self.final and adapt_left < min(self.level_size, n_left):
            self.final = True
            self._freeze()
        k = n_left if self.final else min(self.level_size, n_left)
        self._z = self.mu + self.sigma * self.rng.standard_normal((k, self.dims))
        return np.clip(stats.norm.cdf(self._z), 0.0, np.nextafter(1.0, 0.0))

    def tell(self, u: np.ndarray, robustness: np.ndarray) -> None:
        z, r = (
            self._z,
            np.clip(np.asarray(robustness, dtype=float), -ROBUSTNESS_CLIP, ROBUSTNESS_CLIP),
        )
        lw = self._log_weight(z)
        stage = -1 if self.final else self.level
        self._record(u, robustness, stage=stage, log_weight=lw)
        if self.final:
            return
        finite = r[~np.isnan(r)]  # NaN: an ERROR case, never an elite
        if finite.size == 0:
            self.level += 1
            return
        gamma = max(float(np.quantile(finite, self.rho)), 0.0)
        elite = r <= gamma if gamma > 0 else r < 0
        w = np.exp(lw - lw.max()) * elite
        self.levels.append(
            {
                "level": self.level,
                "gamma": gamma,
                "elites": int(elite.sum()),
                "mu": self.mu.tolist(),
                "sigma": self.sigma.tolist(),
            }
        )
        if w.sum() > 0:
            mu = np.sum(w[:, None] * z, axis=0) / w.sum()
            var = np.sum(w[:, None] * (z - mu) ** 2, axis=0) / w.sum()
            self.mu = self.alpha * mu + (1 - self.alpha) * self.mu
            self.sigma = np.maximum(
                self.alpha * np.sqrt(var) + (1 - self.alpha) * self.sigma, self.min_std
            )
        self.level += 1
        if gamma == 0.0:
            self.final = True  # the proposal reaches the violations: freeze it
        if self.final:
            self._freeze()

    def _freeze(self) -> None:
        # The final proposal: refit to every violation seen so far (each weighted by its
        # likelihood ratio, so together they sample the nominal restricted to the failures), then
        # widen it: a proposal lighter-tailed than that density gives rare huge weights, and the
        # estimate is then low in most runs and its CI too narrow.
        h = self.history
        r = np.array(h.robustness)
        fail = r < 0
        if fail.sum() >= 2:
            z = stats.norm.ppf(np.clip(np.array(h.u)[fail], 1e-300, 1 - 1e-16))
            lw = np.array(h.log_weight)[fail]
            w = np.exp(lw - lw.max())
            mu = np.sum(w[:, None] * z, axis=0) / w.sum()
            sd = np.sqrt(np.sum(w[:, None] * (z - mu) ** 2, axis=0) / w.sum())
            self.mu, self.sigma = mu, np.maximum(sd, self.min_std)
        # Against the standard-normal nominal, a Gaussian proposal's weights have a finite
        # variance only where its standard deviation exceeds 1/sqrt(2) (the failure region may
        # be unbounded): keep every final standard deviation at least final_min_std.
        self.sigma = np.maximum(self.sigma * self.widen, self.final_min_std)

    def estimate(self) -> Estimate:
        h = self.history
        st = np.array(h.stage)
        if not (st == -1).any():
            return Estimate(None, None, None, "cross-entropy: no final stage yet", self.evaluated)
        r_all = np.array(h.robustness, dtype=float)
        ok = ~np.isnan(r_all)  # ERROR cases are left out (as if never drawn)
        final = (st == -1) & ok
        r = r_all[final]
        w = np.exp(np.array(h.log_weight)[final]) * (r < 0)
        n = w.size
        hits = int(np.count_nonzero(r < 0))
        errors = int(np.count_nonzero(~ok))
        p = float(w.mean()) if n else 0.0
        se = float(w.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
        lo, hi = max(0.0, p - _Z * se), p + _Z * se
        what = (
            f"cross-entropy importance sampling, {len(self.levels)} level(s) + a final sample "
            f"of {n}"
        )
        notes = [f"{errors} ERROR case(s) left out"] if errors else []
        if hits == 0 or not hi > lo:
            # No violation in the final sample: the likelihood-ratio mean is 0 with a standard
            # error of 0, which says nothing. The only honest statement left is the zero-hit
            # bound of the draws from the nominal distribution (the first level).
            nominal = (st == 0) & ok
            n0 = int(np.count_nonzero(nominal))
            k0 = int(np.count_nonzero(r_all[nominal] < 0))
            bound = zero_hit_upper(k0, n0)
            seen = int(np.count_nonzero(r_all[ok] < 0))
            notes.insert(
                0,
                f"cross-entropy found no violation in its final sample of {n} ({seen} in all "
                f"{int(ok.sum())} evaluations): no estimate; P(violation) < {bound:.3g}, the "
                f"one-sided 95 % bound of {k0} violation(s) in its {n0} draws from the nominal "
                "distribution (a Monte Carlo run of the same budget bounds it tighter)",
            )
            return Estimate(
                None,
                0.0,
                bound,
                f"{what}; no violation reached: nominal-draw upper bound",
                self.evaluated,
                None,
                "; ".join(notes),
            )
        return Estimate(
            p,
            lo,
            hi,
            f"{what}; likelihood-ratio mean, normal 95 % CI",
            self.evaluated,
            se / p if p > 0 else None,
            "; ".join(notes) or None,
        )


def make_method(name: str, dims: int, budget: int, seed: int, **options: Any) -> Method:
    """A method by name (:data:`METHODS`, or an alias such as ``optuna``, ``ce``).

    Raises:
        ConfigError: an unknown method or option.
    """
    key = ALIASES.get(name, name)
    if key == "random":
        return RandomSearch(dims, budget, seed, **options)
    if key == "sobol":
        return SobolDesign(dims, budget, seed, **options)
    if key == "lhs":
        return LatinHypercube(dims, budget, seed, **options)
    if key in ("optuna-tpe", "optuna-cmaes"):
        return OptunaSearch(dims, budget, seed, sampler=key.split("-")[1], **options)
    if key == "local":
        return LocalSearch(dims, budget, seed, **options)
    if key == "cross-entropy":
        return CrossEntropy(dims, budget, seed, **options)
    raise ConfigError(
        f"method={name!r} is unknown; methods: {', '.join(METHODS)} (aliases: "
        f"{', '.join(sorted(ALIASES))})"
    )


def search(
    method: Method,
    evaluate: Callable[[np.ndarray, int], np.ndarray],
    *,
    stop_at_first_violation: bool = False,
    on_batch: Callable[[Method], None] | None = None,
) -> Method:
    """Ask, evaluate and tell until the method's budget is spent.

    Args:
        method: the method.
        evaluate: ``evaluate(u, start_index) -> robustness``; ``u`` is ``(k, dims)`` and
            ``start_index`` the evaluation index of its first row.
        stop_at_first_violation: stop after the batch holding the first robustness below 0.
        on_batch: called after each batch (progress).

    Returns:
        The method, with its history.
    """
    while method.evaluated < method.budget:
        u = method.ask(method.budget - method.evaluated)
        r = np.asarray(evaluate(u, method.evaluated), dtype=float)
        method.tell(u, r)
        if on_batch is not None:
            on_batch(method)
        if stop_at_first_violation and np.any(r < 0):
            break
    return method


def first_violation(robustness: list[float] | np.ndarray) -> int | None:
    """1-based number of evaluations up to the first violation, None when there is none."""
    idx = np.flatnonzero(np.asarray(robustness) < 0)
    return int(idx[0]) + 1 if idx.size else None
