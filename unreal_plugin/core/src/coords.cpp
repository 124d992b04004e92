#include "mjt/coords.hpp"

#include <cmath>

namespace mjt {

namespace {
constexpr double kCoordsPi = 3.14159265358979323846;
constexpr double kCoordsDegPerRad = 180.0 / kCoordsPi;
constexpr double kCoordsRadPerDeg = kCoordsPi / 180.0;
}  // namespace

Vec3 enu_to_ue_position(const Vec3& enu_m, const CoordinateFrame& frame) {
    return enu_to_ue_vector(enu_m - frame.origin_enu_m);
}

Vec3 ue_to_enu_position(const Vec3& ue_cm, const CoordinateFrame& frame) {
    return ue_to_enu_vector(ue_cm) + frame.origin_enu_m;
}

Vec3 enu_to_ue_vector(const Vec3& enu) {
    return {enu.x * kCentimetresPerMetre, -enu.y * kCentimetresPerMetre,
            enu.z * kCentimetresPerMetre};
}

Vec3 ue_to_enu_vector(const Vec3& ue) {
    return {ue.x / kCentimetresPerMetre, -ue.y / kCentimetresPerMetre, ue.z / kCentimetresPerMetre};
}

Quat enu_to_ue_rotation(const Quat& q_enu) {
    const Quat q = normalized(q_enu);
    return {q.w, -q.x, q.y, -q.z};
}

Quat ue_to_enu_rotation(const Quat& q_ue) { return enu_to_ue_rotation(q_ue); }

double wrap_degrees(double deg) {
    double r = std::fmod(deg, 360.0);
    if (r <= -180.0) r += 360.0;
    if (r > 180.0) r -= 360.0;
    return r;
}

UeRotator ue_quat_to_rotator(const Quat& q_in) {
    // Mirrors FQuat::Rotator() in UE's UnrealMath.cpp.
    const Quat q = normalized(q_in);
    const double singularity = q.z * q.x - q.w * q.y;
    const double yaw_y = 2.0 * (q.w * q.z + q.x * q.y);
    const double yaw_x = 1.0 - 2.0 * (q.y * q.y + q.z * q.z);
    const double threshold = 0.4999995;
    UeRotator r;
    r.yaw_deg = std::atan2(yaw_y, yaw_x) * kCoordsDegPerRad;
    if (singularity < -threshold) {
        r.pitch_deg = -90.0;
        r.roll_deg = wrap_degrees(-r.yaw_deg - 2.0 * std::atan2(q.x, q.w) * kCoordsDegPerRad);
    } else if (singularity > threshold) {
        r.pitch_deg = 90.0;
        r.roll_deg = wrap_degrees(r.yaw_deg - 2.0 * std::atan2(q.x, q.w) * kCoordsDegPerRad);
    } else {
        r.pitch_deg = std::asin(2.0 * singularity) * kCoordsDegPerRad;
        r.roll_deg = std::atan2(-2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x * q.x + q.y * q.y)) *
                     kCoordsDegPerRad;
    }
    return r;
}

Quat ue_rotator_to_quat(const UeRotator& r) {
    // Mirrors FRotator::Quaternion() in UE's UnrealMath.cpp.
    const double half = 0.5 * kCoordsRadPerDeg;
    const double sp = std::sin(std::fmod(r.pitch_deg, 360.0) * half);
    const double cp = std::cos(std::fmod(r.pitch_deg, 360.0) * half);
    const double sy = std::sin(std::fmod(r.yaw_deg, 360.0) * half);
    const double cy = std::cos(std::fmod(r.yaw_deg, 360.0) * half);
    const double sr = std::sin(std::fmod(r.roll_deg, 360.0) * half);
    const double cr = std::cos(std::fmod(r.roll_deg, 360.0) * half);
    Quat q;
    q.x = cr * sp * sy - sr * cp * cy;
    q.y = -cr * sp * cy - sr * cp * sy;
    q.z = cr * cp * sy - sr * sp * cy;
    q.w = cr * cp * cy + sr * sp * sy;
    return q;
}

Vec3 sun_direction_enu(double azimuth_deg, double elevation_deg) {
    const double az = azimuth_deg * kCoordsRadPerDeg;
    const double el = elevation_deg * kCoordsRadPerDeg;
    return {std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el)};
}

UeRotator sun_light_rotator(double azimuth_deg, double elevation_deg) {
    UeRotator r;
    r.pitch_deg = -elevation_deg;
    r.yaw_deg = wrap_degrees(azimuth_deg + 90.0);
    r.roll_deg = 0.0;
    return r;
}

}  // namespace mjt
