// Interpolation buffer and playback clock: known points, order, duplicates, wrap, slerp.
#include <cmath>

#include "mjt/interpolation.hpp"
#include "mjt_test.hpp"

using namespace mjt;

namespace {
constexpr double kPi = 3.14159265358979323846;

PoseSample make(std::int64_t tick, double t, Vec3 p, double yaw_rad = 0.0) {
    PoseSample s;
    s.tick = tick;
    s.time_s = t;
    s.position_m = p;
    s.rotation = axis_angle({0, 0, 1}, yaw_rad);
    return s;
}
}  // namespace

MJT_TEST(interpolates_at_known_points) {
    InterpolationBuffer buf;
    MJT_CHECK(buf.push(make(0, 0.0, {0, 0, 0}, 0.0)) == InsertResult::Appended);
    MJT_CHECK(buf.push(make(1, 0.1, {1, 2, 3}, kPi / 2)) == InsertResult::Appended);
    MJT_CHECK(buf.push(make(2, 0.2, {3, 2, 3}, kPi / 2)) == InsertResult::Appended);
    auto q = buf.sample(0.05);
    MJT_CHECK(q.mode == SampleMode::Interpolated);
    MJT_CHECK_NEAR(q.position_m.x, 0.5, 1e-12);
    MJT_CHECK_NEAR(q.position_m.y, 1.0, 1e-12);
    MJT_CHECK_NEAR(q.position_m.z, 1.5, 1e-12);
    MJT_CHECK_NEAR(yaw_of(q.rotation), kPi / 4, 1e-9);
    MJT_CHECK(q.tick_before == 0 && q.tick_after == 1);
    q = buf.sample(0.175);
    MJT_CHECK_NEAR(q.position_m.x, 2.5, 1e-12);
    MJT_CHECK_NEAR(q.alpha, 0.75, 1e-12);
    // Exactly on samples reproduces them.
    for (const auto& s : buf.samples()) {
        q = buf.sample(s.time_s);
        MJT_CHECK(q.mode == SampleMode::Interpolated);
        MJT_CHECK_NEAR(distance(q.position_m, s.position_m), 0.0, 1e-12);
        MJT_CHECK_NEAR(angle_between(q.rotation, s.rotation), 0.0, 1e-7);
    }
}

MJT_TEST(empty_and_single_sample) {
    InterpolationBuffer buf;
    MJT_CHECK(buf.sample(1.0).mode == SampleMode::Empty);
    buf.push(make(5, 0.5, {1, 1, 1}));
    auto q = buf.sample(0.4);
    MJT_CHECK(q.mode == SampleMode::HeldFirst);
    MJT_CHECK_NEAR(q.position_m.x, 1.0, 0.0);
    MJT_CHECK(buf.sample(0.6).mode == SampleMode::Extrapolated);
    MJT_CHECK(buf.sample(5.0).mode == SampleMode::HeldLast);
    MJT_CHECK_NEAR(buf.sample(5.0).position_m.x, 1.0, 0.0);
}

MJT_TEST(extrapolates_linearly_up_to_the_limit) {
    BufferConfig cfg;
    cfg.max_extrapolation_s = 0.2;
    InterpolationBuffer buf(cfg);
    buf.push(make(0, 0.0, {0, 0, 0}, 0.0));
    buf.push(make(1, 0.1, {1, 0, 0}, 0.1));
    auto q = buf.sample(0.15);
    MJT_CHECK(q.mode == SampleMode::Extrapolated);
    MJT_CHECK_NEAR(q.position_m.x, 1.5, 1e-12);
    MJT_CHECK_NEAR(yaw_of(q.rotation), 0.15, 1e-9);
    q = buf.sample(0.3);  // exactly at the limit
    MJT_CHECK(q.mode == SampleMode::Extrapolated);
    MJT_CHECK_NEAR(q.position_m.x, 3.0, 1e-9);
    q = buf.sample(10.0);  // far past: frozen where the limit left it, no jump back
    MJT_CHECK(q.mode == SampleMode::HeldLast);
    MJT_CHECK_NEAR(q.position_m.x, 3.0, 1e-9);
    MJT_CHECK_NEAR(yaw_of(q.rotation), 0.3, 1e-9);
    q = buf.sample(-1.0);
    MJT_CHECK(q.mode == SampleMode::HeldFirst);
    MJT_CHECK_NEAR(q.position_m.x, 0.0, 0.0);
}

