"""Garbage collection in the slack of a paced loop, not in the middle of its work.

A 1000-entity tick allocates tens of thousands of objects; CPython's automatic collector then
runs several young-generation passes inside the tick (about a tenth of its time). A
:class:`SlackCollector` turns automatic collection off and runs those passes where the loop
waits anyway: before a publisher sleeps to its deadline, or after a receiver has handled what
arrived. Nothing is left uncollected: older generations are collected every ``full_every``
calls, and a loop that never has time to spare is still collected every ``force_every``.
"""

from __future__ import annotations

import gc

__all__ = ["SlackCollector"]


class SlackCollector:
    """Collect garbage when a loop has time to spare (a context manager).

    Args:
        min_slack_s: collect only when at least this much time is left before the loop's next
            work (a young-generation pass of one 1000-entity tick takes about a millisecond).
        full_every: a full collection (all generations) every this many calls.
        force_every: collect after this many calls without slack, whatever the slack.
    """

    def __init__(
        self, min_slack_s: float = 0.003, full_every: int = 600, force_every: int = 30
    ) -> None:
        self.min_slack_s = float(min_slack_s)
        self.full_every = int(full_every)
        self.force_every = int(force_every)
        self.collections = 0
        """Collections run so far."""
        self._calls = 0
        self._since = 0  # calls since the last collection
        self._last_full = 0
        self._was_enabled = True
        self._started = False

    def start(self) -> None:
        """Turn automatic collection off (until :meth:`stop`)."""
        if not self._started:
            self._started = True
            self._was_enabled = gc.isenabled()
            gc.disable()

    def stop(self) -> None:
        """Give automatic collection back as it was (a no-op when not started)."""
        if self._started:
            self._started = False
            if self._was_enabled:
                gc.enable()

    def __enter__(self) -> SlackCollector:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def idle(self, slack_s: float = float("inf")) -> None:
        """The loop has ``slack_s`` seconds before its next work: collect if that is enough."""
        self._calls += 1
        self._since += 1
        if slack_s < self.min_slack_s and self._since < self.force_every:
            return
        full = self._calls - self._last_full >= self.full_every
        gc.collect(2 if full else 0)
        if full:
            self._last_full = self._calls
        self._since = 0
        self.collections += 1
