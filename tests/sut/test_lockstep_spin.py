"""The adaptive spin of a wait for a command: off when it cannot pay, never a change of results."""

from __future__ import annotations

from sut_helpers import FAULTY, PY_CLIENT, py_cmd

from mjtestbed.kernel import run_episode
from mjtestbed.sut import spin
from mjtestbed.sut.remote import RemoteSut, SutLink


def _backoffs(spin_: spin.AdaptiveSpin, windows: str) -> list[int]:
    """The waits skipped after each window of ``windows`` ("g" caught, "b" missed)."""
    skipped = []
    for w in windows:
        for i in range(spin.WINDOW):
            assert i == 0 or spin_.budget() > 0
            spin_.record(w == "g")
        n = 0
        while spin_.budget() == 0:
            n += 1
        skipped.append(n)  # (the probe that ended the loop spins: the next window's first)
    return skipped


def test_the_back_off_doubles_with_each_bad_window_and_a_good_one_resets_it(monkeypatch):
    monkeypatch.setattr(spin, "load_average", lambda: 0.0)
    skipped = _backoffs(spin.AdaptiveSpin(0.001), "bbbbbbbgbgb")
    first, most = spin.BACKOFF_FIRST, spin.BACKOFF_WAITS
    assert skipped == [first, 2 * first, 4 * first, 8 * first, most, most, most, 0, first, 0, first]
    # a burst of late replies (one bad window among good ones) costs one short back-off
    assert _backoffs(spin.AdaptiveSpin(0.001), "gggbggg") == [0, 0, 0, first, 0, 0, 0]


def test_spins_that_never_catch_the_reply_back_off(direct_config, monkeypatch):
    """A SUT that always answers 3 ms late: its 1 ms spins miss, and the back-off grows."""
    monkeypatch.setenv("FAULTY_SUT_SLEEP_S", "0.003")
    monkeypatch.setattr(spin, "load_average", lambda: 0.0)
    with RemoteSut(SutLink(cmd=py_cmd(FAULTY, "slow_every"), spin_s=0.001)) as sut:
        summary = run_episode(direct_config, 10, sut=sut)
        stats = dict(sut.spin.stats)
    assert summary.to_dict() == run_episode(direct_config, 10).to_dict()
    # Under load the testbed may be descheduled between its send and its wait: then a reply is
    # caught in a spin, or already there (a wait that neither spins nor skips); a few at most.
    assert stats["caught"] <= spin.WINDOW // 4
    waits = stats["caught"] + stats["missed"] + stats["skipped_load"] + stats["skipped_backoff"]
    assert summary.ticks - 8 <= waits <= summary.ticks
    # each window of spins (all bad) was followed by a back-off twice as long as the last one:
    # B, 2B, 4B ... up to the longest (the last one cut short by the episode's end)
    spins = stats["caught"] + stats["missed"]
    backoffs = [
        min(spin.BACKOFF_WAITS, spin.BACKOFF_FIRST * 2**i) for i in range(spins // spin.WINDOW)
    ]
    assert len(backoffs) >= 3  # it grew (a fixed back-off of 512 spins one window here)
    assert sum(backoffs[:-1]) <= stats["skipped_backoff"] <= sum(backoffs)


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