MJT_TEST(out_of_order_samples_take_their_place) {
    InterpolationBuffer buf;
    buf.push(make(0, 0.0, {0, 0, 0}));
    buf.push(make(2, 0.2, {2, 0, 0}));
    buf.push(make(3, 0.3, {3, 0, 0}));
    MJT_CHECK_NEAR(buf.sample(0.1).position_m.x, 1.0, 1e-12);  // straight line 0 -> 2
    // The late tick 1 is off the line: interpolation now goes through it.
    MJT_CHECK(buf.push(make(1, 0.1, {1, 5, 0})) == InsertResult::InsertedOutOfOrder);
    MJT_CHECK(buf.size() == 4);
    for (std::size_t i = 0; i + 1 < buf.size(); ++i) MJT_CHECK(buf.samples()[i].tick < buf.samples()[i + 1].tick);
    MJT_CHECK_NEAR(buf.sample(0.1).position_m.y, 5.0, 1e-12);
    MJT_CHECK_NEAR(buf.sample(0.15).position_m.y, 2.5, 1e-12);
}

MJT_TEST(duplicate_ticks_are_dropped_first_wins) {
    InterpolationBuffer buf;
    buf.push(make(0, 0.0, {0, 0, 0}));
    buf.push(make(1, 0.1, {1, 0, 0}));
    MJT_CHECK(buf.push(make(1, 0.1, {9, 9, 9})) == InsertResult::Duplicate);
    MJT_CHECK(buf.push(make(0, 0.0, {9, 9, 9})) == InsertResult::Duplicate);
    MJT_CHECK(buf.size() == 2);
    MJT_CHECK_NEAR(buf.newest().position_m.x, 1.0, 0.0);
}

MJT_TEST(inconsistent_tick_and_time_is_a_conflict) {
    InterpolationBuffer buf;
    buf.push(make(0, 0.0, {0, 0, 0}));
    buf.push(make(2, 0.2, {2, 0, 0}));
    MJT_CHECK(buf.push(make(3, 0.15, {0, 0, 0})) == InsertResult::Conflict);  // newer tick, older time
    MJT_CHECK(buf.push(make(1, 0.25, {0, 0, 0})) == InsertResult::Conflict);  // late tick, later time
    MJT_CHECK(buf.push(make(4, 0.2, {0, 0, 0})) == InsertResult::Conflict);   // same time as tick 2
    MJT_CHECK(buf.size() == 2);
}

MJT_TEST(ring_wraps_and_rejects_too_old) {
    BufferConfig cfg;
    cfg.capacity = 8;
    InterpolationBuffer buf(cfg);
    for (int k = 0; k < 30; ++k) buf.push(make(k, 0.1 * k, {double(k), 0, 0}));
    MJT_CHECK(buf.size() == 8);
    MJT_CHECK(buf.oldest().tick == 22 && buf.newest().tick == 29);
    MJT_CHECK(buf.push(make(21, 2.1, {0, 0, 0})) == InsertResult::TooOld);
    MJT_CHECK(buf.push(make(3, 0.3, {0, 0, 0})) == InsertResult::TooOld);
    // Interpolation still exact inside the retained window; before it the oldest is held.
    MJT_CHECK_NEAR(buf.sample(2.55).position_m.x, 25.5, 1e-9);
    auto q = buf.sample(1.0);
    MJT_CHECK(q.mode == SampleMode::HeldFirst);
    MJT_CHECK_NEAR(q.position_m.x, 22.0, 0.0);
    // A late sample whose slot lies inside the window but whose tick was evicted earlier is not
    // possible in a full buffer; a gap inside the window is filled.
    InterpolationBuffer gappy(cfg);
    for (int k = 0; k < 16; k += 2) gappy.push(make(k, 0.1 * k, {double(k), 0, 0}));
    MJT_CHECK(gappy.size() == 8);
    MJT_CHECK(gappy.push(make(7, 0.7, {7, 1, 0})) == InsertResult::InsertedOutOfOrder);
    MJT_CHECK(gappy.size() == 8 && gappy.oldest().tick == 2);
}

