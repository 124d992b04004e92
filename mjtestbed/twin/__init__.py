"""Headless 2-D digital twin (paper section 6.1): PNG frames of an episode and what the SUT sees.

Each frame shows the terrain class map over a hillshade, the SUT's viewshed (terrain it cannot
see is shaded), every entity with its heading, status colour and fuel bar, the trajectories so
far, which entities the SUT sees (filled, with a sight line) and which it does not (hollow),
and a header with the tick, the threat level, visibility and the effective sensor range.

Manifests come from a rerun ``.rrd`` recording (``world/manifest``, see
:mod:`mjtestbed.recording.recorder`), a JSONL file (one manifest a line), a live UDP stream
(the ICD's port 3000) or a kernel run. Every manifest is validated against the ICD
(:func:`mjtestbed.icd.parse_manifest`) before anything is drawn; invalid ones are counted with
their reasons in the :class:`TwinReport` and never drawn.

Modules: :mod:`~mjtestbed.twin.terrain` (the map and its hillshade),
:mod:`~mjtestbed.twin.rendering` (frames), :mod:`~mjtestbed.twin.session` (validation,
counting, frame files) and :mod:`~mjtestbed.twin.sources` (recordings, JSONL, UDP, a kernel
run).
"""

from mjtestbed.twin.rendering import STATUS_COLORS, THREAT_COLORS, TwinRenderer
from mjtestbed.twin.session import (
    InvalidManifest,
    TwinReport,
    TwinSession,
    first_valid,
    render_texts,
)
from mjtestbed.twin.sources import (
    manifests_from_jsonl,
    manifests_from_rrd,
    run_config,
    run_udp,
    terrain_from_rrd,
    write_rrd_manifests,
)
from mjtestbed.twin.terrain import CLASS_COLORS, TwinTerrain, hillshade

__all__ = [
    "CLASS_COLORS",
    "STATUS_COLORS",
    "THREAT_COLORS",
    "InvalidManifest",
    "TwinRenderer",
    "TwinReport",
    "TwinSession",
    "TwinTerrain",
    "first_valid",
    "hillshade",
    "manifests_from_jsonl",
    "manifests_from_rrd",
    "render_texts",
    "run_config",
    "run_udp",
    "terrain_from_rrd",
    "write_rrd_manifests",
]
