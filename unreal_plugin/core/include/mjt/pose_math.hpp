// Small vector and quaternion maths for poses: lerp, normalised slerp on the shortest arc.
//
// Quaternions are Hamilton, scalar first (w, x, y, z), the ICD's and MuJoCo's order, and
// rotate body-frame vectors into the world frame: v_world = q * v_body * conj(q).
#pragma once

#include <cmath>

namespace mjt {

struct Vec3 {
    double x = 0.0;
    double y = 0.0;
    double z = 0.0;
};

struct Quat {
    double w = 1.0;
    double x = 0.0;
    double y = 0.0;
    double z = 0.0;
};

inline Vec3 operator+(const Vec3& a, const Vec3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(const Vec3& a, const Vec3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator*(const Vec3& a, double s) { return {a.x * s, a.y * s, a.z * s}; }
inline double norm(const Vec3& a) { return std::sqrt(a.x * a.x + a.y * a.y + a.z * a.z); }
inline double distance(const Vec3& a, const Vec3& b) { return norm(a - b); }
inline Vec3 lerp(const Vec3& a, const Vec3& b, double u) { return a + (b - a) * u; }

inline double dot(const Quat& a, const Quat& b) {
    return a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z;
}
inline double norm(const Quat& q) { return std::sqrt(dot(q, q)); }

/// Unit quaternion; identity for a zero (or non-finite) input.
inline Quat normalized(const Quat& q) {
    const double n = norm(q);
    if (!(n > 1e-12) || !std::isfinite(n)) return Quat{};
    return {q.w / n, q.x / n, q.y / n, q.z / n};
}

inline Quat negated(const Quat& q) { return {-q.w, -q.x, -q.y, -q.z}; }
inline Quat conjugate(const Quat& q) { return {q.w, -q.x, -q.y, -q.z}; }

inline Quat operator*(const Quat& a, const Quat& b) {
    return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

/// Rotates `v` by unit quaternion `q`.
inline Vec3 rotate(const Quat& q, const Vec3& v) {
    const Quat p{0.0, v.x, v.y, v.z};
    const Quat r = q * p * conjugate(q);
    return {r.x, r.y, r.z};
}

/// Rotation about `axis` (need not be unit) by `angle_rad`, right-hand rule.
inline Quat axis_angle(const Vec3& axis, double angle_rad) {
    const double n = norm(axis);
    if (!(n > 0.0)) return Quat{};
    const double s = std::sin(0.5 * angle_rad) / n;
    return {std::cos(0.5 * angle_rad), axis.x * s, axis.y * s, axis.z * s};
}

/// Angle in radians of the rotation taking `a` to `b` (0..pi; q and -q are the same rotation).
inline double angle_between(const Quat& a, const Quat& b) {
    const double d = std::fabs(dot(normalized(a), normalized(b)));
    return 2.0 * std::acos(d > 1.0 ? 1.0 : d);
}

/// Spherical linear interpolation along the shortest arc. `u` outside [0, 1] extrapolates along
/// the same great circle. Inputs need not be unit; the result is unit.
inline Quat slerp(const Quat& a_in, const Quat& b_in, double u) {
    const Quat a = normalized(a_in);
    Quat b = normalized(b_in);
    double d = dot(a, b);
    if (d < 0.0) {  // q and -q are one rotation: take the short way round.
        b = negated(b);
        d = -d;
    }
    if (d > 0.9995) {  // nearly parallel: normalised lerp is exact to ~1e-7 rad.
        return normalized({a.w + (b.w - a.w) * u, a.x + (b.x - a.x) * u, a.y + (b.y - a.y) * u,
                           a.z + (b.z - a.z) * u});
    }
    const double theta = std::acos(d);
    const double s = std::sin(theta);
    const double wa = std::sin((1.0 - u) * theta) / s;
    const double wb = std::sin(u * theta) / s;
    return normalized({wa * a.w + wb * b.w, wa * a.x + wb * b.x, wa * a.y + wb * b.y,
                       wa * a.z + wb * b.z});
}

/// Yaw (heading) of a rotation about +z in radians, (-pi, pi]: atan2 of the rotated body x axis.
inline double yaw_of(const Quat& q) {
    const Vec3 fwd = rotate(normalized(q), Vec3{1.0, 0.0, 0.0});
    return std::atan2(fwd.y, fwd.x);
}

}  // namespace mjt
