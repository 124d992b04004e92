"""Resupply as physics: tankers drive to the unit that asked, pump what they carry, and die to
what sees them; nothing is created or lost on the way."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from kernel_scenarios import designed

from mjtestbed.errors import ConfigError
from mjtestbed.kernel import EnvironmentLogicKernel
from mjtestbed.kernel.config import load_config
from mjtestbed.logistics.stores import FuelStores, Store


def _wall_map() -> np.ndarray:
    """200 x 100 m flat at 100 m, with a 30 m wall (NO_GO) along y = 50 from x = 0 to 140."""
    z = np.full((101, 201), 100.0)
    rows = slice(100 - 53, 100 - 47 + 1)  # row 0 is north: y = 50 is row 50
    z[rows, :141] = 130.0
    return z


def _kernel(units, *, depot_xy, threats=(), max_ticks=900, scenario=None, stock_pct=500.0,
            overrides=None):  # fmt: skip
    cfg = load_config(None).override(
        {
            **(overrides or {}),
            "backend": "kinematic",
            "mission.max_ticks": max_ticks,
            "fleet.units": units,
            "fleet.mission": "unit",
            "fleet.unit": units[0]["id"],
            "resupply.model": "rendezvous",
            "resupply.depots": [{"id": "d", "xy": list(depot_xy), "stock_pct": stock_pct}],
            "resupply.threats": list(threats),
        }
    )
    sc = scenario or designed(_wall_map(), (20.0, 20.0), (190.0, 20.0))
    return EnvironmentLogicKernel(cfg, 1, scenario=sc)


def _run(k):
    k.reset()
    cargo_cap = {t.unit.id: t.unit.cargo_pct for t in k.rendezvous.tankers}
    while not k.done:
        k.step()
        for u in k.units:
            assert 0.0 <= k.logistics.fuel_pct(u.id) <= 100.0
        for tid, cap in cargo_cap.items():
            assert 0.0 <= k.rendezvous.stores.amount(tid) <= cap
        assert k.rendezvous.stores.amount("d") >= 0.0
    k.close()
    return k


def test_stores_move_fuel_without_creating_or_losing_any():
    st = FuelStores()
    st.add(Store("depot", "depot", 50.0, rate_pct_per_s=10.0))
    st.add(Store("cargo", "cargo", 5.0, capacity_pct=20.0, rate_pct_per_s=4.0))
    total = st.total()
    assert st.move("depot", "cargo", 100.0, 1.0) == 4.0  # the slower pump sets the rate
    assert st.move("depot", "cargo", 100.0, 10.0) == 11.0  # then the cargo's room
    assert (st.amount("cargo"), st.total()) == (20.0, total)
    taken = st.draw("cargo", 7.0, 1.0, 5.0)
    st.put_back("cargo", taken - 2.0)  # a tank held 2 of the 5
    assert st.amount("cargo") == 18.0 and st.total() + 2.0 == total
    assert st.lose("cargo") == 18.0 and st.lost_pct == 18.0
    with pytest.raises(ConfigError, match=r"amount_pct=30\.0 is outside"):
        st.add(Store("x", "cargo", 30.0, capacity_pct=20.0))


def test_a_tanker_drives_to_the_unit_that_asked_and_the_fuel_ledger_closes():
    units = [
        {"id": "alpha", "spawn": [120.0, 20.0], "goal": [190.0, 20.0], "fuel_pct": 5.0},
        {"id": "tanker", "role": "tanker", "home": "d", "cargo_pct": 200.0},
    ]
    k = _run(_kernel(units, depot_xy=(20.0, 20.0)))
    alpha, tanker = k.units
    assert alpha.services["success"] + alpha.services["latency"] == 1
    assert alpha.outcome.value == "COMPLETED" and tanker.outcome.value == "COMPLETED"
    assert tanker.distance_m > 85.0  # it drove out to alpha, 100 m away
    assert tanker.refill_total_pct > 0.0  # it ran on its cargo
    fb = k.fuel_balance()
    assert fb["transferred_pct"] > 80.0  # a tank's worth into alpha, and the tanker's own burn
    assert abs(fb["residual_pct"]) < 1e-9
    assert fb["start_pct"] == pytest.approx(fb["end_pct"] + fb["burnt_pct"] + fb["lost_pct"])
    depot = {e.id: e for e in k.manifest.entities}["d"]  # the depot is in the manifest
    assert depot.kind.value == "SUPPLY_DEPOT" and depot.position_m[:2] == (20.0, 20.0)
    assert depot.fuel_pct == pytest.approx(100.0 * k.rendezvous.stores.amount("d") / 500.0)


@pytest.mark.parametrize(("exposed", "customer"), [(True, (120.0, 80.0)), (False, (120.0, 20.0))])
def test_a_threat_interdicts_a_tanker_it_sees_and_not_one_behind_the_ridge(exposed, customer):
    threat = {"id": "t", "xy": [60.0, 88.0], "radius_m": 90.0, "hazard_per_s": 5.0}
    depot = (20.0, 80.0) if exposed else (20.0, 20.0)
    units = [
        {"id": "alpha", "spawn": list(customer), "goal": [190.0, customer[1]], "fuel_pct": 5.0},
        {"id": "tanker", "role": "tanker", "home": "d"},
    ]
    k = _kernel(units, depot_xy=depot, threats=[threat])
    # alpha stands in the threat's sight too on the north side: keep the test about the tanker
    k = _run(k) if not exposed else _run_until_tanker_ends(k)
    tanker = k.units[1]
    seen = {e.id: e for e in k.manifest.entities}["t"]  # so is the threat, on its sensor mast
    assert seen.kind.value == "THREAT" and seen.position_m[:2] == (60.0, 88.0)
    if exposed:
        assert tanker.outcome.value == "IMMOBILIZED" and "interdicted by threat t" in tanker.reason
        assert k.rendezvous.stores.lost_pct > 0.0  # its cargo burnt with it
    else:
        assert not tanker.interdicted and k.units[0].services["denial"] == 0


def _run_until_tanker_ends(k):
    k.reset()
    while not k.done and k.units[1].outcome is None:
        k.step()
    k.close()
    return k


def test_a_tanker_that_runs_dry_is_starved_and_its_customer_denied():
    units = [
        {"id": "alpha", "spawn": [120.0, 20.0], "goal": [190.0, 20.0], "fuel_pct": 5.0},
        {"id": "tanker", "role": "tanker", "home": "d", "cargo_pct": 9.0, "fuel_pct": 2.0},
    ]
    # It tops its tank up from its cargo to 10 % at once (1 % of cargo left to give), is
    # dispatched, and runs dry on the way; the depot has nothing to reload.
    refill = {"logistics.refill_fuel_pct": 10.0}
    k = _run(_kernel(units, depot_xy=(20.0, 20.0), stock_pct=0.0, overrides=refill))
    alpha, tanker = k.units
    assert tanker.outcome.value == "STARVED" and "fuel exhausted" in tanker.reason
    assert alpha.services["denial"] >= 1
    assert abs(k.fuel_balance()["residual_pct"]) < 1e-9


@pytest.mark.parametrize(
    ("overrides", "rule"),
    [
        ({"resupply.model": "rendezvous", "fleet.units": [{"id": "a"}]}, "needs tankers"),
        (
            {"fleet.units": [{"id": "a"}, {"id": "t", "role": "tanker", "home": "d"}]},
            "is a tanker: set resupply.model = 'rendezvous'",
        ),
        (
            {
                "resupply.model": "rendezvous",
                "fleet.units": [{"id": "a"}, {"id": "t", "role": "tanker", "home": "nowhere"}],
            },
            r"home='nowhere' is not one of resupply.depots",
        ),
        ({"fleet.units": [{"id": "a", "home": "d"}]}, r"a tanker \(and only a tanker\)"),
    ],
)
def test_a_bad_resupply_config_is_named(overrides, rule):
    with pytest.raises(ConfigError, match=rule):
        load_config(None).override(overrides)


def test_the_paper_trial_stays_the_default_and_creates_its_fuel():
    cfg = load_config(None)
    assert cfg.resupply.model == "bernoulli"
    k = EnvironmentLogicKernel(cfg.override({"backend": "kinematic"}), 3)
    assert k.rendezvous is None and k.fuel_balance() is None
    k.close()
    assert math.isfinite(cfg.resupply.on_time_s)


def test_the_shipped_rendezvous_scenario_and_its_benchmark_run_from_the_cli():
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "episode", "run", "--config",
         str(root / "experiments" / "rendezvous_default.toml"), "--seed", "3", "--json"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    s = json.loads(out)
    assert [v["role"] for v in s["vehicles"]] == ["manoeuvre", "tanker"]
    assert abs(s["fuel_balance"]["residual_pct"]) < 1e-9 and s["depots"]["depot-a"] <= 1000.0
    bench = subprocess.run(
        [sys.executable, str(root / "benchmarks" / "rendezvous.py"), "--seeds", "2",
         "--real-time", "2"],
        capture_output=True, text=True, check=True, cwd=root / "benchmarks",
    ).stdout  # fmt: skip
    assert "95 % CI" in bench and "paper 60%" in bench and "residual" in bench
    # the 20-vehicle MuJoCo episode's real-time factor, beside one vehicle's
    assert re.search(r"real time: 12 units \+ 6 tankers \(2 depots\) on MuJoCo, [\d.]+ ms", bench)
    assert re.search(r"x[\d.]+ real time \(goal >= 1\); one vehicle: [\d.]+ ms", bench)


def _screen_map() -> np.ndarray:
    """200 x 100 m flat at 100 m with a 30 m screen (NO_GO) along y = 45 from x = 60 to 140:
    the straight line from (20, 50) to (180, 50) passes north of it, in a threat's sight."""
    z = np.full((101, 201), 100.0)
    z[100 - 48 : 100 - 42 + 1, 60:141] = 130.0
    return z


