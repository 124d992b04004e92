"""Weather during an episode: rain moves the soil's moisture, the classes follow, and the SUT,
the manifest and the summary are told; without [weather] nothing moves."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjtestbed.enums import TerrainClass
from mjtestbed.errors import ConfigError
from mjtestbed.kernel import EnvironmentLogicKernel, load_config, run_episode
from mjtestbed.kernel.episode import summarise
from mjtestbed.terrain.soil import CAUSES, analyze_soil

ROOT = Path(__file__).resolve().parents[2]
STORM = ROOT / "experiments" / "storm_clay.toml"
KIN = {"backend": "kinematic", "terrain.soil": {"climate": "temperate"}}
# one weather hour a simulated second, an update every second: 3 h of rain, then 3 dry hours
SHOWER = {"update_s": 1.0, "time_scale": 3600.0}


def _run(cfg, seed=4):
    """The kernel after its episode, and every tick's manifest environment."""
    k = EnvironmentLogicKernel(cfg, seed)
    k.reset()
    envs, wet = [k.manifest.environment], [k.weather.mean_wetness()]
    while not k.done:
        rec = k.step()
        envs.append(rec.manifest.environment)
        if rec.tick % 10 == 0:
            wet.append(k.weather.mean_wetness())
    k.close()
    return k, envs, wet


def test_rain_wets_the_soil_and_dry_hours_dry_it():
    rain = [{"onset_s": 0.0, "duration_s": 3.0, "rate_mm_h": 20.0}]
    cfg = load_config(None).override({**KIN, "weather": {**SHOWER, "rain": rain}})
    k, envs, wet = _run(cfg.override({"mission.max_ticks": 60}))
    assert [e.precipitation_mm_h for e in envs[1:]] == [20.0] * 30 + [0.0] * 30
    steps = np.diff(wet)
    assert (steps[:3] > 0).all() and (steps[3:] < 0).all(), wet  # up in the rain, down after
    w = summarise(k).weather
    assert w["updates"] == 6 and w["rain_mm"] == pytest.approx(60.0)
    assert w["wetness_mean"]["start"] == wet[0] and w["wetness_mean"]["end"] == wet[-1]
    # the classes are the soil classes of the moved moisture on the slope-only analysis
    sc = k.scenario
    again = analyze_soil(sc.base_analysis, sc.analysis.soil.layer)
    np.testing.assert_array_equal(again.classes, sc.analysis.classes)


def test_a_storm_turns_the_clay_on_the_route_no_go_and_the_sut_replans():
    cfg = load_config(STORM)
    k = EnvironmentLogicKernel(cfg, 3)
    k.reset()
    hm, sut = k.scenario.heightmap, k.units[0].sut
    route = {tuple(round(float(v)) for v in hm.xy_to_rc(x, y)) for x, y in sut.route}
    before = k.scenario.analysis.classes.copy()
    revisions = []
    while not k.done:
        revisions.append(k.step().manifest.environment.terrain_revision)
    s = summarise(k).to_dict()
    k.close()
    w = s["weather"]
    assert s["outcome"] == "COMPLETED"
    assert w["no_go_fraction"]["end"] > w["no_go_fraction"]["start"] + 0.1
    assert sut.reclassifications == len(w["reclassifications"]) == w["terrain_revision"] >= 3
    assert revisions == sorted(revisions) and revisions[-1] == w["terrain_revision"]
    soil = k.scenario.analysis.soil
    after, types, cause = k.scenario.analysis.classes, soil.layer.type_code, soil.cause
    drowned = [rc for rc in route if before[rc] != TerrainClass.NO_GO == after[rc]]
    assert len(drowned) > 20  # the first route ran beside the fat-clay valley and wet silt
    # every one NO_GO by the soil: the footprint margin (soil_margin) of drowned fat clay or of
    # silt too steep when wet, or that silt itself
    assert {CAUSES[cause[rc]] for rc in drowned} <= {"soil_margin", "soil_slope", "soil_strength"}
    ch = soil.layer.table.types["CH"].code
    bog = (types == ch) & (cause == CAUSES.index("soil_strength"))
    assert sum(bog[r - 2 : r + 3, c - 2 : c + 3].any() for r, c in drowned) >= 5
    cells = [hm.xy_to_rc(x, y) for x, y in sut.route]  # the new route keeps off the drowned cells
    assert not {tuple(round(float(v)) for v in rc) for rc in cells} & set(drowned)
    assert run_episode(cfg, 3).to_dict() == s  # the same config and seed, the same episode


