"""The adaptive spin of a wait for a command: off when it cannot pay, never a change of results."""

from __future__ import annotations

from sut_helpers import FAULTY, PY_CLIENT, py_cmd

from mjtestbed.kernel import run_episode
from mjtestbed.sut import spin
from mjtestbed.sut.remote import RemoteSut, SutLink


def test_spins_that_never_catch_the_reply_back_off(direct_config, monkeypatch):
    """A SUT that always answers 3 ms late: one window of 1 ms spins misses, then none spin."""
    monkeypatch.setenv("FAULTY_SUT_SLEEP_S", "0.003")
    with RemoteSut(SutLink(cmd=py_cmd(FAULTY, "slow_every"), spin_s=0.001)) as sut:
        summary = run_episode(direct_config, 10, sut=sut)
        stats = dict(sut.spin.stats)
    assert summary.to_dict() == run_episode(direct_config, 10).to_dict()
    assert stats["caught"] == 0  # it never answers within the spin
    assert stats["missed"] <= spin.WINDOW  # one window, then the back-off covers the episode
    waits = stats["missed"] + stats["skipped_load"] + stats["skipped_backoff"]
    assert waits == summary.ticks
    assert stats["skipped_backoff"] >= summary.ticks - spin.WINDOW - stats["skipped_load"]


def test_no_spin_while_the_load_average_reaches_the_cores(direct_config, monkeypatch):
    monkeypatch.setattr(spin, "load_average", lambda: float(spin.usable_cores()))
    with RemoteSut(SutLink(cmd=py_cmd(PY_CLIENT))) as sut:
        summary = run_episode(direct_config, 10, sut=sut)
        stats = dict(sut.spin.stats)
    assert summary.to_dict() == run_episode(direct_config, 10).to_dict()
    assert stats == {"caught": 0, "missed": 0, "skipped_load": summary.ticks, "skipped_backoff": 0}


def test_the_fixed_spin_and_no_spin_skip_nothing(direct_config, monkeypatch):
    monkeypatch.setattr(spin, "load_average", lambda: 1e9)  # a fixed spin ignores the load
    for spin_s, adaptive in ((0.0005, False), (0.0, True)):
        with RemoteSut(SutLink(cmd=py_cmd(PY_CLIENT), spin_s=spin_s), adaptive_spin=adaptive) as s:
            ticks = run_episode(direct_config, 10, sut=s).ticks
            stats = dict(s.spin.stats)
        assert stats["skipped_load"] == stats["skipped_backoff"] == 0
        spun = stats["caught"] + stats["missed"]
        if spin_s:  # every wait whose reply was not already there spun, whatever the load
            assert 0 < spun <= ticks
        else:
            assert spun == 0