SCREEN_THREAT = {
    "id": "t", "xy": [100.0, 90.0], "radius_m": 60.0, "hazard_per_s": 0.5, "targets": "supply",
}  # fmt: skip


def _screened(planner: str, alpha: dict, max_ticks: int = 900):
    units = [alpha, {"id": "tanker", "role": "tanker", "home": "d", "cargo_pct": 200.0}]
    sc = designed(_screen_map(), (20.0, 50.0), (190.0, 50.0))
    return _kernel(units, depot_xy=(20.0, 50.0), threats=[SCREEN_THREAT], scenario=sc,
                   max_ticks=max_ticks,
                   overrides={"resupply.planner": planner, "greedy_request_pct": 40.0})  # fmt: skip


@pytest.mark.parametrize("planner", ["nearest", "covered"])
def test_covered_routes_the_tanker_behind_the_screen_and_nearest_through_the_threat(planner):
    from mjtestbed.fleet.rendezvous import exposure_grid
    from mjtestbed.fleet.units import cell_of

    alpha = {"id": "alpha", "spawn": [180.0, 50.0], "goal": [190.0, 50.0], "fuel_pct": 35.0}
    k = _screened(planner, alpha)
    k.reset()
    seen = exposure_grid(k.scenario.heightmap, k.rendezvous.threat_xy, k.rendezvous._sensors)
    exposed_ticks = 0
    while not k.done and k.units[1].outcome is None and not k.units[0].services["success"]:
        k.step()
        xy = k.states["tanker"].position_m[:2]
        exposed_ticks += bool(seen[cell_of(k.scenario.heightmap, xy)])
    tanker = k.units[1]
    if planner == "nearest":  # the short way, along the threat's side of the screen
        assert exposed_ticks > 0 and tanker.interdicted
        assert not k.units[0].interdicted  # targets = "supply": the unit is never fired at
    else:  # the way behind the screen: never in sight, and the unit is served
        assert exposed_ticks == 0 and not tanker.interdicted
        assert k.units[0].services["success"] + k.units[0].services["latency"] == 1
        assert k.summary_fields()["rendezvous_waits_s"][0] > 10.0  # it drove ~170 m
    k.close()


