// Telemetry packets (UDP 3001) from poses: what a Chaos-physics Unreal client, or the mirror
// tool closing a SIL loop, reports back to the kernel.
#pragma once

#include <string>

#include "mjt/icd.hpp"
#include "mjt/pose_math.hpp"

namespace mjt {

/// Hull pitch (nose up positive) and roll (right side down positive), degrees, of a body->ENU
/// quaternion whose body frame is x forward, y left, z up: the ICD's EntityTelemetry angles.
struct Attitude {
    double pitch_deg = 0.0;
    double roll_deg = 0.0;
    double tilt_deg = 0.0;  ///< Angle between the hull's up axis and ENU up, [0, 180].
};
Attitude attitude_of(const Quat& q_body_to_enu);

/// One entity's telemetry from its pose and velocity. Slope is `slope_deg` when given (>= 0),
/// else the hull tilt; slips, collisions and wheel contacts are the caller's to fill in.
/// Values are clamped into the ICD's ranges so that the packet validates.
icd::EntityTelemetry telemetry_from_pose(const std::string& entity_id, const Vec3& position_m,
                                         const Quat& quat_wxyz, const Vec3& velocity_mps,
                                         double slope_deg = -1.0);

/// Encodes a packet to wire JSON after validating it with the same rules receivers apply
/// (including the 65,507-byte datagram limit). On failure `out` is left empty.
icd::Verdict encode_telemetry_checked(const icd::TelemetryPacket& packet, std::string* out);

}  // namespace mjt
