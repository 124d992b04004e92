"""Gymnasium environments; importing this package registers ``mjtestbed/SupplyRun-v0``."""

from gymnasium.envs.registration import register, registry

ENV_ID = "mjtestbed/SupplyRun-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="mjtestbed.envs.supply_run:SupplyRunEnv",
        max_episode_steps=None,
        disable_env_checker=False,
    )

__all__ = ["ENV_ID"]