def test_covered_meets_a_unit_on_seen_ground_ahead_of_it_on_covered_ground():
    # alpha stands 58 m from the threat (seen); 2 m further east it is out of its reach
    alpha = {"id": "alpha", "spawn": [150.0, 60.0], "goal": [190.0, 60.0], "fuel_pct": 35.0}
    k = _screened("covered", alpha)
    k.reset()
    k.step()  # it asks; the planner dispatches at the next tick's commands
    assert [r.customer.id for r in k.rendezvous.pending] == ["alpha"]
    k.step()
    from mjtestbed.fleet.units import cell_of

    _, point = k.rendezvous._rv["alpha"]
    # the first point east whose 6 m around no threat sees: about 8 m ahead
    assert 156.0 < point[0] <= 165.0 and point[1] == pytest.approx(60.0, abs=1.0)
    assert not k.rendezvous.exposed[cell_of(k.scenario.heightmap, point)]
    while not k.done and not k.units[0].services["success"] + k.units[0].services["latency"]:
        k.step()
    x = k.states["alpha"].position_m[0]
    assert math.dist(k.states["alpha"].position_m[:2], point) <= 2.5  # served where it met
    assert x > 155.0
    k.close()


def test_sampled_threats_stand_on_traversable_ground_the_same_for_every_planner():
    from mjtestbed.enums import TerrainClass
    from mjtestbed.fleet.units import cell_of

    units = [{"id": "alpha"}, {"id": "tanker", "role": "tanker", "home": "d"}]
    threats = [{"id": f"t{j}", "xy": "sampled", "radius_m": 30.0, "hazard_per_s": 0.0}
               for j in range(3)]  # fmt: skip
    places = []
    for planner in ("nearest", "covered"):
        cfg = load_config(None).override({
            "backend": "kinematic", "fleet.units": units, "resupply.model": "rendezvous",
            "resupply.planner": planner, "resupply.threats": threats,
            "resupply.depots": [{"id": "d", "xy": "sampled"}],
        })  # fmt: skip
        k = EnvironmentLogicKernel(cfg, 5)
        k.reset()
        places.append(k.rendezvous.threat_xy)
        sc = k.scenario
        for xy in k.rendezvous.threat_xy:
            assert sc.analysis.classes[cell_of(sc.heightmap, xy)] != TerrainClass.NO_GO
            assert math.dist(xy, sc.start_xy) >= 30.0
        k.close()
    assert places[0] == places[1] and len(set(places[0])) == 3