def test_a_vehicle_caught_in_the_valley_as_it_drowns_bogs_and_says_so():
    """Seed 9: the storm drowns the clay the vehicle is on or beside, and the soil gives way
    under it (tick 488)."""
    s = run_episode(load_config(STORM), 9)
    assert s.outcome.value == "IMMOBILIZED" and "bogged: RCI" in s.reason
    assert s.weather["terrain_revision"] >= 5


def test_injected_rain_moves_the_moisture_and_clearing_stops_it():
    events = [
        {"tick": 1, "topic": "ENVIRONMENT_UPDATE", "event_type": "PRECIPITATION_CHANGE",
         "payload": {"precipitation_mm_h": 30.0}},
        {"tick": 21, "topic": "ENVIRONMENT_UPDATE", "event_type": "WEATHER_CLEARING"},
    ]  # fmt: skip
    cfg = load_config(None).override(
        {**KIN, "weather": SHOWER, "events": events, "mission.max_ticks": 40}
    )
    k, envs, wet = _run(cfg)
    assert [e.precipitation_mm_h for e in envs[1:]] == [30.0] * 20 + [0.0] * 20
    assert wet[2] > wet[0] and wet[4] < wet[2]
    assert summarise(k).weather["rain_mm"] == pytest.approx(60.0)
    details = [r.detail for r in k.triggers.log]
    assert details[0].endswith("rain 30 mm/h") and details[1].endswith("rain 0 mm/h")


def test_without_weather_the_soil_and_the_manifest_stay_as_before():
    cfg = load_config(None).override({**KIN, "mission.max_ticks": 30})
    k = EnvironmentLogicKernel(cfg, 4)
    k.reset()
    first = k.scenario.analysis
    while not k.done:
        env = k.step().manifest.environment
    assert k.weather is None and k.scenario.analysis is first
    assert "precipitation_mm_h" not in env.model_dump_json() and env.terrain_revision is None
    assert "weather" not in run_episode(cfg, 4).to_dict()
    assert load_config(None).config_hash() == load_config(None).override({}).config_hash()


@pytest.mark.parametrize(
    ("weather", "soil", "message"),
    [
        ({"rain": [{"onset_s": 0, "duration_s": 1, "rate_mm_h": -1}]}, {"climate": "wet"},
         r"weather\.rain\.0\.rate_mm_h: Input should be greater than or equal to 0"),
        ({"rain": [{"onset_s": 0, "duration_s": 0, "rate_mm_h": 1}]}, {"climate": "wet"},
         r"weather\.rain\.0\.duration_s: Input should be greater than 0"),
        ({"update_s": 0}, {"climate": "wet"}, r"weather\.update_s: Input should be greater"),
        ({}, None, r"weather moves the soil's moisture: give terrain\.soil a climate"),
        ({}, {"climate": "paper"}, r"give terrain\.soil a climate other than 'paper'"),
    ],
)  # fmt: skip
def test_bad_weather_is_refused_naming_the_field(weather, soil, message):
    with pytest.raises(ConfigError, match=message):
        load_config(None).override({"terrain.soil": soil, "weather": weather})


