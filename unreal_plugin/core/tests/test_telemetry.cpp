// Telemetry from poses and the checked encoder (UDP 3001, TelemetryPacket schema).
#include <cmath>
#include <string>

#include "mjt/telemetry.hpp"
#include "mjt_test.hpp"

using namespace mjt;

namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;
}

MJT_TEST(attitude_signs_match_the_icd) {
    // Nose up 10 deg: negative rotation about body y (left).
    Attitude a = attitude_of(axis_angle({0, 1, 0}, -10 * kDeg));
    MJT_CHECK_NEAR(a.pitch_deg, 10.0, 1e-9);
    MJT_CHECK_NEAR(a.roll_deg, 0.0, 1e-9);
    MJT_CHECK_NEAR(a.tilt_deg, 10.0, 1e-9);
    // Right side down 7 deg: positive rotation about body x (forward).
    a = attitude_of(axis_angle({1, 0, 0}, 7 * kDeg));
    MJT_CHECK_NEAR(a.roll_deg, 7.0, 1e-9);
    MJT_CHECK_NEAR(a.pitch_deg, 0.0, 1e-9);
    // Heading does not change pitch or roll.
    a = attitude_of(axis_angle({0, 0, 1}, 2.0) * axis_angle({0, 1, 0}, -5 * kDeg));
    MJT_CHECK_NEAR(a.pitch_deg, 5.0, 1e-9);
}

MJT_TEST(packet_from_poses_validates_and_round_trips) {
    icd::TelemetryPacket p;
    p.header.scenario_id = "sil-1";
    p.header.tick = 12;
    p.header.sim_time_s = 1.2;
    p.source = icd::TelemetrySource::Chaos;
    p.entities.push_back(telemetry_from_pose("v-0", {1, 2, 3}, axis_angle({0, 0, 1}, 0.5), {3, 4, 0.5}));
    auto t = telemetry_from_pose("v-1", {0, 0, 0}, Quat{2, 0, 0, 0}, {0, 0, 0}, 12.5);
    t.slip_left = 0.25;
    t.hull_collision_count = 2;
    t.hull_collision_geoms = {"rock_1", "tree"};
    t.wheel_contacts = 10;
    t.immobilised = true;
    p.entities.push_back(t);
    MJT_CHECK_NEAR(p.entities[0].speed_mps, 5.0, 1e-12);
    MJT_CHECK_NEAR(p.entities[1].quat_wxyz.w, 1.0, 0.0);  // normalised
    MJT_CHECK_NEAR(p.entities[1].slope_deg, 12.5, 0.0);
    std::string wire;
    const icd::Verdict v = encode_telemetry_checked(p, &wire);
    MJT_CHECK(v.ok());
    MJT_CHECK(wire.rfind("{\"schema_version\":\"1.1\",\"scenario_id\":\"sil-1\",\"tick\":12,\"sim_time_s\":1.2,\"source\":\"CHAOS\"", 0) == 0);
    icd::TelemetryPacket back;
    MJT_CHECK(icd::parse_telemetry(wire, &back).ok());
    MJT_CHECK(back.entities.size() == 2 && back.entities[1].immobilised && back.entities[1].hull_collision_geoms.size() == 2);
    MJT_CHECK_NEAR(back.entities[0].position_m.z, 3.0, 0.0);
}

MJT_TEST(encoder_refuses_invalid_packets) {
    icd::TelemetryPacket p;
    p.header.scenario_id = "s";
    p.entities.push_back(telemetry_from_pose("v-0", {0, 0, 0}, Quat{}, {0, 0, 0}));
    p.entities.push_back(telemetry_from_pose("v-0", {0, 0, 0}, Quat{}, {0, 0, 0}));
    std::string wire = "x";
    icd::Verdict v = encode_telemetry_checked(p, &wire);
    MJT_CHECK(!v.ok() && wire.empty() && v.error.find("duplicate") != std::string::npos);
    p.entities.pop_back();
    p.entities[0].slip_left = 2.0;
    MJT_CHECK(!encode_telemetry_checked(p, &wire).ok());
    p.entities[0].slip_left = 0.0;
    p.entities[0].velocity_mps.x = std::nan("");
    MJT_CHECK(encode_telemetry_checked(p, &wire).reason != icd::DropReason::None);
    // Too many entities for one datagram is an error, not a truncation.
    icd::TelemetryPacket big;
    big.header.scenario_id = "s";
    for (int i = 0; i < 400; ++i) big.entities.push_back(telemetry_from_pose("vehicle-" + std::to_string(i), {0, 0, 0}, Quat{}, {1, 1, 0}));
    v = encode_telemetry_checked(big, &wire);
    MJT_CHECK(v.reason == icd::DropReason::Oversized && wire.empty());
}

MJT_TEST_MAIN()