def test_orders_drive_tankers_and_a_rendezvous_on_no_go_ground_is_refused():
    units = [
        {"id": "alpha", "spawn": [120.0, 20.0], "goal": [190.0, 20.0]},
        {"id": "tanker", "role": "tanker", "home": "d", "cargo_pct": 200.0},
    ]
    k = _kernel(units, depot_xy=(20.0, 20.0))
    k.reset()
    rv, alpha = k.rendezvous, k.units[0]
    rv.planner = None  # an external planner: the orders below are all it gives
    k.step()
    rv.request(alpha, k.tick, k.states)
    wall = np.argwhere(k.scenario.analysis.classes == 0)[0]  # a NO_GO cell of the wall's face
    x, y = (float(v) for v in k.scenario.heightmap.rc_to_xy(*wall))
    refused = rv.execute(
        [
            {
                "op": "dispatch",
                "tanker": "tanker",
                "customer": "alpha",
                "rendezvous_xy": [x, y],
            },
            {"op": "route", "tanker": "tanker", "waypoints": [[60.0, 20.0]]},
        ],
        k.tick,
        k.states,
    )
    assert [(r.index, r.op) for r in refused] == [(0, "dispatch")]
    assert f"rendezvous_xy: ({x:g}, {y:g}) is off the map or on NO_GO ground" in refused[0].reason
    tanker = rv.tankers[0]
    assert tanker.state == "moving"
    while tanker.state == "moving":
        k.step()
    assert math.dist(k.states["tanker"].position_m[:2], (60.0, 20.0)) <= 12.5
    rv.execute([{"op": "hold", "tanker": "tanker"}], k.tick, k.states)
    k.step()
    assert tanker.state == "held" and k.states["tanker"].speed_mps < 0.2
    rv.execute([{"op": "dispatch", "tanker": "tanker", "customer": "alpha"}], k.tick, k.states)
    assert tanker.state == "outbound" and not rv.pending and rv.holds(alpha)
    while not alpha.services["success"] + alpha.services["latency"]:
        k.step()
    assert tanker.state in ("idle", "homebound")  # served, it drives back to its depot
    k.close()