def test_bad_weather_on_the_command_line_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        f'base = "{STORM}"\n[[weather.rain]]\nonset_s = 1.0\nduration_s = 2.0\nrate_mm_h = 900.0\n'
    )
    got = subprocess.run(
        [sys.executable, "-m", "mjtestbed", "episode", "run", "--config", str(bad)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    lines = got.stderr.strip().splitlines()
    assert got.returncode == 2 and len(lines) == 1, got.stderr
    assert "weather.rain.0.rate_mm_h: Input should be less than or equal to 500" in lines[0]


def test_the_backend_is_given_each_new_soil_and_the_tankers_route_on_it():
    cfg = load_config(ROOT / "experiments" / "rendezvous_default.toml").override(
        {**KIN, "weather": {**SHOWER, "rain": [{"onset_s": 0, "duration_s": 9, "rate_mm_h": 30}]},
         "mission.max_ticks": 60}
    )  # fmt: skip
    k = EnvironmentLogicKernel(cfg, 3)
    told = []
    k.backend.update_soil = told.append  # the hook a backend with soil physics has
    k.reset()
    while not k.done:
        k.step()
    k.close()
    assert len(told) == 6 and told[-1] is k.scenario.analysis
    assert told[-1].soil.layer.wetness.mean() > told[0].soil.layer.wetness.mean()
    assert k.weather.revision > 0
    assert k.rendezvous.routes.classes is k.scenario.analysis.classes


def test_rain_injected_over_zeromq_moves_the_moisture():
    from mjtestbed.icd import Event
    from mjtestbed.transport.events import EventInjector, EventSubscriber

    cfg = load_config(None).override({**KIN, "weather": SHOWER, "mission.max_ticks": 30})
    rain = Event(scenario_id="supply-run", tick=1, sim_time_s=0.1, event_id=0,
                 topic="ENVIRONMENT_UPDATE", event_type="PRECIPITATION_CHANGE",
                 payload={"precipitation_mm_h": 25.0})  # fmt: skip
    with EventInjector("tcp://127.0.0.1:*") as inj, EventSubscriber(inj.endpoint) as sub:
        assert inj.wait_for_subscribers(1, timeout_s=10.0) == 1
        inj.publish(rain)
        got = sub.receive(1, timeout_s=10.0)  # before tick 1, so the episode is deterministic
    assert got == [rain]
    k = EnvironmentLogicKernel(cfg, 4, event_source=lambda t: got if t == 1 else [])
    k.reset()
    w0 = k.weather.mean_wetness()
    while not k.done:
        env = k.step().manifest.environment
    k.close()
    assert env.precipitation_mm_h == 25.0 and k.weather.mean_wetness() > w0
    assert summarise(k).weather["rain_mm"] == pytest.approx(25.0 * 3)


def test_worlds_of_a_batch_keep_their_own_weather():
    from mjtestbed.kernel.worlds import run_batch

    storm = load_config(STORM)
    calm = storm.override({"weather": None})  # the same map and seed: one shared scenario
    batch = run_batch([storm, calm], [1, 1])
    for b, cfg in zip(batch, (storm, calm), strict=True):
        b.pop("service_sequence")
        assert b == run_episode(cfg, 1).to_dict()
    assert "weather" in batch[0] and "weather" not in batch[1]


def test_the_fast_manifest_carries_the_weather_fields_as_the_model_does():
    from mjtestbed.icd import ScenarioManifest

    rain = [{"onset_s": 0.0, "duration_s": 2.0, "rate_mm_h": 20.0}]
    cfg = load_config(None).override({**KIN, "weather": {**SHOWER, "rain": rain}})
    cfg = cfg.override({"mission.max_ticks": 30})
    fast, model = EnvironmentLogicKernel(cfg, 4, fast_manifest=True), EnvironmentLogicKernel(cfg, 4)
    fast.reset(), model.reset()
    while not fast.done:
        fast.step(), model.step()
        assert ScenarioManifest.model_validate_json(fast.manifest_bytes) == model.manifest
    assert b'"terrain_revision":' in fast.manifest_bytes
    assert model.manifest.environment.precipitation_mm_h == 0.0  # the shower is over
    fast.close(), model.close()
