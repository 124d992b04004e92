"""Imported by the runner's forkserver only: ties the forkserver's life to the run's process.

The experiments runner lists this module in ``multiprocessing``'s forkserver preload, so the
forkserver imports it as it starts, while its parent is still the run's main process. From then
on the kernel kills the forkserver when that process dies, however it dies; the pool workers it
forked die with it (:func:`mjtestbed.runtime.procs.tie_to`). Nothing else should import this module:
importing it makes the importing process die with its parent.
"""

from __future__ import annotations

import os

from mjtestbed.runtime.procs import set_parent_death_signal

_parent = os.getppid()
set_parent_death_signal()
if _parent == 1 or os.getppid() != _parent:  # the parent died before the signal was armed
    os._exit(1)
