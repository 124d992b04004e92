"""A manifest as its observers' sensors see it: partial observability for the kernel."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError
from mjtestbed.sensing.los import visible_entities
from mjtestbed.sensing.sensor import SensorParams
from mjtestbed.terrain.heightmap import Heightmap

__all__ = ["observed_manifest"]


def observed_manifest(
    manifest: Any,
    hm: Heightmap,
    observer_id: str | Sequence[str],
    params: SensorParams | None = None,
    *,
    always: tuple[str, ...] = ("GOAL", "WAYPOINT"),
) -> Any:
    """The manifest as the observers' sensors see it: partial observability for the kernel.

    Keeps the observers themselves, the entities whose kind is in ``always`` (mission knowledge
    such as the goal marker), and every other entity :func:`visible_entities` says some
    observer sees at the manifest's visibility: a SUT that commands several units shares what
    each of them sees. The result is validated again like any manifest.

    Args:
        manifest: a :class:`~mjtestbed.icd.ScenarioManifest`.
        hm: the terrain.
        observer_id: the observing entity's id (e.g. the SUT's ``"vehicle-0"``), or several.
        params: the observers' sensor; defaults to :class:`SensorParams`.
        always: entity kinds kept whatever the line of sight.

    Returns:
        A new manifest with the hidden entities removed (the input when all are seen).

    Raises:
        ConfigError: an observer id that no entity has.
    """
    ids = [observer_id] if isinstance(observer_id, str) else list(observer_id)
    ents = manifest.entities
    by_id: dict[str, Any] = {}
    for e in ents:
        by_id.setdefault(e.id, e)
    missing = next((i for i in ids if i not in by_id), None)
    if missing is not None or not ids:
        raise ConfigError(f"observer_id={missing!r} is not an entity of the manifest")
    watchers = set(ids)
    others = [e for e in ents if e.id not in watchers and str(e.kind) not in always]
    if not others:
        return manifest
    targets = np.asarray([e.position_m for e in others], np.float64)
    seen = np.zeros(len(others), bool)
    for i in dict.fromkeys(ids):
        seen |= visible_entities(
            hm, np.asarray(by_id[i].position_m, np.float64), targets, params, manifest.environment
        )
    hidden = {e.id for e, v in zip(others, seen.tolist(), strict=True) if not v}
    if not hidden:
        return manifest
    return manifest.model_copy(update={"entities": [e for e in ents if e.id not in hidden]})
