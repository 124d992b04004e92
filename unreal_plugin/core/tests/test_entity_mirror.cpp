// The mirror state shared by the Unreal actor subsystem and mjtestbed_mirror.
#include <cmath>
#include <string>

#include "mjt/entity_mirror.hpp"
#include "mjt_test.hpp"

using namespace mjt;

namespace {

icd::ScenarioManifest manifest(std::int64_t tick, std::initializer_list<const char*> ids, const char* scenario = "s1") {
    icd::ScenarioManifest m;
    m.header.scenario_id = scenario;
    m.header.tick = tick;
    m.header.sim_time_s = 0.1 * double(tick);
    m.world_bounds = {-1000, -1000, 1000, 1000, -100, 100};
    m.environment.fog_density = 0.01 * double(tick % 100);
    int k = 0;
    for (const char* id : ids) {
        icd::EntityState e;
        e.id = id;
        // Moves along a circle: a known curve with a known chord error.
        const double a = 0.1 * double(tick);
        e.position_m = {10.0 * std::cos(a) + k, 10.0 * std::sin(a), 0.0};
        e.quat_wxyz = axis_angle({0, 0, 1}, a);
        m.entities.push_back(e);
        ++k;
    }
    return m;
}

}  // namespace

MJT_TEST(spawns_updates_and_removes) {
    EntityMirror mirror;
    ApplyResult r = mirror.apply(manifest(0, {"a", "b"}), 0.0);
    MJT_CHECK(r.applied && r.spawned.size() == 2 && r.removed.empty());
    r = mirror.apply(manifest(1, {"a", "b"}), 0.1);
    MJT_CHECK(r.spawned.empty() && r.removed.empty());
    r = mirror.apply(manifest(2, {"a", "c"}), 0.2);
    MJT_CHECK(r.spawned.size() == 1 && r.spawned[0] == "c");
    MJT_CHECK(r.removed.size() == 1 && r.removed[0] == "b");
    MJT_CHECK(mirror.tracks().size() == 2);
    MJT_CHECK(mirror.tracks().at("a").buffer.size() == 3);
    MJT_CHECK_NEAR(mirror.environment()->fog_density, 0.02, 1e-12);
    MJT_CHECK(mirror.counters().spawned == 3 && mirror.counters().removed == 1);
}

MJT_TEST(late_and_duplicate_manifests) {
    EntityMirror mirror;
    mirror.apply(manifest(0, {"a"}), 0.0);
    mirror.apply(manifest(2, {"a"}), 0.2);
    ApplyResult r = mirror.apply(manifest(2, {"a"}), 0.21);
    MJT_CHECK(!r.applied);
    MJT_CHECK(mirror.counters().duplicate_manifests == 1);
    // Late tick 1 fills the gap but neither spawns nor removes, and the environment stays newest.
    r = mirror.apply(manifest(1, {"a", "ghost"}), 0.22);
    MJT_CHECK(r.applied && r.stale && r.spawned.empty() && r.removed.empty());
    MJT_CHECK(mirror.tracks().count("ghost") == 0);
    MJT_CHECK(mirror.tracks().at("a").buffer.size() == 3);
    MJT_CHECK(mirror.counters().samples_out_of_order == 1);
    MJT_CHECK(mirror.newest_tick() == 2);
    MJT_CHECK_NEAR(mirror.environment()->fog_density, 0.02, 1e-12);
    MJT_CHECK_NEAR(mirror.pose("a", 0.1).position_m.y, 10.0 * std::sin(0.1), 1e-12);
}

MJT_TEST(new_scenario_resets_everything) {
    EntityMirror mirror;
    for (int k = 0; k < 5; ++k) mirror.apply(manifest(k, {"a", "b"}), 0.1 * k);
    ApplyResult r = mirror.apply(manifest(0, {"x"}, "s2"), 0.6);
    MJT_CHECK(r.reset && r.removed.size() == 2 && r.spawned.size() == 1);
    MJT_CHECK(mirror.scenario_id() == "s2" && mirror.tracks().size() == 1);
    MJT_CHECK(mirror.counters().resets == 1);
}

MJT_TEST(leave_one_out_error_is_the_chord_error) {
    EntityMirror mirror;
    for (int k = 0; k < 50; ++k) mirror.apply(manifest(k, {"a"}), 0.1 * k);
    const ErrorStats e = mirror.tracks().at("a").leave_one_out;
    MJT_CHECK(e.count == 48);
    // Chord midpoint of a radius-10 circle over 0.2 rad: sagitta r(1 - cos 0.1).
    const double sagitta = 10.0 * (1.0 - std::cos(0.1));
    MJT_CHECK_NEAR(e.max_position_m, sagitta, 1e-9);
    MJT_CHECK_NEAR(e.mean_position_m(), sagitta, 1e-9);
    MJT_CHECK_NEAR(e.max_rotation_deg, 0.0, 1e-6);  // constant yaw rate: slerp is exact
}

MJT_TEST(renders_between_samples_with_the_clock) {
    MirrorConfig cfg;
    cfg.clock.delay_s = 0.1;
    EntityMirror mirror(cfg);
    for (int k = 0; k < 20; ++k) mirror.apply(manifest(k, {"a"}), 0.1 * k);
    const double t = mirror.render_time(1.9 + 0.05);
    MJT_CHECK_NEAR(t, 1.85, 1e-6);
    const PoseQuery q = mirror.pose("a", t);
    MJT_CHECK(q.mode == SampleMode::Interpolated);
    MJT_CHECK(q.tick_before == 18 && q.tick_after == 19);
    MJT_CHECK(mirror.pose("nobody", t).mode == SampleMode::Empty);
}

MJT_TEST_MAIN()
