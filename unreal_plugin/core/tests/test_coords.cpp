// ENU metres <-> UE left-handed centimetres, rotations and the sun light.
#include <cmath>

#include "mjt/coords.hpp"
#include "mjt_test.hpp"

using namespace mjt;

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// FRotator::Vector(): the unit vector a rotator points +X along, UE conventions.
Vec3 rotator_vector(const UeRotator& r) {
    const double p = r.pitch_deg * kDeg;
    const double y = r.yaw_deg * kDeg;
    return {std::cos(p) * std::cos(y), std::cos(p) * std::sin(y), std::sin(p)};
}
}  // namespace

MJT_TEST(positions_map_east_south_up_in_centimetres) {
    const Vec3 ue = enu_to_ue_position({1.0, 2.0, 3.0});
    MJT_CHECK_NEAR(ue.x, 100.0, 1e-12);
    MJT_CHECK_NEAR(ue.y, -200.0, 1e-12);
    MJT_CHECK_NEAR(ue.z, 300.0, 1e-12);
    CoordinateFrame f;
    f.origin_enu_m = {1000.0, 2000.0, 50.0};
    const Vec3 shifted = enu_to_ue_position({1001.0, 2002.0, 53.0}, f);
    MJT_CHECK_NEAR(shifted.x, 100.0, 1e-9);
    MJT_CHECK_NEAR(shifted.y, -200.0, 1e-9);
    MJT_CHECK_NEAR(shifted.z, 300.0, 1e-9);
    const Vec3 back = ue_to_enu_position(shifted, f);
    MJT_CHECK_NEAR(distance(back, {1001.0, 2002.0, 53.0}), 0.0, 1e-9);
    const Vec3 v = enu_to_ue_vector({0.0, 1.5, 0.0});
    MJT_CHECK_NEAR(v.y, -150.0, 1e-12);
}

MJT_TEST(conversion_is_a_reflection) {
    // Handedness flips: the ENU triple product e x n = u becomes -(X x Y) = Z in UE numbers.
    const Vec3 e = enu_to_ue_vector({1, 0, 0});
    const Vec3 n = enu_to_ue_vector({0, 1, 0});
    const Vec3 u = enu_to_ue_vector({0, 0, 1});
    const Vec3 cross{e.y * n.z - e.z * n.y, e.z * n.x - e.x * n.z, e.x * n.y - e.y * n.x};
    MJT_CHECK_NEAR(cross.z / u.z, -100.0, 1e-9);
}

MJT_TEST(rotation_conjugates_consistently_with_positions) {
    // For any rotation, rotating then converting equals converting then rotating in UE.
    const Quat qs[] = {axis_angle({0, 0, 1}, 0.9), axis_angle({1, 0, 0}, -0.4),
                       axis_angle({0.3, -0.5, 0.8}, 2.5), Quat{0.5, 0.5, 0.5, 0.5}};
    const Vec3 vs[] = {{1, 0, 0}, {0, 1, 0}, {0.2, -3, 1.5}};
    for (const Quat& q : qs) {
        const Quat qu = enu_to_ue_rotation(q);
        MJT_CHECK_NEAR(norm(qu), 1.0, 1e-12);
        for (const Vec3& v : vs) {
            const Vec3 a = enu_to_ue_vector(rotate(q, v));
            const Vec3 b = rotate(qu, enu_to_ue_vector(v));
            MJT_CHECK_NEAR(distance(a, b), 0.0, 1e-9);
        }
        MJT_CHECK_NEAR(angle_between(ue_to_enu_rotation(qu), q), 0.0, 1e-7);
    }
}

MJT_TEST(heading_pitch_roll_in_ue_terms) {
    // ENU heading +90 deg (facing north) -> UE yaw -90 (facing -Y, which is north).
    UeRotator r = ue_quat_to_rotator(enu_to_ue_rotation(axis_angle({0, 0, 1}, 90 * kDeg)));
    MJT_CHECK_NEAR(r.yaw_deg, -90.0, 1e-9);
    MJT_CHECK_NEAR(r.pitch_deg, 0.0, 1e-9);
    MJT_CHECK_NEAR(r.roll_deg, 0.0, 1e-9);
    // Heading east -> yaw 0; heading 30 deg north of east -> yaw -30.
    r = ue_quat_to_rotator(enu_to_ue_rotation(axis_angle({0, 0, 1}, 30 * kDeg)));
    MJT_CHECK_NEAR(r.yaw_deg, -30.0, 1e-9);
    // Nose up 10 deg in ENU (negative rotation about body y = left) -> UE pitch +10.
    r = ue_quat_to_rotator(enu_to_ue_rotation(axis_angle({0, 1, 0}, -10 * kDeg)));
    MJT_CHECK_NEAR(r.pitch_deg, 10.0, 1e-9);
    MJT_CHECK_NEAR(r.yaw_deg, 0.0, 1e-9);
    // Right side down 5 deg in ENU (positive rotation about body x = forward: y-left goes up).
    r = ue_quat_to_rotator(enu_to_ue_rotation(axis_angle({1, 0, 0}, 5 * kDeg)));
    // UE roll positive = right wing down (right-hand rotation about X by -roll in UE numbers).
    const Vec3 right_ue = rotate(enu_to_ue_rotation(axis_angle({1, 0, 0}, 5 * kDeg)), {0, 1, 0});
    MJT_CHECK(right_ue.z < 0.0);
    MJT_CHECK_NEAR(r.roll_deg, 5.0, 1e-9);
}

MJT_TEST(rotator_round_trip_matches_ue_formulas) {
    const UeRotator rs[] = {{10, 20, 30}, {-45, 170, -10}, {89, -120, 5}, {0, 180, 0}};
    for (const UeRotator& r : rs) {
        const Quat q = ue_rotator_to_quat(r);
        MJT_CHECK_NEAR(norm(q), 1.0, 1e-12);
        const UeRotator back = ue_quat_to_rotator(q);
        MJT_CHECK_NEAR(back.pitch_deg, r.pitch_deg, 1e-6);
        MJT_CHECK_NEAR(wrap_degrees(back.yaw_deg - r.yaw_deg), 0.0, 1e-6);
        MJT_CHECK_NEAR(wrap_degrees(back.roll_deg - r.roll_deg), 0.0, 1e-6);
        // FRotator::Vector() and FQuat rotating X agree.
        MJT_CHECK_NEAR(distance(rotator_vector(r), rotate(q, {1, 0, 0})), 0.0, 1e-9);
    }
}

MJT_TEST(sun_light_points_from_the_sun_to_the_ground) {
    const double cases[][2] = {{90, 30}, {0, 45}, {180, 10}, {270, 60}, {135, 5}};
    for (const auto& c : cases) {
        const UeRotator r = sun_light_rotator(c[0], c[1]);
        const Vec3 light_dir_ue = rotator_vector(r);
        const Vec3 to_sun_ue = enu_to_ue_vector(sun_direction_enu(c[0], c[1])) * 0.01;
        MJT_CHECK_NEAR(distance(light_dir_ue, to_sun_ue * -1.0), 0.0, 1e-9);
        MJT_CHECK(light_dir_ue.z < 0.0);
    }
    // Sun in the east: the light shines west, along UE -X.
    const UeRotator east = sun_light_rotator(90, 0);
    MJT_CHECK_NEAR(std::fabs(east.yaw_deg), 180.0, 1e-9);
    MJT_CHECK_NEAR(wrap_degrees(540.0), 180.0, 1e-12);
    MJT_CHECK_NEAR(wrap_degrees(-180.0), 180.0, 1e-12);
}

MJT_TEST_MAIN()
