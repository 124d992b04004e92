"""Options shared by several commands: ``--set dotted.key=value`` config overrides."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterable
from typing import Any

from mjtestbed.errors import ConfigError

SET_HELP = (
    "Config override dotted.key=value, repeatable; the value is read as TOML "
    '(5, 0.4, true, inf, nan, "text", [1, 2]), else as JSON (null, Infinity), else as text.'
)
"""Help text of a ``--set`` option."""


def parse_set_value(raw: str) -> Any:
    """One ``--set`` value: a TOML value, else a JSON value, else the text itself.

    TOML first, so ``inf`` and ``nan`` are floats (and refused by the config's finite-number
    rule with the field's name) rather than the strings ``"inf"``/``"nan"``; JSON second for
    ``null`` (unset an optional field), ``Infinity``, ``NaN`` and JSON objects.
    """
    text = raw.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_set(items: Iterable[str]) -> dict[str, Any]:
    """``["a.b=1", "c=x"]`` -> ``{"a.b": 1, "c": "x"}`` (see :func:`parse_set_value`).

    Raises:
        ConfigError: an item without ``=`` or without a key.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r} must look like dotted.key=value")
        out[key.strip()] = parse_set_value(raw)
    return out
