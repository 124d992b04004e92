"""The seeded set-up of a supply run: terrain, its analysis, start and goal, random streams."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError, SamplingError
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.terrain.analysis import TerrainAnalysis
from mjtestbed.terrain.heightmap import Heightmap
from mjtestbed.terrain.mobility import mobility_analysis

STREAMS = ("terrain", "sampling", "service", "events")
"""Purposes that get their own child of the episode's ``SeedSequence``, in spawn order."""


@dataclass(frozen=True)
class SeedStreams:
    """One independent ``SeedSequence`` child per purpose, spawned from the episode seed."""

    seed: int
    terrain: np.random.SeedSequence
    sampling: np.random.SeedSequence
    service: np.random.SeedSequence
    events: np.random.SeedSequence

    @classmethod
    def from_seed(cls, seed: int) -> SeedStreams:
        """Spawn the streams of ``seed`` (>= 0)."""
        if int(seed) < 0:
            raise ConfigError(f"seed={seed} is below 0")
        children = np.random.SeedSequence(int(seed)).spawn(len(STREAMS))
        return cls(int(seed), *children)

    def terrain_seed(self) -> int:
        """An integer seed for terrain generators derived from the terrain stream."""
        return int(self.terrain.generate_state(1, np.uint32)[0])


@dataclass(frozen=True, eq=False)
class Scenario:
    """A supply run's fixed set-up.

    Attributes:
        heightmap: the terrain.
        analysis: slope and classes of ``heightmap``.
        start_xy: world start (x, y) on a MOBILITY_CORRIDOR cell, m.
        start_yaw_rad: initial heading (toward the goal), rad.
        goal_xy: world goal (x, y) on KEY_TERRAIN in the start's component, m.
        streams: the seed streams.
        terrain_seed: the seed the terrain generator got (None for a file).
        base_analysis: the slope-only analysis under a soil layer's classes (None without
            soil: ``analysis`` is slope-only); weather rebuilds the soil classes from it.
    """

    heightmap: Heightmap
    analysis: TerrainAnalysis
    start_xy: tuple[float, float]
    start_yaw_rad: float
    goal_xy: tuple[float, float]
    streams: SeedStreams
    terrain_seed: int | None
    base_analysis: TerrainAnalysis | None = None

    @property
    def straight_distance_m(self) -> float:
        """Straight-line start-goal distance, m."""
        return math.dist(self.start_xy, self.goal_xy)


def load_terrain(config: EpisodeConfig, streams: SeedStreams) -> tuple[Heightmap, int | None]:
    """The episode's heightmap and the seed used to make it (None for a file)."""
    t = config.terrain
    seed = t.seed if t.seed is not None else streams.terrain_seed()
    if t.file is not None:
        from mjtestbed.terrain.ao import read_area

        hm = read_area(
            Path(t.file),
            bbox=t.bbox,
            bbox_crs=t.bbox_crs,
            window=t.window,
            resample_m=t.resample_m,
            max_memory_mb=t.max_memory_mb,
        )
        seed = None
    else:
        from mjtestbed.terrain.presets import generate, load_preset_config

        preset = t.procedural if t.procedural is not None else load_preset_config(t.preset)
        hm = generate(preset, seed=seed, size=t.size)
    if t.size is not None and t.file is not None:
        rows, cols = hm.shape
        n_r, n_c = min(rows, t.size), min(cols, t.size)
        hm = hm.window((rows - n_r) // 2, (cols - n_c) // 2, n_r, n_c)
    return hm, seed


def build_scenario(config: EpisodeConfig, seed: int) -> Scenario:
    """Terrain, analysis, start and goal of an episode; deterministic in (config, seed).

    Raises:
        ConfigError: bad seed or terrain source.
        SamplingError: no start/goal pair satisfies the mission's distance and clearance.
    """
    from mjtestbed.terrain.sampling import TerrainSampler

    streams = SeedStreams.from_seed(seed)
    hm, terrain_seed = load_terrain(config, streams)
    analysis = mobility_analysis(
        hm, config.terrain.slope_max_deg, config.terrain.key_percentile, config.terrain.mobility
    )
    base = None
    soil = config.terrain.soil
    if soil is not None and soil.active:  # soil- and moisture-aware classes for every layer
        from mjtestbed.terrain.soil.spec import dem_label, soil_analysis

        soil_seed = terrain_seed if terrain_seed is not None else seed
        base = analysis
        analysis = soil_analysis(analysis, soil, soil_seed, dem_name=dem_label(config.terrain.file))
    sampler = TerrainSampler(hm, analysis, clearance_m=config.mission.clearance_m)
    try:
        start, goal = sampler.start_goal(
            np.random.default_rng(streams.sampling),
            start_classes=(TerrainClass.MOBILITY_CORRIDOR,),
            goal_classes=(TerrainClass.KEY_TERRAIN,),
            min_distance_m=config.mission.min_distance_m,
        )
    except SamplingError as exc:
        if config.terrain.file is None:
            raise
        from mjtestbed.terrain.ao import largest_component_span_m

        span = largest_component_span_m(sampler.component_labels, hm.cell_size_m)
        raise SamplingError(
            f"the AO of terrain.file has no traversable component large enough for the mission: "
            f"its largest spans {span:.0f} m across (clearance_m={config.mission.clearance_m:g}),"
            f" mission.min_distance_m={config.mission.min_distance_m:g}; choose another "
            f"terrain.bbox or a shorter mission ({exc})"
        ) from exc
    yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    return Scenario(hm, analysis, start, yaw, goal, streams, terrain_seed, base)
