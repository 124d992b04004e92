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


SUT_CMD_HELP = (
    'Launch an external SUT per worker: "COMMAND {endpoint}" (no shell; {endpoint} is replaced '
    "by the ZeroMQ endpoint it must connect to). It drives every episode in lockstep."
)
SUT_ENDPOINT_HELP = (
    "Bind this ZeroMQ endpoint (e.g. tcp://127.0.0.1:5600) and wait for an already-running "
    "external SUT to connect (one worker)."
)
SUT_DEADLINE_HELP = "Wall-clock seconds an external SUT may take per command."
SUT_CONNECT_HELP = "Seconds to wait for an external SUT to connect."


def sut_link_of(
    sut_cmd: str | None,
    sut_endpoint: str | None,
    deadline_s: float,
    connect_timeout_s: float,
    *,
    sut: str | None = None,
) -> Any:
    """The :class:`~mjtestbed.sut.remote.SutLink` of the external-SUT flags (None without them).

    Raises:
        ConfigError: ``--sut`` with an external SUT, or a bad flag value (named).
    """
    if sut_cmd is None and sut_endpoint is None:
        return None
    if sut is not None:
        raise ConfigError(
            "--sut names a built-in planner; with --sut-cmd/--sut-endpoint the external SUT "
            "drives the vehicle instead, so give one or the other"
        )
    from mjtestbed.sut.remote import SutLink

    return SutLink(
        cmd=sut_cmd,
        endpoint=sut_endpoint,
        deadline_s=deadline_s,
        connect_timeout_s=connect_timeout_s,
    )
