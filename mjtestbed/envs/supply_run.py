"""``SupplyRunEnv``: the supply run as a Gymnasium environment (the agent is the SUT)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mjtestbed.enums import EpisodeOutcome, OperationalStatus
from mjtestbed.errors import SamplingError
from mjtestbed.kernel.config import EpisodeConfig, as_config
from mjtestbed.kernel.kernel import EnvironmentLogicKernel
from mjtestbed.sut.protocol import Command, MissionContext

TRACK_GAUGE_M = 2.2
"""Skid-steer gauge used to turn track speeds into a yaw rate, m."""
LOOKAHEAD_M = (3.0, 6.0, 12.0)
"""Distances ahead of the vehicle at which the observation samples the slope, m."""

OBS_NAMES = (
    "goal_forward",
    "goal_left",
    "goal_distance",
    "speed",
    "fuel",
    "resupplying",
    "slope_under",
    "slope_ahead_3m",
    "slope_ahead_6m",
    "slope_ahead_12m",
    "pitch",
    "roll",
)
"""Observation components, in order (see :class:`SupplyRunEnv`)."""


class _AgentSut:
    """Passes the agent's latest action to the kernel as the SUT's command."""

    name = "agent"

    def __init__(self) -> None:
        self.command = Command()

    def reset(self, context: MissionContext) -> None:
        self.command = Command()

    def observe(self, manifest: Any, telemetry: Any) -> Command:
        return self.command


RESET_DRAWS = 32
"""Episode seeds that :meth:`SupplyRunEnv.reset` draws at most to find a start and goal."""


class SupplyRunEnv(gym.Env):
    """Drive a tracked vehicle from a corridor start to key terrain on a limited fuel tank.

    Action ``Box(3)`` float32 in ``[-1, 1]``: ``[left_track, right_track, resupply]``; tracks are
    fractions of ``v_max`` (skid steering: forward = mean, yaw rate = difference / 2.2 m) and
    ``resupply > 0`` asks for a resupply this tick.

    Observation ``Box(12)`` float32 (``OBS_NAMES``): the goal vector in the body frame (forward,
    left) and its distance, divided by the map diagonal; speed / v_max; fuel share (0-1); 1 while
    a resupply is pending; the slope under the vehicle and 3, 6 and 12 m ahead along the heading,
    pitch and roll, all in degrees / 90.

    Reward per tick: metres of progress toward the goal / 10, minus the fuel burnt (% / 10);
    +10 on arrival, -10 when starved or immobilised. ``terminated`` on COMPLETED, STARVED or
    IMMOBILIZED; ``truncated`` at the mission's ``max_ticks``.

    ``reset`` draws the episode seed from the environment's generator; a seed whose terrain
    admits no start and goal (``SamplingError``) is passed over for the next draw, up to
    ``RESET_DRAWS`` of them, so a seeded reset is reproducible and an unseeded one never fails
    on an unlucky map. ``info["episode_seed"]`` is the seed the episode runs.

    Args:
        config: episode config (model, mapping, TOML path or None for the shipped default).
        backend: ``"kinematic"`` (default: fast) or ``"mujoco"`` (the reference physics).
        overrides: dotted-key config overrides.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - gymnasium's convention

    def __init__(
        self,
        config: EpisodeConfig | dict | str | Path | None = None,
        backend: str = "kinematic",
        overrides: dict[str, Any] | None = None,
    ) -> None:
        cfg = as_config(config)
        updates = {"backend": backend, "entities": 1, **(overrides or {})}
        self.config = cfg.override(updates)
        v = float(self.config.vehicle.max_speed_mps)
        self.v_max = v
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Box(-2.0, 2.0, shape=(len(OBS_NAMES),), dtype=np.float32)
        self.kernel: EnvironmentLogicKernel | None = None
        self._agent = _AgentSut()
        self._dist = 0.0

    # ------------------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if self.kernel is not None:
            self.kernel.close()
            self.kernel = None
        for draw in range(RESET_DRAWS):
            episode_seed = int(self.np_random.integers(0, 2**31 - 1))
            try:
                self.kernel = EnvironmentLogicKernel(self.config, episode_seed, sut=self._agent)
                break
            except SamplingError:
                if draw == RESET_DRAWS - 1:
                    raise
        assert self.kernel is not None
        self.kernel.reset()
        sc = self.kernel.scenario
        x0, y0, x1, y1 = sc.heightmap.extent_m
        self._scale = math.hypot(x1 - x0, y1 - y0)
        self._dist = self._goal_distance()
        return self._obs(), {"episode_seed": episode_seed}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        k = self.kernel
        if k is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.clip(np.asarray(action, np.float64), self.action_space.low, self.action_space.high)
        left, right = float(a[0]) * self.v_max, float(a[1]) * self.v_max
        resupply = float(a[2])
        self._agent.command = Command(
            forward_mps=0.5 * (left + right),
            yaw_rate_rps=(right - left) / TRACK_GAUGE_M,
            request_resupply=resupply > 0.0,
        )
        rec = k.step()
        dist = self._goal_distance()
        reward = (self._dist - dist) / 10.0 - rec.burn_pct / 10.0
        self._dist = dist
        terminated = k.outcome in (
            EpisodeOutcome.COMPLETED,
            EpisodeOutcome.STARVED,
            EpisodeOutcome.IMMOBILIZED,
        )
        truncated = k.outcome is EpisodeOutcome.TIMEOUT
        if k.outcome is EpisodeOutcome.COMPLETED:
            reward += 10.0
        elif terminated:
            reward -= 10.0
        info = {"tick": k.tick, "outcome": k.outcome.value if k.outcome else None}
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def close(self) -> None:
        if self.kernel is not None:
            self.kernel.close()
            self.kernel = None

    # ------------------------------------------------------------------------------ helpers
    def _goal_distance(self) -> float:
        assert self.kernel is not None
        st = self.kernel.states[self.kernel.units[0].id]
        gx, gy = self.kernel.scenario.goal_xy
        return math.hypot(gx - st.position_m[0], gy - st.position_m[1])

    def _obs(self) -> np.ndarray:
        k = self.kernel
        assert k is not None
        st = k.states[k.units[0].id]
        lg = k.logistics.state(k.units[0].id)
        x, y = st.position_m[0], st.position_m[1]
        yaw = st.yaw_rad
        ch, sh = math.cos(yaw), math.sin(yaw)
        gx, gy = k.scenario.goal_xy
        dx, dy = gx - x, gy - y
        an = k.scenario.analysis
        x0, y0, x1, y1 = an.heightmap.extent_m
        ahead = []
        for d in LOOKAHEAD_M:
            px = min(max(x + d * ch, x0), x1)
            py = min(max(y + d * sh, y0), y1)
            ahead.append(float(an.slope_at(px, py)) / 90.0)
        obs = np.array(
            [
                (dx * ch + dy * sh) / self._scale,
                (-dx * sh + dy * ch) / self._scale,
                math.hypot(dx, dy) / self._scale,
                st.speed_mps / self.v_max,
                lg.fuel_pct / 100.0,
                1.0 if lg.status is OperationalStatus.RESUPPLYING else 0.0,
                st.slope_deg / 90.0,
                *ahead,
                st.pitch_deg / 90.0,
                st.roll_deg / 90.0,
            ],
            np.float32,
        )
        return np.clip(obs, -2.0, 2.0)
