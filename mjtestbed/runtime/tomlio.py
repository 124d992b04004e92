"""TOML in and out: read a file, validate it into a model, write values as TOML literals.

Reading is :mod:`tomllib`'s; every error becomes a :class:`~mjtestbed.errors.ConfigError` that
names the file and, for a validation error, each field. Writing covers what configs, case files
and the mobility table hold (booleans, integers, floats, strings, lists and inline tables);
floats are written with ``repr``, so they read back to the same bits unless rounded on purpose.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from mjtestbed.errors import ConfigError

__all__ = ["read_toml", "toml_key", "toml_value", "validate"]

M = TypeVar("M", bound=BaseModel)

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        ConfigError: the file is missing or not valid TOML.
    """
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {str(p)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {str(p)!r} is not valid TOML: {exc}") from None


def validate(model: type[M], data: dict[str, Any], source: str) -> M:
    """Build ``model`` from ``data``; a validation error becomes one ConfigError line per field."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(x) for x in err['loc']) or '<root>'}: {err['msg']}"
            for err in exc.errors()
        )
        raise ConfigError(f"{source}: {problems}") from None


def toml_key(key: str) -> str:
    """A key as written in TOML: bare when it may be, else quoted."""
    return key if _BARE_KEY.match(key) else json.dumps(key)


def toml_value(v: Any, *, float_digits: int | None = None) -> str:
    """The TOML literal of a JSON-like value.

    Args:
        v: a bool, int, float, str, list/tuple or mapping (an inline table) of those.
        float_digits: round floats to this many decimals (a table meant for reading); None
            writes them exactly (``repr``: they read back to the same bits).

    Raises:
        ConfigError: a value of another type.
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v if float_digits is None else round(v, float_digits))
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x, float_digits=float_digits) for x in v) + "]"
    if isinstance(v, Mapping):
        items = (
            f"{toml_key(k)} = {toml_value(x, float_digits=float_digits)}" for k, x in v.items()
        )
        return "{" + ", ".join(items) + "}"
    raise ConfigError(f"cannot write {type(v).__name__} value {v!r} to TOML")


def deep_merge(base: dict[str, Any], updates: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``updates`` merged in, tables recursively."""
    out = dict(base)
    for key, value in updates.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out
