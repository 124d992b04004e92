"""The Environment Logic Kernel: episode config, physics backends, the one tick loop for one
world or many (:class:`Worlds`), episodes."""

from mjtestbed.kernel.config import EpisodeConfig, as_config, load_config, parse_config
from mjtestbed.kernel.episode import EpisodeSummary, episode_task, run_episode
from mjtestbed.kernel.kernel import EnvironmentLogicKernel, TickRecord
from mjtestbed.kernel.worlds import Worlds, run_batch

__all__ = [
    "EnvironmentLogicKernel",
    "EpisodeConfig",
    "EpisodeSummary",
    "TickRecord",
    "Worlds",
    "as_config",
    "episode_task",
    "load_config",
    "parse_config",
    "run_batch",
    "run_episode",
]
