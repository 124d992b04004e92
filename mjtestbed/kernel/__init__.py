"""The Environment Logic Kernel: episode config, physics backends, the tick loop, episodes."""

from mjtestbed.kernel.config import EpisodeConfig, as_config, load_config, parse_config
from mjtestbed.kernel.episode import EpisodeSummary, episode_task, run_episode
from mjtestbed.kernel.kernel import EnvironmentLogicKernel, TickRecord

__all__ = [
    "EnvironmentLogicKernel",
    "EpisodeConfig",
    "EpisodeSummary",
    "TickRecord",
    "as_config",
    "episode_task",
    "load_config",
    "parse_config",
    "run_episode",
]
