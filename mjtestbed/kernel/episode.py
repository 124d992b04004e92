"""Headless supply-run episodes: ``run_episode(config, seed) -> EpisodeSummary``.

``run_episode`` is a plain module-level function of picklable arguments, so a process pool
(or Ray) can call it directly; :func:`episode_task` is the ``(params, seed) -> dict`` form the
experiment runner expects.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from mjtestbed.enums import EpisodeOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.kernel.config import EpisodeConfig, as_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel, TickRecord
from mjtestbed.sut.protocol import Sut
from mjtestbed.sut.remote import SutLink, worker_sut


class ServiceCounts(BaseModel):
    """Resupply trial outcomes of the SUT's vehicle."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    success: int = Field(0, ge=0, description="SUCCESS outcomes (refilled at once).")
    denial: int = Field(0, ge=0, description="DENIAL outcomes (nothing delivered).")
    latency: int = Field(0, ge=0, description="LATENCY outcomes (delivered δ ticks later).")


class VehicleSummary(BaseModel):
    """One unit of a fleet: how it fared (``episode run --json`` lists them under vehicles)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: str = Field(description="Unit id (the manifest entity id).")
    role: str = Field(description="manoeuvre or follower.")
    platform: str | None = Field(description="Powertrain profile.")
    outcome: EpisodeOutcome | None = Field(description="The unit's outcome.")
    reason: str = Field(description="Why the unit's run ended, in words.")
    ticks: int | None = Field(description="Tick of the unit's outcome.")
    fuel_on_arrival_pct: float | None = Field(description="Fuel at its goal, % (if it arrived).")
    final_fuel_pct: float = Field(description="Fuel at the end of the episode, %.")
    distance_m: float = Field(ge=0, description="Distance driven until its outcome, m.")
    service: ServiceCounts = Field(description="Its resupply outcome counts.")
    hull_collisions: int = Field(ge=0, description="Hull collision onsets.")
    mean_slip: float = Field(ge=0, description="Mean track slip ratio (0..1).")
    burn_total_pct: float = Field(ge=0, description="Sum of its per-tick fuel burns, %.")
    refill_total_pct: float = Field(ge=0, description="Sum of fuel delivered to it, %.")
    start_xy: tuple[float, float] = Field(description="Spawn (x, y), m.")
    goal_xy: tuple[float, float] = Field(description="Goal (x, y), m.")
    exposure_s: float | None = Field(
        None,
        ge=0,
        description="Time a threat saw it (line of sight within its radius), s; rendezvous "
        "episodes only.",
    )


class EpisodeSummary(BaseModel):
    """The result of one supply run (``mjtestbed episode run --json`` prints it).

    Holds no wall-clock figure, so the same (config, seed) gives the same summary everywhere.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    outcome: EpisodeOutcome = Field(
        description="COMPLETED, STARVED, IMMOBILIZED, TIMEOUT or SUT_FAULT."
    )
    reason: str = Field(description="Why the episode ended, in words.")
    ticks: int = Field(ge=0, description="Ticks run (time to outcome), ticks.")
    sim_time_s: float = Field(ge=0, description="Simulated time, s.")
    fuel_on_arrival_pct: float | None = Field(
        description="Fuel when the goal was reached, % (None unless COMPLETED)."
    )
    final_fuel_pct: float = Field(description="Fuel at the end, %.")
    distance_m: float = Field(ge=0, description="Distance driven by the SUT's vehicle, m.")
    straight_distance_m: float = Field(ge=0, description="Straight start-goal distance, m.")
    service: ServiceCounts = Field(description="Resupply outcome counts.")
    sut_fault: str | None = Field(
        None,
        description="Kind of SUT fault (deadline, disconnected, exited, connect_timeout, "
        "start_timeout, wrong_tick, malformed, invalid, protocol); None unless SUT_FAULT.",
    )
    hull_collisions: int = Field(ge=0, description="Hull collision onsets (contact starts).")
    mean_slip: float = Field(ge=0, description="Mean track slip ratio over the episode (0..1).")
    burn_total_pct: float = Field(ge=0, description="Sum of per-tick fuel burns, %.")
    refill_total_pct: float = Field(ge=0, description="Sum of fuel delivered by resupply, %.")
    seed: int = Field(ge=0, description="Episode seed.")
    config_hash: str = Field(description="SHA-256 prefix of the canonical config JSON.")
    sut: str = Field(description="SUT name.")
    backend: str = Field(description="Physics backend.")
    scenario_id: str = Field(description="Scenario id.")
    start_xy: tuple[float, float] = Field(description="Start (x, y), m.")
    goal_xy: tuple[float, float] = Field(description="Goal (x, y), m.")
    terrain_seed: int | None = Field(description="Seed the terrain was generated with.")
    vehicles: tuple[VehicleSummary, ...] | None = Field(
        None,
        description="A fleet's units, each with its own outcome (None: one vehicle; the "
        "fields above are then its figures, and for a fleet the first unit's, with the "
        "outcome and reason of the mission rule).",
    )
    fuel_balance: dict[str, float] | None = Field(
        None,
        description="resupply.model = rendezvous: the fuel ledger in % of a tank (start_pct, "
        "burnt_pct, transferred_pct, lost_pct, end_pct, residual_pct = start - burnt - lost - "
        "end, zero up to rounding): nothing is created; None under the paper's trial.",
    )
    depots: dict[str, float] | None = Field(
        None, description="resupply.model = rendezvous: each depot's stock at the end, %."
    )
    rendezvous_waits_s: tuple[float, ...] | None = Field(
        None,
        description="resupply.model = rendezvous: each served request's wait, from the "
        "request to the start of its transfer, s, in the order the transfers began.",
    )
    logistics_orders: dict[str, Any] | None = Field(
        None,
        description="resupply.model = rendezvous: the logistics planner's orders (orders), "
        "the refused ones (refused) and those by op (refused_by_op).",
    )
    weather: dict[str, Any] | None = Field(
        None,
        description="[weather]: the moisture updates, rain (mm), terrain revision, NO_GO share "
        "and mean wetness at the start and end, and each reclassification (tick, revision, "
        "changed_cells, no_go_fraction); None (and left out of to_dict) without weather.",
    )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (enums as strings); ``weather`` only in episodes with weather."""
        out = self.model_dump(mode="json")
        if out["weather"] is None:
            del out["weather"]
        return out


def summarise(kernel: EnvironmentLogicKernel) -> EpisodeSummary:
    """The summary of a finished (or stopped) kernel run."""
    f = kernel.summary_fields()
    sc = kernel.scenario
    return EpisodeSummary(
        outcome=kernel.outcome or EpisodeOutcome.TIMEOUT,
        reason=f["reason"] or "stopped",
        ticks=f["ticks"],
        sim_time_s=kernel.tick * kernel.dt_s,
        fuel_on_arrival_pct=f["fuel_on_arrival_pct"],
        final_fuel_pct=f["final_fuel_pct"],
        distance_m=f["distance_m"],
        straight_distance_m=sc.straight_distance_m,
        service=ServiceCounts(**f["service"]),
        sut_fault=f["sut_fault"],
        hull_collisions=f["hull_collisions"],
        mean_slip=f["mean_slip"],
        burn_total_pct=kernel.burn_total_pct,
        refill_total_pct=kernel.refill_total_pct,
        seed=kernel.seed,
        config_hash=kernel.config.config_hash(),
        sut=kernel.sut_name,
        backend=kernel.backend.name,
        scenario_id=kernel.config.scenario_id,
        start_xy=sc.start_xy,
        goal_xy=sc.goal_xy,
        terrain_seed=sc.terrain_seed,
        vehicles=f["vehicles"],
        fuel_balance=f["fuel_balance"],
        depots=f["depots"],
        rendezvous_waits_s=f["rendezvous_waits_s"],
        logistics_orders=f["logistics_orders"],
        weather=f["weather"],
    )


def run_episode(
    config: EpisodeConfig | Mapping[str, Any] | str | Path | None,
    seed: int,
    *,
    sut: Sut | str | None = None,
    sut_link: SutLink | Mapping[str, Any] | None = None,
    backend: str | None = None,
    record: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    on_tick: Callable[[TickRecord], None] | None = None,
) -> EpisodeSummary:
    """Run one supply-run episode headless, as fast as the backend allows.

    Args:
        config: an :class:`EpisodeConfig`, a mapping, a TOML path, or None (shipped default).
        seed: episode seed (>= 0); terrain, start/goal, service trials and events derive from it.
        sut: SUT instance or built-in name (overrides ``config.sut``).
        sut_link: drive an external SUT process over the lockstep protocol instead (a
            :class:`~mjtestbed.sut.remote.SutLink` or its dict); this process keeps one link
            (and one launched SUT) per distinct link for all its episodes. Its faults end the
            episode with ``SUT_FAULT``.
        backend: ``"mujoco"`` or ``"kinematic"`` (overrides ``config.backend``).
        record: write a rerun ``.rrd`` recording here.
        overrides: dotted-key config updates, e.g. ``{"logistics.interdiction_rate": 0.4}``.
        on_tick: called with every tick's :class:`TickRecord` (after the manifest is built).

    Returns:
        The :class:`EpisodeSummary` (picklable; ``.to_dict()`` for JSON).
    """
    cfg = as_config(config)
    if sut_link is not None:
        if sut is not None:
            raise ConfigError("give either sut or sut_link, not both")
        sut = worker_sut(sut_link if isinstance(sut_link, SutLink) else SutLink(**sut_link))
    updates = dict(overrides or {})
    if isinstance(sut, str):
        updates["sut"] = sut
    if backend is not None:
        updates["backend"] = backend
    if updates:
        cfg = cfg.override(updates)
    kernel = EnvironmentLogicKernel(cfg, seed, sut=None if isinstance(sut, str) else sut)
    recorder = None
    try:
        kernel.reset()
        if record is not None:
            from mjtestbed.kernel.record import open_recorder

            recorder = open_recorder(kernel, record)
        while not kernel.done:
            rec = kernel.step()
            if recorder is not None:
                recorder.log_tick(rec)
            if on_tick is not None:
                on_tick(rec)
        summary = summarise(kernel)
        finish = getattr(kernel.sut, "finish", None)
        if finish is not None:
            finish(summary.to_dict())
        if recorder is not None:
            recorder.log_summary(summary.to_dict())
        return summary
    finally:
        if recorder is not None:
            recorder.close()
        kernel.close()


def episode_task(params: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """Runner task form: ``params = {"episode": config dict | path | None, "overrides": {...}}``.

    An optional ``params["sut_link"]`` (a :class:`SutLink` dict) drives an external SUT.

    Returns:
        ``run_episode(...).to_dict()``.
    """
    return run_episode(
        params.get("episode"),
        seed,
        overrides=params.get("overrides"),
        sut_link=params.get("sut_link"),
    ).to_dict()
