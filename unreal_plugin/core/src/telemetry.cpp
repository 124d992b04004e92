#include "mjt/telemetry.hpp"

#include <algorithm>
#include <cmath>

namespace mjt {

namespace {
constexpr double kTelemetryDegPerRad = 57.29577951308232;

double telemetry_clamp(double v, double lo, double hi) {
    if (!std::isfinite(v)) return lo;
    return std::min(std::max(v, lo), hi);
}
}  // namespace

Attitude attitude_of(const Quat& q_in) {
    const Quat q = normalized(q_in);
    const Vec3 fwd = rotate(q, {1.0, 0.0, 0.0});
    const Vec3 left = rotate(q, {0.0, 1.0, 0.0});
    const Vec3 up = rotate(q, {0.0, 0.0, 1.0});
    Attitude a;
    a.pitch_deg = std::asin(telemetry_clamp(fwd.z, -1.0, 1.0)) * kTelemetryDegPerRad;
    a.roll_deg = std::atan2(left.z, up.z) * kTelemetryDegPerRad;
    a.tilt_deg = std::acos(telemetry_clamp(up.z, -1.0, 1.0)) * kTelemetryDegPerRad;
    return a;
}

icd::EntityTelemetry telemetry_from_pose(const std::string& entity_id, const Vec3& position_m,
                                         const Quat& quat_wxyz, const Vec3& velocity_mps,
                                         double slope_deg) {
    icd::EntityTelemetry t;
    t.entity_id = entity_id;
    t.position_m = position_m;
    t.quat_wxyz = normalized(quat_wxyz);
    t.velocity_mps = velocity_mps;
    t.speed_mps = std::hypot(velocity_mps.x, velocity_mps.y);
    const Attitude a = attitude_of(t.quat_wxyz);
    t.pitch_deg = telemetry_clamp(a.pitch_deg, -90.0, 90.0);
    t.roll_deg = telemetry_clamp(a.roll_deg, -180.0, 180.0);
    t.slope_deg = telemetry_clamp(slope_deg >= 0.0 ? slope_deg : a.tilt_deg, 0.0, 90.0);
    return t;
}

icd::Verdict encode_telemetry_checked(const icd::TelemetryPacket& packet, std::string* out) {
    out->clear();
    const json::Value doc = icd::to_json(packet);
    std::string bytes = json::dump(doc);
    icd::Verdict v = icd::parse_telemetry(bytes, nullptr);
    if (v.ok()) *out = std::move(bytes);
    return v;
}

}  // namespace mjt
