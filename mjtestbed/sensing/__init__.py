"""Line of sight over a Heightmap: entity-to-entity visibility, viewsheds and what a sensor
observes of a manifest.

Model (every function):

* Heights are above ground level (AGL): a sensor sits ``sensor_height_m`` above the bilinear
  terrain under the observer's ``(x, y)``, and a target is seen when the point
  ``target_height_m`` above the terrain under it is. The entity's own ``z`` is ignored, so a
  vehicle's body offset or physics jitter never changes what is visible.
* The effective range is ``min(max_range_m, visibility_m)``, ``visibility_m`` from the
  manifest's ``EnvironmentState`` (fog, night). Nothing farther is seen.
* A sight line is clear when no terrain sample between its ends rises above it (grazing counts
  as clear). Nodata cells hold their nearest valid neighbour's height (see
  :class:`~mjtestbed.terrain.heightmap.Heightmap`); in a viewshed they are never visible. The
  Earth's curvature is ignored (8 cm at 1 km).

Modules: :mod:`~mjtestbed.sensing.sensor` (the sensor and its effective range),
:mod:`~mjtestbed.sensing.los` (entity to entity), :mod:`~mjtestbed.sensing.viewshed`,
:mod:`~mjtestbed.sensing.observation` (a manifest as the observer sees it), and the shared
:mod:`~mjtestbed.sensing.grid` and numba :mod:`~mjtestbed.sensing.kernels` internals.
"""

from mjtestbed.sensing.los import los_reference, visibility_matrix, visible_entities
from mjtestbed.sensing.observation import observed_manifest
from mjtestbed.sensing.sensor import SensorParams, effective_range_m
from mjtestbed.sensing.viewshed import viewshed, viewshed_reference

__all__ = [
    "SensorParams",
    "effective_range_m",
    "los_reference",
    "observed_manifest",
    "viewshed",
    "viewshed_reference",
    "visibility_matrix",
    "visible_entities",
]
