"""Scenario spaces (TOML): named parameters over episode-config keys, and their requirements.

A space maps the unit cube ``[0, 1)^d`` onto parameter values by each parameter's inverse CDF,
so every search method works on the same cube and a uniform point of the cube is a draw from
the space's own (nominal) distribution. A *sample* is (parameter values, episode seed).
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from scipy import special, stats

from mjtestbed.errors import ConfigError
from mjtestbed.paths import data_dir

_FROZEN = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
_RESOLVED_MASS = 1e-6
"""Normal mass inside a truncated normal's bounds above which the plain inverse CDF is exact."""

Value = float | int | str | bool


class Parameter(BaseModel):
    """One searched parameter: an episode-config key, its type and its distribution."""

    model_config = _FROZEN

    name: str = Field(
        pattern=r"^[A-Za-z_][A-Za-z0-9_]*$", description="Parameter name (an identifier)."
    )
    key: str = Field(
        min_length=1,
        description="Episode-config dotted key it sets, as for --set (list items by index: "
        "events.0.tick).",
    )
    type: Literal["float", "int", "choice"] = Field("float", description="Value type.")
    distribution: Literal["uniform", "normal", "categorical"] = Field(
        "uniform", description="Nominal distribution the campaign samples from."
    )
    low: float | None = Field(None, description="Lower bound (uniform; normal truncation), unit.")
    high: float | None = Field(None, description="Upper bound (uniform; normal truncation), unit.")
    mean: float | None = Field(None, description="Mean of a normal distribution, unit.")
    std: float | None = Field(None, gt=0, description="Standard deviation of a normal, unit.")
    choices: tuple[Value, ...] | None = Field(
        None, min_length=1, description="Values of a categorical parameter."
    )
    weights: tuple[float, ...] | None = Field(
        None, description="Probabilities of the choices (default equal), normalised."
    )
    unit: str = Field("", description="Unit of the values, for reports (m, %, deg, ...).")

    @model_validator(mode="after")
    def _fits(self) -> Parameter:
        d, t = self.distribution, self.type
        if t == "choice" and d != "categorical":
            raise ValueError(f"type 'choice' needs distribution 'categorical', not {d!r}")
        if d == "categorical":
            if self.choices is None:
                raise ValueError("distribution 'categorical' needs choices")
            if t == "float" and not all(isinstance(c, int | float) for c in self.choices):
                raise ValueError("type 'float' choices must be numbers")
            if t == "int" and not all(
                isinstance(c, int) and not isinstance(c, bool) for c in self.choices
            ):
                raise ValueError("type 'int' choices must be integers")
            if self.weights is not None:
                if len(self.weights) != len(self.choices):
                    raise ValueError(
                        f"weights has {len(self.weights)} entries for {len(self.choices)} choices"
                    )
                if any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
                    raise ValueError("weights must be >= 0 with a positive sum")
            return self
        if self.choices is not None or self.weights is not None:
            raise ValueError(f"choices/weights apply to categorical parameters, not {d!r}")
        if d == "uniform":
            if self.low is None or self.high is None:
                raise ValueError("distribution 'uniform' needs low and high")
        else:
            if self.mean is None or self.std is None:
                raise ValueError("distribution 'normal' needs mean and std")
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        if not lo < hi:
            raise ValueError(f"empty range: low={self.low} is not below high={self.high}")
        if t == "int" and math.floor(hi) < math.ceil(lo):
            raise ValueError(f"range [{self.low}, {self.high}] holds no integer")
        if d == "normal":
            za, zb = (lo - self.mean) / self.std, (hi - self.mean) / self.std
            probe = [float(stats.truncnorm.ppf(q, za, zb)) for q in (0.25, 0.5, 0.75)]
            if not all(math.isfinite(z) and za <= z <= zb for z in probe) or probe[0] == probe[2]:
                raise ValueError(
                    f"normal(mean={self.mean:g}, std={self.std:g}) has no mass that double "
                    f"precision can sample inside [{self.low}, {self.high}] (the bounds lie "
                    f"{min(abs(za), abs(zb)):.3g} std from the mean): move the mean or widen std"
                )
        return self

    def _normal_ppf(self, u: float) -> float:
        """The truncated normal's inverse CDF at ``u``.

        Inverting the normal CDF between the bounds' CDF values is exact while the mass inside
        the bounds is resolved in double precision (at least 1e-6: the results of every space so
        far). Bounds far in one tail leave both CDF values at 0 or 1 (every sample would be a
        bound), so there scipy's ``truncnorm``, which works in log space, inverts it.
        """
        lo = -math.inf if self.low is None else (self.low - self.mean) / self.std
        hi = math.inf if self.high is None else (self.high - self.mean) / self.std
        a, b = float(special.ndtr(lo)), float(special.ndtr(hi))
        if b - a >= _RESOLVED_MASS:
            z = float(special.ndtri(a + u * (b - a)))
        else:
            z = float(stats.truncnorm.ppf(u, lo, hi))
        return float(
            np.clip(
                self.mean + self.std * z,
                self.low if self.low is not None else -np.inf,
                self.high if self.high is not None else np.inf,
            )
        )

    def extremes(self) -> tuple[Value, ...]:
        """The values at the ends of the range (every choice of a categorical)."""
        if self.distribution == "categorical":
            return tuple(self.choices)
        lo = self.value(0.0) if self.low is None else self.low
        hi = self.value(np.nextafter(1.0, 0.0)) if self.high is None else self.high
        if self.type == "int":
            return (math.ceil(lo), math.floor(hi))
        return (float(lo), float(hi))

    def value(self, u: float) -> Value:
        """The value at cube coordinate ``u`` in [0, 1) (the inverse CDF of the distribution)."""
        u = min(max(float(u), 0.0), np.nextafter(1.0, 0.0))
        if self.distribution == "categorical":
            w = np.ones(len(self.choices)) if self.weights is None else np.array(self.weights)
            cdf = np.cumsum(w) / w.sum()
            return self.choices[min(int(np.searchsorted(cdf, u, side="right")), len(cdf) - 1)]
        if self.distribution == "uniform":
            if self.type == "int":
                lo, hi = math.ceil(self.low), math.floor(self.high)
                return int(min(lo + math.floor(u * (hi - lo + 1)), hi))
            return float(self.low + u * (self.high - self.low))
        x = self._normal_ppf(u)
        if self.type == "int":
            a = -math.inf if self.low is None else math.ceil(self.low)
            b = math.inf if self.high is None else math.floor(self.high)
            return int(min(max(round(x), a), b))
        return x


