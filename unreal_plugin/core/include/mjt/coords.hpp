// ENU metres (the ICD's world frame) <-> Unreal Engine's left-handed centimetres.
//
// The mapping (the same one Cesium for Unreal uses at its georeference origin):
//
//     UE X = +East  * 100      (UE forward)
//     UE Y = -North * 100      (UE right = south; this flip is the handedness change)
//     UE Z = +Up    * 100
//
// plus an optional world origin (ENU metres) subtracted first, so a map whose origin is far
// from (0, 0) still lands near the UE origin where float precision is good.
//
// Rotations. The ICD's quaternion (w, x, y, z) rotates the vehicle body frame (x forward, y
// left, z up: REP-103/MuJoCo) into ENU. UE actors are x forward, y right, z up. Both frames
// change by the same reflection M = diag(1, -1, 1), so the UE rotation matrix is
// R_ue = M R_enu M, whose quaternion is
//
//     q_ue = (w, -x, y, -z)        i.e. FQuat(X = -x, Y = y, Z = -z, W = w)
//
// (a reflection keeps the angle and maps the axis a to -M a). A vehicle heading psi
// anticlockwise from east in ENU has UE yaw -psi: ENU heading north (+90 deg) is UE yaw -90 deg,
// pointing along UE -Y, which is north. Pitch nose-up stays nose-up; roll right-side-down stays.
#pragma once

#include "mjt/pose_math.hpp"

namespace mjt {

constexpr double kCentimetresPerMetre = 100.0;

struct CoordinateFrame {
    /// ENU point (metres) that maps to the UE origin.
    Vec3 origin_enu_m;
};

/// ENU metres -> UE centimetres.
Vec3 enu_to_ue_position(const Vec3& enu_m, const CoordinateFrame& frame = CoordinateFrame{});
/// UE centimetres -> ENU metres (inverse of enu_to_ue_position).
Vec3 ue_to_enu_position(const Vec3& ue_cm, const CoordinateFrame& frame = CoordinateFrame{});
/// ENU velocity or other free vector, m/s -> UE cm/s (no origin shift).
Vec3 enu_to_ue_vector(const Vec3& enu);
Vec3 ue_to_enu_vector(const Vec3& ue);
/// Body->ENU quaternion (wxyz) -> body->UE quaternion (wxyz; build FQuat(x, y, z, w) from it).
Quat enu_to_ue_rotation(const Quat& q_enu);
/// Inverse of enu_to_ue_rotation (the map is an involution).
Quat ue_to_enu_rotation(const Quat& q_ue);

/// An FRotator's three angles, degrees, UE conventions (pitch about Y nose-up positive, yaw
/// about Z from X towards Y, roll about X).
struct UeRotator {
    double pitch_deg = 0.0;
    double yaw_deg = 0.0;
    double roll_deg = 0.0;
};

/// The same decomposition UE's FQuat::Rotator() makes (Z-Y-X intrinsic, UE sign conventions).
UeRotator ue_quat_to_rotator(const Quat& q_ue);
/// UE's FRotator::Quaternion().
Quat ue_rotator_to_quat(const UeRotator& r);

/// Rotation for the directional light (it shines along its +X) given the sun's compass azimuth
/// (degrees clockwise from north: 90 = sun in the east) and elevation above the horizon
/// (degrees). The light points from the sun to the ground: pitch = -elevation,
/// yaw = azimuth + 90 (wrapped to (-180, 180]).
UeRotator sun_light_rotator(double azimuth_deg, double elevation_deg);

/// Unit vector from the ground towards the sun in ENU.
Vec3 sun_direction_enu(double azimuth_deg, double elevation_deg);

/// Wraps an angle in degrees into (-180, 180].
double wrap_degrees(double deg);

}  // namespace mjt
