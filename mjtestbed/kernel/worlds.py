"""Many supply-run episodes ticked together: ``W`` kernel worlds on one tick.

:class:`Worlds` holds one :class:`~mjtestbed.kernel.kernel.EnvironmentLogicKernel` per
episode and advances them with :func:`~mjtestbed.kernel.kernel.tick_worlds`, the same tick a
single episode runs: world ``w`` of a batch is the same computation as world ``w`` run alone,
whatever else is in the batch. Anything one episode can hold (convoys, events, external SUTs,
partial observability) a world of a batch holds too. The physics is each world's own backend,
or one :class:`~mjtestbed.kernel.warp_backend.WarpWorlds` for all worlds with
``physics="warp"`` (each world on its own map).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any

from mjtestbed.errors import ConfigError
from mjtestbed.kernel.config import EpisodeConfig
from mjtestbed.kernel.episode import EpisodeSummary, summarise
from mjtestbed.kernel.kernel import EnvironmentLogicKernel, reset_worlds, tick_worlds
from mjtestbed.kernel.scenario import Scenario, build_scenario
from mjtestbed.sut.protocol import Sut

PHYSICS = ("kinematic", "mujoco", "warp")


class Worlds:
    """``W`` supply-run episodes ticked together.

    Args:
        configs: one episode config per world (or one for all).
        seeds: one episode seed per world.
        physics: ``"kinematic"``, ``"mujoco"``, ``"warp"`` (one MuJoCo Warp batch for all
            worlds) or None (each config's ``backend``).
        device: the Warp device (``cpu``, ``cuda``, None: cuda when present).
        scenarios: prebuilt scenarios (default: :func:`build_scenario` per world; worlds with
            the same terrain, mission and seed share one, and so one map in a Warp batch).
        suts: per world, a SUT instance (an external one over lockstep included), a built-in
            name, or None (the config's ``sut``).

    Raises:
        ConfigError: no seed, as many configs as seeds missing, or an unknown physics name.
    """

    def __init__(
        self,
        configs: EpisodeConfig | Sequence[EpisodeConfig],
        seeds: Sequence[int],
        *,
        physics: str | None = None,
        device: str | None = None,
        scenarios: Sequence[Scenario] | None = None,
        suts: Sequence[Sut | str | None] | None = None,
    ) -> None:
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise ConfigError("a batch needs at least one episode")
        configs = [configs] * len(seeds) if isinstance(configs, EpisodeConfig) else list(configs)
        if len(configs) != len(seeds):
            raise ConfigError(f"got {len(configs)} configs for {len(seeds)} seeds")
        if physics is not None:
            if physics not in PHYSICS:
                raise ConfigError(f"physics={physics!r} is unknown; choose {', '.join(PHYSICS)}")
            configs = [
                c if c.backend == physics else c.override({"backend": physics}) for c in configs
            ]
        suts = [None] * len(seeds) if suts is None else list(suts)
        if len(suts) != len(seeds):
            raise ConfigError(f"got {len(suts)} SUTs for {len(seeds)} seeds")
        self.configs, self.seeds, self.nworld = configs, seeds, len(seeds)
        scs = list(scenarios) if scenarios is not None else shared_scenarios(configs, seeds)
        self.scenarios = scs
        # Warp worlds share one backend (a slot each); the others build their own.
        warp = [i for i, c in enumerate(configs) if c.backend == "warp"]
        slot = {i: j for j, i in enumerate(warp)}
        shared = None
        if warp:
            from mjtestbed.kernel.warp_backend import WarpWorlds

            shared = WarpWorlds.from_configs(
                [configs[i] for i in warp], [scs[i] for i in warp], device=device
            )
        self.worlds = [
            EnvironmentLogicKernel(
                c,
                s,
                scenario=sc,
                backend=shared if i in slot else None,
                backend_slot=slot.get(i, 0),
            )
            for i, (c, s, sc) in enumerate(zip(configs, seeds, scs, strict=True))
        ]
        self.tick = 0
        self._reset = False

    def reset(self) -> None:
        """Place every world's vehicles and plan every route (tick 0)."""
        reset_worlds(self.worlds)
        self.tick = 0
        self._reset = True

    @property
    def done(self) -> bool:
        """True once every world has an outcome."""
        return all(w.done for w in self.worlds)

    @property
    def running(self) -> list[bool]:
        """Per world: True while its episode has no outcome."""
        return [not w.done for w in self.worlds]

    def step(self) -> None:
        """Advance every world that has no outcome yet by one tick."""
        if not self._reset:
            self.reset()
        tick_worlds(self.worlds)
        self.tick += 1

    def run(self, progress: Callable[[Worlds], None] | None = None) -> list[EpisodeSummary]:
        """Tick until every world has an outcome; the summaries in world order (the worlds
        stay open: :meth:`close` releases them)."""
        if not self._reset:
            self.reset()
        while not self.done:
            self.step()
            if progress is not None:
                progress(self)
        return [summarise(w) for w in self.worlds]

    def close(self) -> None:
        """Release every world's backend."""
        for w in self.worlds:
            w.close()


def shared_scenarios(configs: Sequence[EpisodeConfig], seeds: Sequence[int]) -> list[Scenario]:
    """One scenario per world; the same (terrain, mission, seed) shares one object."""
    cache: dict[tuple[str, int], Scenario] = {}
    out = []
    for c, s in zip(configs, seeds, strict=True):
        key = (
            json.dumps(
                [c.terrain.model_dump(mode="json"), c.mission.model_dump(mode="json")],
                sort_keys=True,
            ),
            s,
        )
        if key not in cache:
            cache[key] = build_scenario(c, s)
        out.append(cache[key])
    return out


def run_batch(
    configs: EpisodeConfig | Sequence[EpisodeConfig],
    seeds: Sequence[int],
    *,
    physics: str | None = None,
    device: str | None = None,
) -> list[dict[str, Any]]:
    """Run a batch of episodes; one summary dict (plus ``service_sequence``) per seed."""
    batch = Worlds(configs, seeds, physics=physics, device=device)
    try:
        summaries = batch.run()
    finally:
        batch.close()
    return [
        {**s.to_dict(), "service_sequence": w.service_sequence()}
        for s, w in zip(summaries, batch.worlds, strict=True)
    ]