class Requirement(BaseModel):
    """One STL requirement over the per-tick signals (time bounds in ticks)."""

    model_config = _FROZEN

    name: str = Field(min_length=1, description="Short name used in reports.")
    formula: str = Field(min_length=1, description="STL formula (rtamt syntax).")


class ScenarioSpace(BaseModel):
    """A campaign's search space: base episode, fixed overrides, parameters, requirements."""

    model_config = _FROZEN

    name: str = Field(min_length=1, description="Space name.")
    description: str = Field("", description="What the space stresses.")
    base: str | None = Field(
        None, description="Base episode TOML, relative to the space file (default: shipped)."
    )
    sut: str | None = Field(None, description="Default SUT (the CLI's --sut overrides it).")
    physics: Literal["mujoco", "kinematic", "warp"] | None = Field(
        None, description="Default physics backend (the CLI's --physics overrides it)."
    )
    episode_seed: int | None = Field(
        None,
        ge=0,
        description="Fixed episode seed for every sample (robustness then depends on the "
        "parameters alone); None draws one seed per sample from the campaign seed.",
    )
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="Fixed dotted-key overrides applied before parameters."
    )
    parameters: tuple[Parameter, ...] = Field(min_length=1, description="Searched parameters.")
    requirements: tuple[Requirement, ...] = Field(
        (), description="STL requirements; a case's robustness is their minimum."
    )

    @model_validator(mode="after")
    def _unique(self) -> ScenarioSpace:
        for what, names in (
            ("parameter", [p.name for p in self.parameters]),
            ("parameter key", [p.key for p in self.parameters]),
            ("requirement", [r.name for r in self.requirements]),
        ):
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"{what} {dup[0]!r} appears twice")
        return self

    @property
    def dims(self) -> int:
        """Number of parameters (the cube's dimension)."""
        return len(self.parameters)

    def values(self, u: Sequence[float]) -> dict[str, Value]:
        """Parameter values at a cube point ``u`` (``(dims,)``), by parameter name."""
        return {p.name: p.value(x) for p, x in zip(self.parameters, u, strict=True)}

    def overrides_for(self, values: Mapping[str, Value]) -> dict[str, Any]:
        """The dotted-key overrides of one sample: the fixed ones, then the parameters'."""
        out = dict(self.overrides)
        out.update({p.key: values[p.name] for p in self.parameters})
        return out


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` (``a.b.c``, list items by index ``events.0.tick``) in nested ``data``.

    Unlike ``EpisodeConfig.override`` this reaches into lists, so a space can vary one
    scripted event; missing tables are created and left for validation to refuse.

    Raises:
        ConfigError: a part that is neither a table nor a valid list index.
    """
    node: Any = data
    parts = key.split(".")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError(
                    f"key {key!r}: {part!r} is not an index of a {len(node)}-item list"
                )
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"key {key!r}: {parts[i - 1]!r} is not a table")
        if last:
            node[part] = value
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]


def episode_dict(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The validated episode config dict of ``base`` with dotted ``overrides`` applied.

    Raises:
        ConfigError: an unknown key or an invalid value, naming the episode field.
    """
    from mjtestbed.kernel.config import parse_config

    data = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        set_dotted(data, key, copy.deepcopy(value))  # later keys may reach into this value
    return parse_config(data, source="scenario").model_dump(mode="json")


def _format(exc: ValidationError) -> str:
    parts = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        got = e.get("input")
        detail = "" if isinstance(got, Mapping) or e["type"] == "missing" else f" (got {got!r})"
        parts.append(f"{loc}: {msg}{detail}" if loc else msg)
    return "; ".join(parts)


def shipped_spaces_dir() -> Path:
    """``experiments/spaces/`` of the installed package."""
    return data_dir("experiments") / "spaces"


def resolve_space_path(path: str | Path) -> Path:
    """A space file path, or the name of a shipped space (``supply_run``)."""
    p = Path(path)
    if p.is_file():
        return p
    shipped = shipped_spaces_dir() / f"{p.stem}.toml"
    if p.suffix in ("", ".toml") and len(p.parts) == 1 and shipped.is_file():
        return shipped
    raise ConfigError(f"space file {str(path)!r} does not exist")


def parse_space(data: Mapping[str, Any], *, source: str = "space") -> ScenarioSpace:
    """Validate a mapping (parsed TOML) into a :class:`ScenarioSpace`.

    Raises:
        ConfigError: naming each bad field (``parameters.1.high: ...``) and its rule.
    """
    try:
        return ScenarioSpace.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_format(exc)}") from None


def load_space(path: str | Path) -> tuple[ScenarioSpace, Path]:
    """Load a space file (or a shipped space by name).

    Returns:
        The space and its resolved path (``base`` is relative to it).

    Raises:
        ConfigError: missing file, bad TOML or an invalid field.
    """
    p = resolve_space_path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"space file {p} is not valid TOML: {exc}") from None
    data.setdefault("name", p.stem)
    return parse_space(data, source=str(p)), p


def base_episode(space: ScenarioSpace, space_path: Path | None) -> dict[str, Any]:
    """The space's base episode config as a JSON-ready dict (validated).

    Raises:
        ConfigError: a missing or invalid base file.
    """
    from mjtestbed.kernel.config import load_config

    path = None
    if space.base is not None:
        path = Path(space.base)
        if not path.is_absolute() and space_path is not None:
            path = space_path.parent / path
        if not path.is_file():
            path = data_dir("experiments") / space.base
    return load_config(path).model_dump(mode="json")


def check_space(space: ScenarioSpace, base: Mapping[str, Any]) -> None:
    """Refuse parameters whose key or extreme values the episode config does not accept.

    Raises:
        ConfigError: naming the parameter, its key and the episode field's rule.
    """
    try:
        episode_dict(base, space.overrides)
    except ConfigError as exc:
        raise ConfigError(f"overrides: {exc}") from None
    for i, p in enumerate(space.parameters):
        for value in p.extremes():
            try:
                episode_dict(base, {**space.overrides, p.key: value})
            except ConfigError as exc:
                raise ConfigError(
                    f"parameters.{i} ({p.name!r}): key {p.key!r} = {value!r} is refused by "
                    f"the episode config: {exc}"
                ) from None
