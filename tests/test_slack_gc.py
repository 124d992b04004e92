"""SlackCollector: automatic collection off, passes run only where the loop has time."""

from __future__ import annotations

import gc
import weakref

from mjtestbed.runtime.slack_gc import SlackCollector


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_collects_in_slack_forces_without_it_and_restores_the_collector() -> None:
    assert gc.isenabled()
    collector = SlackCollector(min_slack_s=0.005, full_every=4, force_every=3)
    with collector:
        assert not gc.isenabled()
        collector.idle(0.001)  # too little slack
        collector.idle(0.002)
        assert collector.collections == 0
        collector.idle(0.001)  # third call without slack: collected anyway
        assert collector.collections == 1
        garbage = weakref.ref(_Cycle())  # only a collection frees a cycle
        collector.idle(0.001)  # no slack: not collected
        assert garbage() is not None
        full = gc.get_stats()[2]["collections"]
        collector.idle(0.010)  # enough slack (and the 4th call: a full collection)
        assert collector.collections == 2
        assert garbage() is None
        assert gc.get_stats()[2]["collections"] == full + 1
        collector.idle(0.010)  # a young pass only
        assert gc.get_stats()[2]["collections"] == full + 1
    assert gc.isenabled()


def test_stop_without_start_and_a_disabled_collector_stay_as_they_were() -> None:
    SlackCollector().stop()
    assert gc.isenabled()
    gc.disable()
    try:
        with SlackCollector():
            assert not gc.isenabled()
        assert not gc.isenabled()
    finally:
        gc.enable()