def test_a_denial_of_the_planner_counts_in_the_units_services_and_the_tick_record():
    units = [
        {"id": "alpha", "spawn": [120.0, 20.0], "goal": [190.0, 20.0], "fuel_pct": 5.0},
        # its own tank takes its 0.5 % of cargo at once: nothing left to give
        {"id": "tanker", "role": "tanker", "home": "d", "cargo_pct": 0.5, "fuel_pct": 50.0},
    ]
    k = _kernel(units, depot_xy=(20.0, 20.0), stock_pct=0.0, max_ticks=3)
    k.reset()
    k.step()  # alpha asks
    rec = k.step()  # nearest denies: no tanker with cargo
    denials = [e for e in rec.services if e.kind == "SERVICE" and e.entity_id == "alpha"]
    assert [e.outcome.value for e in denials] == ["DENIAL"]
    assert k.units[0].services["denial"] == 1 and k.summary_fields()["service"]["denial"] == 1
    k.close()


@pytest.mark.parametrize("placed", [True, False])
def test_a_threat_vector_event_with_a_place_puts_a_threat_on_the_ground(placed):
    # the tanker drives along y = 20 to alpha; a popup threat beside that road sees it
    units = [
        {"id": "alpha", "spawn": [120.0, 20.0], "goal": [190.0, 20.0], "fuel_pct": 5.0},
        {"id": "tanker", "role": "tanker", "home": "d"},
    ]
    payload = {"threat_level": "HIGH", "position_m": [70.0, 5.0], "radius_m": 40.0}
    if not placed:
        payload.pop("position_m")
    event = {"tick": 3, "topic": "THREAT_VECTOR", "event_type": "POPUP_THREAT", "payload": payload}
    over = {"events": [event], "resupply.event_hazard_per_s": 5.0}
    k = _run_until_tanker_ends(_kernel(units, depot_xy=(20.0, 20.0), overrides=over, max_ticks=400))
    tanker = k.units[1]
    ids = [e.id for e in k.manifest.entities if e.kind.value == "THREAT"]
    if placed:
        (tid,) = ids
        assert tid.startswith("event-") and tanker.interdicted and tid in tanker.reason
    else:  # no place, no geometry: the event only raises the threat level
        assert ids == [] and not tanker.interdicted


@pytest.mark.parametrize(("alpha_xy", "learnt"), [((120.0, 20.0), False), ((120.0, 80.0), True)])
def test_with_partial_observability_the_planner_knows_a_threat_once_a_vehicle_sees_it(
    alpha_xy, learnt
):
    threat = {"id": "t", "xy": [60.0, 88.0], "radius_m": 90.0, "hazard_per_s": 0.0}
    units = [
        {"id": "alpha", "spawn": list(alpha_xy), "goal": [190.0, alpha_xy[1]]},
        {"id": "tanker", "role": "tanker", "home": "d"},
    ]
    seen = {"sensing.partial_observability": True, "sensing.max_range_m": 150.0}
    k = _kernel(units, depot_xy=(20.0, 20.0), threats=[threat], max_ticks=3, overrides=seen)
    k.reset()
    rv = k.rendezvous
    assert rv.known == [False] and rv.view(0, k.states).threats == () and rv.exposed is None
    k.step()  # the planner's turn: what the fleet sees now (the wall hides the north from y = 20)
    assert rv.known == [learnt]
    assert [t.id for t in rv.view(1, k.states).threats] == (["t"] if learnt else [])
    assert (rv.exposed is not None) is learnt
    everything = _kernel(units, depot_xy=(20.0, 20.0), threats=[threat], max_ticks=3)
    everything.reset()  # without partial observability it knows every threat from the start
    assert everything.rendezvous.known == [True]


def test_with_partial_observability_a_threat_that_fires_becomes_known():
    """Beyond the fleet's sensor range, the threat is unknown until it interdicts a vehicle."""
    threat = {"id": "t", "xy": [60.0, 88.0], "radius_m": 90.0, "hazard_per_s": 0.5}
    units = [
        {"id": "alpha", "spawn": [120.0, 80.0], "goal": [190.0, 80.0]},
        {"id": "tanker", "role": "tanker", "home": "d"},
    ]
    blind = {"sensing.partial_observability": True, "sensing.max_range_m": 10.0}
    k = _kernel(units, depot_xy=(20.0, 20.0), threats=[threat], max_ticks=300, overrides=blind)
    k.reset()
    while not k.done and k.units[0].outcome is None:
        assert k.rendezvous.known == [False]  # alpha does not see it at 62 m
        k.step()
    assert "interdicted by threat t" in k.units[0].reason and k.tick > 1
    assert k.rendezvous.known == [True]