MJT_TEST(restart_clears_the_buffer) {
    InterpolationBuffer buf;
    for (int k = 100; k < 110; ++k) buf.push(make(k, 0.1 * k, {double(k), 0, 0}));
    MJT_CHECK(buf.push(make(0, 0.0, {0, 0, 0})) == InsertResult::Reset);
    MJT_CHECK(buf.size() == 1);
    MJT_CHECK(buf.push(make(1, 0.1, {1, 0, 0})) == InsertResult::Appended);
}

MJT_TEST(slerp_takes_the_shortest_path) {
    // 170 deg and -170 deg headings are 20 deg apart across the +-180 wrap.
    const Quat a = axis_angle({0, 0, 1}, 170.0 * kPi / 180.0);
    const Quat b = axis_angle({0, 0, 1}, -170.0 * kPi / 180.0);
    const Quat mid = slerp(a, b, 0.5);
    MJT_CHECK_NEAR(std::fabs(yaw_of(mid)), kPi, 1e-9);
    MJT_CHECK_NEAR(angle_between(mid, a), 10.0 * kPi / 180.0, 1e-9);
    // q and -q are the same rotation: slerp between them does not spin.
    const Quat c = axis_angle({1, 2, 3}, 0.7);
    for (double u : {0.0, 0.25, 0.5, 1.0}) MJT_CHECK_NEAR(angle_between(slerp(c, negated(c), u), c), 0.0, 1e-7);
    // Constant angular rate along the arc.
    const Quat p = axis_angle({0, 1, 0}, 0.0);
    const Quat r = axis_angle({0, 1, 0}, 2.0);
    for (double u : {0.1, 0.3, 0.6, 0.9}) MJT_CHECK_NEAR(angle_between(slerp(p, r, u), p), 2.0 * u, 1e-9);
    // Buffer path across the wrap.
    InterpolationBuffer buf;
    PoseSample s0;
    s0.tick = 0; s0.time_s = 0.0; s0.rotation = a;
    PoseSample s1 = s0;
    s1.tick = 1; s1.time_s = 1.0; s1.rotation = negated(b);  // sign flip on the wire as well
    buf.push(s0);
    buf.push(s1);
    MJT_CHECK_NEAR(std::fabs(yaw_of(buf.sample(0.5).rotation)), kPi, 1e-9);
    MJT_CHECK_NEAR(yaw_of(buf.sample(0.25).rotation), 175.0 * kPi / 180.0, 1e-9);
}

MJT_TEST(slerp_normalises_and_handles_near_identity) {
    const Quat a{2.0, 0.0, 0.0, 0.0};  // not unit
    const Quat b = axis_angle({0, 0, 1}, 1e-5);
    const Quat m = slerp(a, b, 0.5);
    MJT_CHECK_NEAR(norm(m), 1.0, 1e-12);
    MJT_CHECK_NEAR(yaw_of(m), 0.5e-5, 1e-9);
}

MJT_TEST(playback_clock_renders_delay_behind) {
    ClockConfig cfg;
    cfg.delay_s = 0.1;
    PlaybackClock clock(cfg);
    // Manifests at 20 Hz, sim time = local time + 1000, arrival jitter +-5 ms.
    double last = -1e9;
    bool monotonic = true;
    for (int k = 0; k < 200; ++k) {
        const double local = 0.05 * k + ((k % 3) - 1) * 0.005;
        clock.observe(1000.0 + 0.05 * k, local);
        for (int f = 0; f < 3; ++f) {
            const double t = clock.render_time(local + f * 0.016);
            monotonic = monotonic && t >= last;
            last = t;
        }
    }
    MJT_CHECK(monotonic);
    const double local_now = 0.05 * 199 + 0.04;  // after the last frame above
    const double behind = (1000.0 + 0.05 * 199) - clock.render_time(local_now);
    MJT_CHECK_NEAR(behind, 0.1 - 0.04, 0.005);
}

MJT_TEST(playback_clock_snaps_on_restart) {
    PlaybackClock clock;
    for (int k = 0; k < 50; ++k) {
        clock.observe(100.0 + 0.1 * k, 0.1 * k);
        clock.render_time(0.1 * k);
    }
    clock.observe(0.0, 5.0);  // sim time restarts from zero
    const double t = clock.render_time(5.0);
    MJT_CHECK_NEAR(t, -0.1, 1e-9);
}

MJT_TEST_MAIN()
