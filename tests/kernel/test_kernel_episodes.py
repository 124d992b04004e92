"""The tick loop: determinism, every outcome on a designed scenario, the fuel ledger."""

from __future__ import annotations

import pytest
from kernel_expected import EPISODE_SUMMARY_KEYS
from kernel_scenarios import designed, flat, ridge

from mjtestbed.enums import EpisodeOutcome
from mjtestbed.errors import ConfigError
from mjtestbed.kernel import EnvironmentLogicKernel, run_episode
from mjtestbed.kernel.episode import summarise
from mjtestbed.logistics import consumption


def _manifests(config, seed, scenario=None, sut=None, max_ticks=None):
    k = EnvironmentLogicKernel(config, seed, scenario=scenario, sut=sut)
    out = [k.reset().to_json_bytes()]
    while not k.done and (max_ticks is None or k.tick < max_ticks):
        out.append(k.step().manifest.to_json_bytes())
    k.close()
    return out, k


def test_same_seed_gives_byte_identical_manifests(base_config):
    cfg = base_config.override({"logistics.interdiction_rate": 0.4})
    a, _ = _manifests(cfg, 11)
    b, _ = _manifests(cfg, 11)
    assert len(a) > 100
    assert a == b
    c, _ = _manifests(cfg, 12)
    assert c[0] != a[0]  # another seed: another start, goal and terrain


def test_mujoco_backend_is_deterministic(base_config):
    cfg = base_config.override({"backend": "mujoco"})
    a, ka = _manifests(cfg, 3, max_ticks=40)
    b, _ = _manifests(cfg, 3, max_ticks=40)
    assert a == b
    assert ka.backend.name == "mujoco"
    assert ka.distance_m > 10.0  # it drove


def test_completed_on_flat_ground(base_config):
    sc = designed(flat(), (20.0, 50.0), (80.0, 50.0))
    k = EnvironmentLogicKernel(base_config, 0, scenario=sc)
    k.reset()
    while not k.done:
        k.step()
    s = summarise(k)
    assert s.outcome is EpisodeOutcome.COMPLETED
    assert 55.0 <= s.distance_m <= 62.0
    assert s.fuel_on_arrival_pct is not None and s.fuel_on_arrival_pct < 100.0


def test_starved_when_the_sut_never_asks(base_config):
    cfg = base_config.override({"greedy_request_pct": 0.0, "logistics.r_base": 1.0})
    sc = designed(flat(), (10.0, 50.0), (90.0, 50.0))
    _, k = _manifests(cfg, 0, scenario=sc)
    assert k.outcome is EpisodeOutcome.STARVED
    assert k.logistics.state("vehicle-0").fuel_pct == 0.0
    assert k.service_counts() == {"success": 0, "denial": 0, "latency": 0}


def test_immobilized_against_a_no_go_ridge(base_config):
    cfg = base_config.override({"vehicle.immobilised_time_s": 2.0})
    sc = designed(ridge(), (20.0, 50.0), (80.0, 50.0))
    assert sc.analysis.class_at(45.0, 50.0) == 0  # the ridge flank is NO_GO
    _, k = _manifests(cfg, 0, scenario=sc, sut="direct")
    assert k.outcome is EpisodeOutcome.IMMOBILIZED
    assert k.states["vehicle-0"].position_m[0] < 50.0  # it never crossed


def test_greedy_goes_around_the_ridge_gap(base_config):
    elev = ridge()
    elev[70:95, :] = 100.0  # a gap in the ridge to the south (rows grow southward)
    sc = designed(elev, (20.0, 50.0), (80.0, 50.0))
    _, k = _manifests(base_config.override({"logistics.r_base": 0.01}), 0, scenario=sc)
    assert k.outcome is EpisodeOutcome.COMPLETED
    assert k.distance_m > 80.0  # detour through the gap


def test_timeout(base_config):
    cfg = base_config.override({"mission.max_ticks": 15})
    sc = designed(flat(), (10.0, 50.0), (90.0, 50.0))
    _, k = _manifests(cfg, 0, scenario=sc)
    assert k.outcome is EpisodeOutcome.TIMEOUT
    assert k.tick == 15
    with pytest.raises(ConfigError, match="already ended"):
        k.step()


def test_fuel_on_arrival_is_100_minus_burns_plus_resupplies(base_config):
    ticks = []
    summary = run_episode(base_config, 5, on_tick=ticks.append)
    assert summary.outcome is EpisodeOutcome.COMPLETED
    assert summary.service.success >= 1  # the route needs a resupply
    lc = base_config.logistics
    for rec in ticks:
        st = rec.states["vehicle-0"]
        want = consumption(
            lc.r_base, st.speed_mps, st.slope_deg, idle_burn=lc.idle_burn_pct_per_tick
        )
        assert rec.burn_pct == pytest.approx(want, rel=1e-12, abs=1e-12)
    burns = sum(r.burn_pct for r in ticks)
    refills = sum(r.refill_pct for r in ticks)
    assert refills > 0
    assert summary.fuel_on_arrival_pct == pytest.approx(100.0 - burns + refills, abs=1e-9)
    last = next(e for e in ticks[-1].manifest.entities if e.id == "vehicle-0")
    assert last.fuel_pct == summary.fuel_on_arrival_pct


def test_contested_denial_starves_greedy_but_not_permissive(base_config):
    perm_cfg = base_config.override({"logistics.interdiction_rate": 0.0})
    cont_cfg = base_config.override({"logistics.interdiction_rate": 0.4})
    for seed in range(30):  # the first contested starvation (about 1 run in 5 starves)
        cont = run_episode(cont_cfg, seed)
        if cont.outcome is EpisodeOutcome.STARVED:
            break
    else:
        pytest.fail("no contested run starved in 30 seeds")
    assert cont.service.denial >= 1  # a denial at the 10 % request is what starves greedy
    perm = run_episode(perm_cfg, seed)  # same terrain, start and goal, permissive
    assert perm.outcome is EpisodeOutcome.COMPLETED
    assert perm.service.denial == perm.service.latency == 0


def test_scripted_threat_event_reaches_the_manifest(base_config):
    cfg = base_config.override(
        {
            "events": [
                {"tick": 5, "topic": "THREAT_VECTOR", "event_type": "POPUP_THREAT"},
                {"tick": 6, "topic": "THREAT_VECTOR", "event_type": "NOT_A_RULE"},
            ]
        }
    )
    ms, k = _manifests(cfg, 0, max_ticks=8)
    import json

    levels = [json.loads(m)["environment"]["threat_level"] for m in ms]
    assert levels[:5] == ["LOW"] * 5
    assert levels[5:] == ["HIGH"] * 4
    assert k.triggers.counts["unknown"] == 1  # counted, not a crash


def test_summary_is_picklable_and_has_the_issue_keys(base_config):
    import pickle

    s = run_episode(base_config, 2)
    d = pickle.loads(pickle.dumps(s)).to_dict()
    for key in EPISODE_SUMMARY_KEYS:
        assert key in d
    assert d["config_hash"] == base_config.config_hash()
    assert set(d["service"]) == {"success", "denial", "latency"}
