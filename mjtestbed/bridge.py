"""Every JSON Schema in ``bridge/schemas``: the ICD's datagrams and the lockstep SUT frames."""

from __future__ import annotations

from typing import Any

from mjtestbed.icd import json_schemas
from mjtestbed.sut.wire import lockstep_schemas


def bridge_schemas() -> dict[str, dict[str, Any]]:
    """File name to JSON Schema of every message the testbed exchanges (one file each)."""
    return {**json_schemas(), **lockstep_schemas()}
