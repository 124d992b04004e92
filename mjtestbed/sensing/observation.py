"""A manifest as one observer's sensor sees it: partial observability for the kernel."""

from __future__ import annotations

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
    observer_id: str,
    params: SensorParams | None = None,
    *,
    always: tuple[str, ...] = ("GOAL", "WAYPOINT"),
) -> Any:
    """The manifest as the observer's sensors see it: partial observability for the kernel.

    Keeps the observer itself, the entities whose kind is in ``always`` (mission knowledge such
    as the goal marker), and every other entity :func:`visible_entities` says the observer sees
    at the manifest's visibility. The result is validated again like any manifest.

    Args:
        manifest: a :class:`~mjtestbed.icd.ScenarioManifest`.
        hm: the terrain.
        observer_id: the observing entity's id (e.g. the SUT's ``"vehicle-0"``).
        params: the observer's sensor; defaults to :class:`SensorParams`.
        always: entity kinds kept whatever the line of sight.

    Returns:
        A new manifest with the hidden entities removed (the input when all are seen).

    Raises:
        ConfigError: no entity has ``observer_id``.
    """
    ents = manifest.entities
    obs = next((e for e in ents if e.id == observer_id), None)
    if obs is None:
        raise ConfigError(f"observer_id={observer_id!r} is not an entity of the manifest")
    others = [e for e in ents if e.id != observer_id and str(e.kind) not in always]
    if not others:
        return manifest
    seen = visible_entities(
        hm,
        np.asarray(obs.position_m, np.float64),
        np.asarray([e.position_m for e in others], np.float64),
        params,
        manifest.environment,
    )
    hidden = {e.id for e, v in zip(others, seen, strict=True) if not v}
    if not hidden:
        return manifest
    return manifest.model_copy(update={"entities": [e for e in ents if e.id not in hidden]})
