// The ICD (bridge/schemas/*.json, generated from mjtestbed/icd.py) as C++ structs, with the
// same validation rules and the same drop reasons as the Python receivers.
//
// Rules mirrored: extra fields forbidden; floats finite (integers accepted for floats, never
// booleans); integers must be integer literals; enums take only their listed strings;
// schema_version must be present and "1.0" or "1.1" (senders write "1.1"); ids are 1-64 printable ASCII characters;
// fuel in [0, 100], ammo >= 0; unit quaternions (|norm - 1| <= 1e-3); world bounds ordered;
// every entity position inside the world bounds; unique entity ids; SutCommand has exactly one
// complete control mode. A drop is classified as Python's `_classify` does: any non-finite
// float -> "nan", else any schema_version error -> "version", else "schema_invalid".
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mjt/json.hpp"
#include "mjt/pose_math.hpp"

namespace mjt {
namespace icd {

constexpr const char* kSchemaVersion = "1.1";  ///< what this code writes
/// What receivers accept: the same MAJOR, every MINOR up to kSchemaVersion.
constexpr const char* kAcceptedSchemaVersions[] = {"1.0", "1.1"};
constexpr std::size_t kMaxDatagramBytes = 65507;
/// Largest manifest JSON; over one datagram it travels as numbered parts (mjt/fragment.hpp).
constexpr std::size_t kMaxManifestBytes = 8u * 1024u * 1024u;
constexpr double kQuatNormTolerance = 1e-3;
constexpr std::size_t kMaxIdLength = 64;
constexpr std::size_t kMaxEntities = 10000;
constexpr std::int64_t kMaxTick = 9007199254740992LL;  // 2**53

/// Why a datagram was refused; the strings are Python's `DropReason` values. The last five are
/// those of fragmented manifests: stale, duplicate and bad_part refuse a part; incomplete and
/// digest a manifest whose parts were discarded (mjt/fragment.hpp).
enum class DropReason {
    None, Oversized, NonUtf8, Truncated, MalformedJson, Nan, Version, SchemaInvalid,
    Stale, Duplicate, BadPart, Incomplete, Digest
};
constexpr int kDropReasonCount = 13;
const char* to_string(DropReason r);

enum class EntityKind { TrackedVehicle, WheeledVehicle, SupplyDepot, Threat, Obstacle, Waypoint, Goal, ForeignEntity };
enum class OperationalStatus { Nominal, Critical, Resupplying, Disabled };
enum class ThreatLevel { Low, Elevated, High };
enum class TelemetrySource { Mujoco, Chaos };
enum class EventTopic { EnvironmentUpdate, ThreatVector };

const char* to_string(EntityKind v);
const char* to_string(OperationalStatus v);
const char* to_string(ThreatLevel v);
const char* to_string(TelemetrySource v);
const char* to_string(EventTopic v);

/// Header of every message.
struct Header {
    std::string schema_version = kSchemaVersion;
    std::string scenario_id;
    std::int64_t tick = 0;
    double sim_time_s = 0.0;
};

struct WorldBounds {
    double x_min_m = 0.0, y_min_m = 0.0, x_max_m = 0.0, y_max_m = 0.0, z_min_m = 0.0, z_max_m = 0.0;
    bool contains(const Vec3& p) const {
        return x_min_m <= p.x && p.x <= x_max_m && y_min_m <= p.y && p.y <= y_max_m &&
               z_min_m <= p.z && p.z <= z_max_m;
    }
};

struct EnvironmentState {
    double time_of_day_h = 12.0;      ///< [0, 24)
    double visibility_m = 10000.0;    ///< > 0
    double fog_density = 0.0;         ///< [0, 1]
    double sun_azimuth_deg = 0.0;     ///< [0, 360), clockwise from north
    double sun_elevation_deg = 45.0;  ///< [-90, 90]
    ThreatLevel threat_level = ThreatLevel::Low;
    std::optional<double> precipitation_mm_h;     ///< [0, 500] mm/h; episodes with weather
    std::optional<std::int64_t> terrain_revision; ///< >= 0; episodes with weather
};

struct ActiveConstraints {
    double interdiction_rate = 0.0;
    std::int64_t latency_ticks = 0;
    double fuel_leak_pct_per_tick = 0.0;
    double speed_limit_factor = 1.0;
};

struct EntityState {
    std::string id;
    EntityKind kind = EntityKind::TrackedVehicle;
    Vec3 position_m;
    Quat quat_wxyz;
    Vec3 velocity_mps;
    double fuel_pct = 100.0;
    std::int64_t ammo = 0;
    OperationalStatus status = OperationalStatus::Nominal;
    std::optional<double> speed_mps;
    std::optional<double> slope_deg;
    std::optional<double> heading_deg;
};

/// Where the world frame is on the Earth (WGS-84), optional in a manifest.
struct GeoOrigin {
    double lat_deg = 0.0;  ///< [-90, 90]
    double lon_deg = 0.0;  ///< [-180, 180]
    double alt_m = 0.0;
    std::string crs;  ///< PROJ string, EPSG code or WKT, 1-4096 characters
};

struct ScenarioManifest {
    Header header;
    WorldBounds world_bounds;
    EnvironmentState environment;
    std::vector<EntityState> entities;
    ActiveConstraints constraints;
    std::optional<GeoOrigin> geo_origin;
};

struct EntityTelemetry {
    std::string entity_id;
    Vec3 position_m;
    Quat quat_wxyz;
    Vec3 velocity_mps;
    double speed_mps = 0.0;
    double slope_deg = 0.0;
    double pitch_deg = 0.0;  ///< nose up positive
    double roll_deg = 0.0;   ///< right side down positive
    double slip_left = 0.0;
    double slip_right = 0.0;
    std::int64_t hull_collision_count = 0;
    double hull_max_force_n = 0.0;
    std::vector<std::string> hull_collision_geoms;
    std::int64_t wheel_contacts = 0;
    bool immobilised = false;
};

struct TelemetryPacket {
    Header header;
    TelemetrySource source = TelemetrySource::Chaos;
    std::vector<EntityTelemetry> entities;
};

struct SutCommand {
    Header header;
    std::string entity_id;
    std::optional<double> left_track_mps, right_track_mps, speed_mps, yaw_rate_rps;
    std::optional<std::pair<double, double>> waypoint_m;
    bool request_resupply = false;
};

struct EventPayload {
    std::optional<ThreatLevel> threat_level;
    std::optional<double> visibility_m, fog_density, interdiction_rate, precipitation_mm_h;
    std::optional<std::pair<double, double>> position_m;
    std::optional<double> radius_m;
    std::optional<std::string> note;
};

struct Event {
    Header header;
    std::int64_t event_id = 0;
    EventTopic topic = EventTopic::EnvironmentUpdate;
    std::string event_type;
    EventPayload payload;
};

/// Verdict on one message: `reason == None` when valid.
struct Verdict {
    DropReason reason = DropReason::None;
    std::string error;  ///< "entities.0.fuel_pct=-3.0: Input should be greater than or equal to 0"
    bool ok() const { return reason == DropReason::None; }
};

/// Bytes of one datagram -> message. Checks size, UTF-8, JSON, then the schema.
Verdict parse_manifest(std::string_view bytes, ScenarioManifest* out);
/// The same for a manifest reassembled from parts (up to `max_bytes`, e.g. kMaxManifestBytes).
Verdict parse_manifest(std::string_view bytes, ScenarioManifest* out, std::size_t max_bytes);
Verdict parse_telemetry(std::string_view bytes, TelemetryPacket* out);
Verdict parse_command(std::string_view bytes, SutCommand* out);
Verdict parse_event(std::string_view bytes, Event* out);

/// Already-parsed JSON -> message (the Unreal layer parses with FJsonSerializer and converts).
Verdict validate_manifest(const json::Value& root, ScenarioManifest* out);
Verdict validate_telemetry(const json::Value& root, TelemetryPacket* out);
Verdict validate_command(const json::Value& root, SutCommand* out);
Verdict validate_event(const json::Value& root, Event* out);

/// Message kinds, for tools that validate files of any type.
enum class MessageType { Manifest, Telemetry, Command, Event };
const char* to_string(MessageType t);
/// "manifest"/"ScenarioManifest", "telemetry"/"TelemetryPacket", ... -> type; false if unknown.
bool message_type_from_name(std::string_view name, MessageType* out);
/// Validates bytes as the given type without keeping the result.
Verdict check_message(MessageType type, std::string_view bytes);

/// Wire JSON of a message, in the field order and with the defaults of mjtestbed/icd.py
/// (optional fields that are absent are omitted). The caller validates first.
std::string encode_manifest(const ScenarioManifest& m);
std::string encode_telemetry(const TelemetryPacket& p);
json::Value to_json(const ScenarioManifest& m);
json::Value to_json(const TelemetryPacket& p);

}  // namespace icd
}  // namespace mjt
