#include "mjt/icd.hpp"

#include <cmath>
#include <initializer_list>
#include <limits>
#include <set>

namespace mjt {
namespace icd {

const char* to_string(DropReason r) {
    switch (r) {
        case DropReason::None: return "ok";
        case DropReason::Oversized: return "oversized";
        case DropReason::NonUtf8: return "non_utf8";
        case DropReason::Truncated: return "truncated";
        case DropReason::MalformedJson: return "malformed_json";
        case DropReason::Nan: return "nan";
        case DropReason::Version: return "version";
        case DropReason::SchemaInvalid: return "schema_invalid";
        case DropReason::Stale: return "stale";
        case DropReason::Duplicate: return "duplicate";
        case DropReason::BadPart: return "bad_part";
        case DropReason::Incomplete: return "incomplete";
        case DropReason::Digest: return "digest";
    }
    return "unknown";
}

namespace {

template <typename E>
struct EnumName {
    E value;
    const char* name;
};

const EnumName<EntityKind> kEntityKinds[] = {
    {EntityKind::TrackedVehicle, "TRACKED_VEHICLE"}, {EntityKind::WheeledVehicle, "WHEELED_VEHICLE"},
    {EntityKind::SupplyDepot, "SUPPLY_DEPOT"},       {EntityKind::Threat, "THREAT"},
    {EntityKind::Obstacle, "OBSTACLE"},              {EntityKind::Waypoint, "WAYPOINT"},
    {EntityKind::Goal, "GOAL"},                      {EntityKind::ForeignEntity, "FOREIGN_ENTITY"},
};
const EnumName<OperationalStatus> kStatuses[] = {
    {OperationalStatus::Nominal, "NOMINAL"},
    {OperationalStatus::Critical, "CRITICAL"},
    {OperationalStatus::Resupplying, "RESUPPLYING"},
    {OperationalStatus::Disabled, "DISABLED"},
};
const EnumName<ThreatLevel> kThreatLevels[] = {
    {ThreatLevel::Low, "LOW"}, {ThreatLevel::Elevated, "ELEVATED"}, {ThreatLevel::High, "HIGH"}};
const EnumName<TelemetrySource> kSources[] = {{TelemetrySource::Mujoco, "MUJOCO"},
                                              {TelemetrySource::Chaos, "CHAOS"}};
const EnumName<EventTopic> kTopics[] = {{EventTopic::EnvironmentUpdate, "ENVIRONMENT_UPDATE"},
                                        {EventTopic::ThreatVector, "THREAT_VECTOR"}};

template <typename E, std::size_t N>
const char* icd_enum_name(const EnumName<E> (&table)[N], E v) {
    for (const auto& e : table) {
        if (e.value == v) return e.name;
    }
    return "UNKNOWN";
}

}  // namespace

const char* to_string(EntityKind v) { return icd_enum_name(kEntityKinds, v); }
const char* to_string(OperationalStatus v) { return icd_enum_name(kStatuses, v); }
const char* to_string(ThreatLevel v) { return icd_enum_name(kThreatLevels, v); }
const char* to_string(TelemetrySource v) { return icd_enum_name(kSources, v); }
const char* to_string(EventTopic v) { return icd_enum_name(kTopics, v); }

const char* to_string(MessageType t) {
    switch (t) {
        case MessageType::Manifest: return "ScenarioManifest";
        case MessageType::Telemetry: return "TelemetryPacket";
        case MessageType::Command: return "SutCommand";
        case MessageType::Event: return "Event";
    }
    return "unknown";
}

bool message_type_from_name(std::string_view name, MessageType* out) {
    if (name == "manifest" || name == "ScenarioManifest" || name == "scenario_manifest") {
        *out = MessageType::Manifest;
    } else if (name == "telemetry" || name == "TelemetryPacket" || name == "telemetry_packet") {
        *out = MessageType::Telemetry;
    } else if (name == "command" || name == "SutCommand" || name == "sut_command") {
        *out = MessageType::Command;
    } else if (name == "event" || name == "Event") {
        *out = MessageType::Event;
    } else {
        return false;
    }
    return true;
}

namespace {

using json::Type;
using json::Value;

enum class ErrorKind { Other, NonFinite, Version };

struct FieldError {
    std::string loc;
    std::string shown;  // the offending input, abbreviated
    std::string msg;
    ErrorKind kind;
};

std::string icd_show(const Value& v) {
    switch (v.type()) {
        case Type::Null: return "None";
        case Type::Bool: return v.as_bool() ? "True" : "False";
        case Type::Number: {
            if (v.is_integer_literal()) return std::to_string(v.as_int());
            const double d = v.as_double();
            if (std::isnan(d)) return "nan";
            if (std::isinf(d)) return d > 0 ? "inf" : "-inf";
            std::string s;
            json::append_double(s, d);
            return s;
        }
        case Type::String: {
            std::string s = "'" + v.as_string() + "'";
            if (s.size() > 60) s = s.substr(0, 57) + "...";
            return s;
        }
        case Type::Array: return "list";
        case Type::Object: return "dict";
    }
    return "?";
}

std::string icd_num(double d) {
    std::string s;
    json::append_double(s, d);
    // Python prints integral bounds of float fields as "0.0" but of int fields as "0"; callers
    // pass the form they want through icd_bound().
    return s;
}

// Python's str() of a bound: ints without a fraction.
std::string icd_bound(double d) {
    if (d == std::floor(d) && std::fabs(d) < 1e15) return std::to_string(static_cast<long long>(d));
    return icd_num(d);
}

struct Range {
    double lo = -std::numeric_limits<double>::infinity();
    bool lo_strict = false;
    double hi = std::numeric_limits<double>::infinity();
    bool hi_strict = false;
};
Range icd_any() { return Range{}; }
Range icd_ge(double lo) {
    Range r;
    r.lo = lo;
    return r;
}
Range icd_gt(double lo) {
    Range r = icd_ge(lo);
    r.lo_strict = true;
    return r;
}
Range icd_between(double lo, double hi) {
    Range r;
    r.lo = lo;
    r.hi = hi;
    return r;
}
Range icd_ge_lt(double lo, double hi) {
    Range r = icd_between(lo, hi);
    r.hi_strict = true;
    return r;
}

// Counts code points (Python's len of str) of valid UTF-8.
std::size_t icd_codepoints(const std::string& s) {
    std::size_t n = 0;
    for (const char c : s) {
        if ((static_cast<unsigned char>(c) & 0xC0) != 0x80) ++n;
    }
    return n;
}

bool icd_printable_ascii(const std::string& s) {
    for (const char c : s) {
        if (c < '!' || c > '~') return false;
    }
    return true;
}

bool icd_upper_snake(const std::string& s) {
    // ^[A-Z][A-Z0-9]*(_[A-Z0-9]+)*$
    if (s.empty() || s[0] < 'A' || s[0] > 'Z') return false;
    bool after_underscore = false;
    for (std::size_t i = 1; i < s.size(); ++i) {
        const char c = s[i];
        const bool alnum = (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9');
        if (c == '_') {
            if (after_underscore) return false;
            after_underscore = true;
        } else if (alnum) {
            after_underscore = false;
        } else {
            return false;
        }
    }
    return !after_underscore;
}

class Errors {
public:
    void add(std::string loc, const Value* input, std::string msg, ErrorKind kind = ErrorKind::Other) {
        list_.push_back({std::move(loc), input ? icd_show(*input) : std::string(), std::move(msg), kind});
    }
    bool empty() const { return list_.empty(); }
    std::size_t size() const { return list_.size(); }

    Verdict verdict(const char* model) const {
        Verdict v;
        if (list_.empty()) return v;
        v.reason = DropReason::SchemaInvalid;
        for (const auto& e : list_) {
            if (e.kind == ErrorKind::Version && v.reason == DropReason::SchemaInvalid) v.reason = DropReason::Version;
        }
        for (const auto& e : list_) {
            if (e.kind == ErrorKind::NonFinite) v.reason = DropReason::Nan;
        }
        v.error = std::string(model) + ": ";
        const std::size_t limit = 3;
        for (std::size_t i = 0; i < list_.size() && i < limit; ++i) {
            if (i) v.error += "; ";
            const auto& e = list_[i];
            v.error += (e.loc.empty() ? std::string("<message>") : e.loc);
            if (!e.shown.empty()) v.error += "=" + e.shown;
            v.error += ": " + e.msg;
        }
        if (list_.size() > limit) v.error += "; and " + std::to_string(list_.size() - limit) + " more";
        return v;
    }

private:
    std::vector<FieldError> list_;
};

std::string icd_join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
}

// Where a value sits ("entities.3.position_m.1"), built as a string only when an error needs it.
struct LocRef {
    const std::string* path = nullptr;
    const char* key = nullptr;
    long index = -1;
    LocRef at(long i) const { return LocRef{path, key, i}; }
    std::string str() const {
        std::string s = path ? *path : std::string();
        if (key) s = icd_join(s, key);
        if (index >= 0) s = icd_join(s, std::to_string(index));
        return s;
    }
};

bool icd_check_range(Errors& errs, const LocRef& loc, const Value& v, double d, const Range& r) {
    if (r.lo_strict ? !(d > r.lo) : !(d >= r.lo)) {
        errs.add(loc.str(), &v, std::string("Input should be greater than ") + (r.lo_strict ? "" : "or equal to ") + icd_bound(r.lo));
        return false;
    }
    if (r.hi_strict ? !(d < r.hi) : !(d <= r.hi)) {
        errs.add(loc.str(), &v, std::string("Input should be less than ") + (r.hi_strict ? "" : "or equal to ") + icd_bound(r.hi));
        return false;
    }
    return true;
}

// A finite float from JSON: a number (integer literals too), never a boolean.
bool icd_float_value(Errors& errs, const LocRef& loc, const Value& v, const Range& r, double* out) {
    if (!v.is_number()) {
        errs.add(loc.str(), &v, "Input should be a valid number");
        return false;
    }
    const double d = v.as_double();
    if (!std::isfinite(d)) {
        errs.add(loc.str(), &v, "Input should be a finite number", ErrorKind::NonFinite);
        return false;
    }
    if (!icd_check_range(errs, loc, v, d, r)) return false;
    *out = d;
    return true;
}

struct IntRange {
    std::int64_t lo = std::numeric_limits<std::int64_t>::min();
    std::int64_t hi = std::numeric_limits<std::int64_t>::max();
};
IntRange icd_int_ge(std::int64_t lo) {
    IntRange r;
    r.lo = lo;
    return r;
}
IntRange icd_int_between(std::int64_t lo, std::int64_t hi) { return IntRange{lo, hi}; }

bool icd_int_value(Errors& errs, const LocRef& loc, const Value& v, const IntRange& r, std::int64_t* out) {
    if (!v.is_number() || !v.is_integer_literal()) {
        errs.add(loc.str(), &v, "Input should be a valid integer");
        return false;
    }
    const std::int64_t i = v.as_int();
    if (i < r.lo) {
        errs.add(loc.str(), &v, "Input should be greater than or equal to " + std::to_string(r.lo));
        return false;
    }
    if (i > r.hi) {
        errs.add(loc.str(), &v, "Input should be less than or equal to " + std::to_string(r.hi));
        return false;
    }
    *out = i;
    return true;
}

/// Reads the members of one JSON object against a model, recording which keys were used.
class ObjectReader {
public:
    ObjectReader(const Value& obj, std::string path, Errors& errs) : obj_(obj), path_(std::move(path)), errs_(errs) {}

    const Value* get(const char* key, bool required) {
        // Senders write the members in the order the getters ask for them: the search starts
        // after the last match, so a manifest's thousand entities cost one compare a field.
        const std::string_view k(key);
        const std::vector<json::Member>& members = obj_.members();
        const std::size_t n = members.size();
        for (std::size_t j = 0; j < n; ++j) {
            const std::size_t i = cursor_ + j < n ? cursor_ + j : cursor_ + j - n;
            if (members[i].first == k) {
                cursor_ = i + 1 < n ? i + 1 : 0;
                mark_used(i);
                return &members[i].second;
            }
        }
        if (required) errs_.add(icd_join(path_, key), nullptr, "Field required");
        return nullptr;
    }
    LocRef loc(const char* key) const { return LocRef{&path_, key, -1}; }

    void float_field(const char* key, double* out, const Range& r, bool required = true) {
        const Value* v = get(key, required);
        if (v) icd_float_value(errs_, loc(key), *v, r, out);
    }
    void opt_float(const char* key, std::optional<double>* out, const Range& r) {
        const Value* v = get(key, false);
        if (!v || v->is_null()) return;
        double d = 0.0;
        if (icd_float_value(errs_, loc(key), *v, r, &d)) *out = d;
    }
    void int_field(const char* key, std::int64_t* out, const IntRange& r, bool required = true) {
        const Value* v = get(key, required);
        if (v) icd_int_value(errs_, loc(key), *v, r, out);
    }
    void opt_int(const char* key, std::optional<std::int64_t>* out, const IntRange& r) {
        const Value* v = get(key, false);
        if (!v || v->is_null()) return;
        std::int64_t i = 0;
        if (icd_int_value(errs_, loc(key), *v, r, &i)) *out = i;
    }
    void bool_field(const char* key, bool* out, bool required = true) {
        const Value* v = get(key, required);
        if (!v) return;
        if (!v->is_bool()) {
            errs_.add(loc(key).str(), v, "Input should be a valid boolean");
            return;
        }
        *out = v->as_bool();
    }
    bool string_value(const LocRef& l, const Value& v, std::size_t min_len, std::size_t max_len, std::string* out) {
        if (!v.is_string()) {
            errs_.add(l.str(), &v, "Input should be a valid string");
            return false;
        }
        const std::size_t n = icd_codepoints(v.as_string());
        if (n < min_len) {
            errs_.add(l.str(), &v, "String should have at least " + std::to_string(min_len) + " character" + (min_len == 1 ? "" : "s"));
            return false;
        }
        if (n > max_len) {
            errs_.add(l.str(), &v, "String should have at most " + std::to_string(max_len) + " characters");
            return false;
        }
        *out = v.as_string();
        return true;
    }
    void identifier(const char* key, std::string* out) {
        const Value* v = get(key, true);
        if (!v) return;
        std::string s;
        if (!string_value(loc(key), *v, 1, kMaxIdLength, &s)) return;
        if (!icd_printable_ascii(s)) {
            errs_.add(loc(key).str(), v, "String should match pattern '^[!-~]+$'");
            return;
        }
        *out = s;
    }
    template <typename E, std::size_t N>
    bool enum_value(const LocRef& l, const Value& v, const EnumName<E> (&table)[N], E* out) {
        if (v.is_string()) {
            for (const auto& e : table) {
                if (v.as_string() == e.name) {
                    *out = e.value;
                    return true;
                }
            }
        }
        std::string msg = "Input should be ";
        for (std::size_t i = 0; i < N; ++i) {
            if (i) msg += (i + 1 == N) ? " or " : ", ";
            msg += std::string("'") + table[i].name + "'";
        }
        errs_.add(l.str(), &v, msg);
        return false;
    }
    template <typename E, std::size_t N>
    void enum_field(const char* key, const EnumName<E> (&table)[N], E* out, bool required = true) {
        const Value* v = get(key, required);
        if (v) enum_value(loc(key), *v, table, out);
    }
    template <typename E, std::size_t N>
    void opt_enum(const char* key, const EnumName<E> (&table)[N], std::optional<E>* out) {
        const Value* v = get(key, false);
        if (!v || v->is_null()) return;
        E e{};
        if (enum_value(loc(key), *v, table, &e)) *out = e;
    }
    // Fixed-length array of finite floats (Python's tuple[float, ...]).
    bool float_array(const char* key, std::size_t n, double* out, bool required = true) {
        const Value* v = get(key, required);
        if (!v) return false;
        return float_array_value(loc(key), *v, n, out);
    }
    bool float_array_value(const LocRef& l, const Value& v, std::size_t n, double* out) {
        if (!v.is_array()) {
            errs_.add(l.str(), &v, "Input should be a valid tuple");
            return false;
        }
        if (v.items().size() != n) {
            errs_.add(l.str(), &v, "Tuple should have " + std::to_string(n) + " items, not " + std::to_string(v.items().size()));
            return false;
        }
        bool ok = true;
        for (std::size_t i = 0; i < n; ++i) {
            ok = icd_float_value(errs_, l.at(static_cast<long>(i)), v.items()[i], icd_any(), &out[i]) && ok;
        }
        return ok;
    }
    void vec3(const char* key, Vec3* out, bool required = true) {
        double a[3] = {out->x, out->y, out->z};
        if (float_array(key, 3, a, required)) *out = {a[0], a[1], a[2]};
    }
    void quat(const char* key, Quat* out, bool required = true) {
        double a[4] = {out->w, out->x, out->y, out->z};
        if (float_array(key, 4, a, required)) *out = {a[0], a[1], a[2], a[3]};
    }
    void opt_vec2(const char* key, std::optional<std::pair<double, double>>* out) {
        const Value* v = get(key, false);
        if (!v || v->is_null()) return;
        double a[2] = {0.0, 0.0};
        if (float_array_value(loc(key), *v, 2, a)) *out = std::make_pair(a[0], a[1]);
    }
    const Value* object(const char* key, bool required = true) {
        const Value* v = get(key, required);
        if (!v) return nullptr;
        if (!v->is_object()) {
            errs_.add(loc(key).str(), v, "Input should be an object");
            return nullptr;
        }
        return v;
    }
    const Value* array(const char* key, std::size_t max_items, bool required = true) {
        const Value* v = get(key, required);
        if (!v) return nullptr;
        if (!v->is_array()) {
            errs_.add(loc(key).str(), v, "Input should be a valid tuple");
            return nullptr;
        }
        if (v->items().size() > max_items) {
            errs_.add(loc(key).str(), v, "Tuple should have at most " + std::to_string(max_items) + " items after validation, not " + std::to_string(v->items().size()));
            return nullptr;
        }
        return v;
    }
    /// Reports every member that no getter asked for.
    void forbid_extra() {
        const std::vector<json::Member>& members = obj_.members();
        for (std::size_t i = 0; i < members.size(); ++i) {
            if (!used(i)) errs_.add(icd_join(path_, members[i].first), &members[i].second, "Extra inputs are not permitted");
        }
    }
    Errors& errors() { return errs_; }
    const std::string& path() const { return path_; }

private:
    const Value& obj_;
    std::string path_;
    Errors& errs_;
    // Which members a getter asked for (keys are unique: the parser keeps one of a repeated key).
    void mark_used(std::size_t i) {
        if (i < 64) {
            used_low_ |= std::uint64_t{1} << i;
            return;
        }
        if (used_high_.size() < obj_.members().size() - 64) used_high_.resize(obj_.members().size() - 64, false);
        used_high_[i - 64] = true;
    }
    bool used(std::size_t i) const {
        if (i < 64) return (used_low_ >> i) & 1u;
        return i - 64 < used_high_.size() && used_high_[i - 64];
    }
    std::size_t cursor_ = 0;
    std::uint64_t used_low_ = 0;
    std::vector<bool> used_high_;
};

bool icd_is_object(const Value& v, const std::string& loc, Errors& errs) {
    if (v.is_object()) return true;
    errs.add(loc, &v, "Input should be an object");
    return false;
}

void icd_read_header(ObjectReader& r, Header* h) {
    const Value* v = r.get("schema_version", false);
    if (v) {
        bool accepted = false;
        for (const char* version : kAcceptedSchemaVersions) accepted = accepted || (v->is_string() && v->as_string() == version);
        if (!accepted) {
            r.errors().add("schema_version", v, "Input should be '1.0' or '1.1'", ErrorKind::Version);
        } else {
            h->schema_version = v->as_string();
        }
    }
    r.identifier("scenario_id", &h->scenario_id);
    r.int_field("tick", &h->tick, icd_int_between(0, kMaxTick));
    r.float_field("sim_time_s", &h->sim_time_s, icd_ge(0.0));
}

bool icd_quat_is_unit(const Quat& q, const std::string& loc, Errors& errs) {
    const double n = norm(q);
    if (std::fabs(n - 1.0) > kQuatNormTolerance) {
        std::string shown = "[";
        const double c[4] = {q.w, q.x, q.y, q.z};
        for (int i = 0; i < 4; ++i) {
            if (i) shown += ", ";
            shown += icd_num(c[i]);
        }
        errs.add(loc, nullptr, "Value error, " + loc.substr(loc.rfind('.') + 1) + "=" + shown + "] has norm " + icd_num(n) +
                                   "; a unit quaternion (w, x, y, z) is required");
        return false;
    }
    return true;
}

void icd_read_world_bounds(const Value& v, Errors& errs, WorldBounds* b) {
    if (!icd_is_object(v, "world_bounds", errs)) return;
    ObjectReader r(v, "world_bounds", errs);
    const std::size_t before = errs.size();
    r.float_field("x_min_m", &b->x_min_m, icd_any());
    r.float_field("y_min_m", &b->y_min_m, icd_any());
    r.float_field("x_max_m", &b->x_max_m, icd_any());
    r.float_field("y_max_m", &b->y_max_m, icd_any());
    r.float_field("z_min_m", &b->z_min_m, icd_any());
    r.float_field("z_max_m", &b->z_max_m, icd_any());
    r.forbid_extra();
    if (errs.size() != before) return;
    const struct {
        const char* lo;
        double lv;
        const char* hi;
        double hv;
    } pairs[] = {{"x_min_m", b->x_min_m, "x_max_m", b->x_max_m},
                 {"y_min_m", b->y_min_m, "y_max_m", b->y_max_m},
                 {"z_min_m", b->z_min_m, "z_max_m", b->z_max_m}};
    for (const auto& p : pairs) {
        if (!(p.lv < p.hv)) {
            errs.add("world_bounds", nullptr, std::string("Value error, ") + p.lo + "=" + icd_num(p.lv) + " must be below " + p.hi + "=" + icd_num(p.hv));
            return;
        }
    }
}

void icd_read_environment(const Value& v, Errors& errs, EnvironmentState* e) {
    if (!icd_is_object(v, "environment", errs)) return;
    ObjectReader r(v, "environment", errs);
    r.float_field("time_of_day_h", &e->time_of_day_h, icd_ge_lt(0.0, 24.0));
    r.float_field("visibility_m", &e->visibility_m, icd_gt(0.0));
    r.float_field("fog_density", &e->fog_density, icd_between(0.0, 1.0));
    r.float_field("sun_azimuth_deg", &e->sun_azimuth_deg, icd_ge_lt(0.0, 360.0));
    r.float_field("sun_elevation_deg", &e->sun_elevation_deg, icd_between(-90.0, 90.0));
    r.enum_field("threat_level", kThreatLevels, &e->threat_level);
    r.opt_float("precipitation_mm_h", &e->precipitation_mm_h, icd_between(0.0, 500.0));
    r.opt_int("terrain_revision", &e->terrain_revision, icd_int_ge(0));
    r.forbid_extra();
}

void icd_read_geo_origin(const Value& v, Errors& errs, GeoOrigin* g) {
    if (!icd_is_object(v, "geo_origin", errs)) return;
    ObjectReader r(v, "geo_origin", errs);
    r.float_field("lat_deg", &g->lat_deg, icd_between(-90.0, 90.0));
    r.float_field("lon_deg", &g->lon_deg, icd_between(-180.0, 180.0));
    r.float_field("alt_m", &g->alt_m, icd_any());
    if (const Value* crs = r.get("crs", true)) r.string_value(r.loc("crs"), *crs, 1, 4096, &g->crs);
    r.forbid_extra();
}

void icd_read_constraints(const Value& v, Errors& errs, ActiveConstraints* c) {
    if (!icd_is_object(v, "constraints", errs)) return;
    ObjectReader r(v, "constraints", errs);
    r.float_field("interdiction_rate", &c->interdiction_rate, icd_between(0.0, 1.0), false);
    r.int_field("latency_ticks", &c->latency_ticks, icd_int_between(0, 1000000), false);
    r.float_field("fuel_leak_pct_per_tick", &c->fuel_leak_pct_per_tick, icd_between(0.0, 100.0), false);
    r.float_field("speed_limit_factor", &c->speed_limit_factor, icd_between(0.0, 1.0), false);
    r.forbid_extra();
}

void icd_read_entity(const Value& v, const std::string& path, Errors& errs, EntityState* e) {
    if (!icd_is_object(v, path, errs)) return;
    ObjectReader r(v, path, errs);
    const std::size_t before = errs.size();
    r.identifier("id", &e->id);
    r.enum_field("kind", kEntityKinds, &e->kind);
    r.vec3("position_m", &e->position_m);
    r.quat("quat_wxyz", &e->quat_wxyz, false);
    r.vec3("velocity_mps", &e->velocity_mps, false);
    r.float_field("fuel_pct", &e->fuel_pct, icd_between(0.0, 100.0), false);
    r.int_field("ammo", &e->ammo, icd_int_ge(0), false);
    r.enum_field("status", kStatuses, &e->status, false);
    r.opt_float("speed_mps", &e->speed_mps, icd_ge(0.0));
    r.opt_float("slope_deg", &e->slope_deg, icd_between(0.0, 90.0));
    r.opt_float("heading_deg", &e->heading_deg, icd_ge_lt(0.0, 360.0));
    r.forbid_extra();
    if (errs.size() == before) icd_quat_is_unit(e->quat_wxyz, path + ".quat_wxyz", errs);
}

void icd_read_entity_telemetry(const Value& v, const std::string& path, Errors& errs, EntityTelemetry* e) {
    if (!icd_is_object(v, path, errs)) return;
    ObjectReader r(v, path, errs);
    const std::size_t before = errs.size();
    r.identifier("entity_id", &e->entity_id);
    r.vec3("position_m", &e->position_m);
    r.quat("quat_wxyz", &e->quat_wxyz);
    r.vec3("velocity_mps", &e->velocity_mps);
    r.float_field("speed_mps", &e->speed_mps, icd_ge(0.0));
    r.float_field("slope_deg", &e->slope_deg, icd_between(0.0, 90.0));
    r.float_field("pitch_deg", &e->pitch_deg, icd_between(-90.0, 90.0));
    r.float_field("roll_deg", &e->roll_deg, icd_between(-180.0, 180.0));
    r.float_field("slip_left", &e->slip_left, icd_between(0.0, 1.0));
    r.float_field("slip_right", &e->slip_right, icd_between(0.0, 1.0));
    r.int_field("hull_collision_count", &e->hull_collision_count, icd_int_ge(0));
    r.float_field("hull_max_force_n", &e->hull_max_force_n, icd_ge(0.0));
    if (const Value* geoms = r.array("hull_collision_geoms", 32, false)) {
        for (std::size_t i = 0; i < geoms->items().size(); ++i) {
            std::string s;
            if (r.string_value(r.loc("hull_collision_geoms").at(static_cast<long>(i)), geoms->items()[i], 0, kMaxIdLength, &s)) {
                e->hull_collision_geoms.push_back(s);
            }
        }
    }
    r.int_field("wheel_contacts", &e->wheel_contacts, icd_int_ge(0));
    r.bool_field("immobilised", &e->immobilised);
    r.forbid_extra();
    if (errs.size() == before) icd_quat_is_unit(e->quat_wxyz, path + ".quat_wxyz", errs);
}

Verdict icd_finish(const Errors& errs, const char* model, bool version_present) {
    Verdict v = errs.verdict(model);
    if (v.ok() && !version_present) {
        v.reason = DropReason::Version;
        v.error = std::string(model) + ": schema_version is missing (required on the wire)";
    }
    return v;
}

// Size, UTF-8 and JSON checks shared by every parse_*; fills `root` when they pass.
Verdict icd_decode(std::string_view bytes, const char* model, json::Value* root, std::size_t max_bytes = kMaxDatagramBytes) {
    Verdict v;
    if (bytes.size() > max_bytes) {
        v.reason = DropReason::Oversized;
        v.error = std::string(model) + ": " + std::to_string(bytes.size()) + " bytes is over the " +
                  (max_bytes == kMaxDatagramBytes ? "datagram" : "manifest") + " limit of " + std::to_string(max_bytes);
        return v;
    }
    if (!json::is_valid_utf8(bytes)) {
        v.reason = DropReason::NonUtf8;
        v.error = std::string(model) + ": not UTF-8";
        return v;
    }
    if (bytes.find_first_not_of(" \t\r\n") == std::string_view::npos) {
        v.reason = DropReason::MalformedJson;
        v.error = std::string(model) + ": empty datagram";
        return v;
    }
    json::ParseOptions opts;
    opts.allow_non_finite = true;  // refused by validation as "nan", as pydantic does
    json::ParseResult r = json::parse(bytes, opts);
    if (!r.ok) {
        v.reason = r.kind == json::ParseError::Truncated ? DropReason::Truncated : DropReason::MalformedJson;
        v.error = std::string(model) + ": invalid JSON: " + r.error;
        return v;
    }
    *root = std::move(r.value);
    return v;
}

}  // namespace

Verdict validate_manifest(const json::Value& root, ScenarioManifest* out) {
    ScenarioManifest m;
    Errors errs;
    if (!icd_is_object(root, "", errs)) return errs.verdict("ScenarioManifest");
    ObjectReader r(root, "", errs);
    icd_read_header(r, &m.header);
    if (const Value* b = r.get("world_bounds", true)) icd_read_world_bounds(*b, errs, &m.world_bounds);
    if (const Value* e = r.get("environment", true)) icd_read_environment(*e, errs, &m.environment);
    if (const Value* ents = r.array("entities", kMaxEntities)) {
        m.entities.resize(ents->items().size());
        for (std::size_t i = 0; i < ents->items().size(); ++i) {
            icd_read_entity(ents->items()[i], "entities." + std::to_string(i), errs, &m.entities[i]);
        }
    }
    if (const Value* c = r.get("constraints", false)) icd_read_constraints(*c, errs, &m.constraints);
    if (const Value* g = r.get("geo_origin", false); g && !g->is_null()) {
        GeoOrigin geo;
        icd_read_geo_origin(*g, errs, &geo);
        m.geo_origin = std::move(geo);
    }
    r.forbid_extra();
    if (errs.empty()) {
        // Cross-field rules, in the order ScenarioManifest._check applies them.
        const WorldBounds& b = m.world_bounds;
        std::set<std::string> seen;
        for (std::size_t i = 0; i < m.entities.size(); ++i) {
            const EntityState& e = m.entities[i];
            if (!b.contains(e.position_m)) {
                errs.add("", nullptr, "Value error, entities[" + std::to_string(i) + "] ('" + e.id + "') position_m=[" +
                                          icd_num(e.position_m.x) + ", " + icd_num(e.position_m.y) + ", " + icd_num(e.position_m.z) +
                                          "] lies outside world_bounds x [" + icd_num(b.x_min_m) + ", " + icd_num(b.x_max_m) + "], y [" +
                                          icd_num(b.y_min_m) + ", " + icd_num(b.y_max_m) + "], z [" + icd_num(b.z_min_m) + ", " +
                                          icd_num(b.z_max_m) + "]");
                break;
            }
            if (!seen.insert(e.id).second) {
                errs.add("", nullptr, "Value error, entities[" + std::to_string(i) + "] id '" + e.id + "' is a duplicate; ids must be unique");
                break;
            }
        }
    }
    const Verdict v = icd_finish(errs, "ScenarioManifest", root.find("schema_version") != nullptr);
    if (v.ok() && out) *out = std::move(m);
    return v;
}

Verdict validate_telemetry(const json::Value& root, TelemetryPacket* out) {
    TelemetryPacket p;
    Errors errs;
    if (!icd_is_object(root, "", errs)) return errs.verdict("TelemetryPacket");
    ObjectReader r(root, "", errs);
    icd_read_header(r, &p.header);
    r.enum_field("source", kSources, &p.source);
    if (const Value* ents = r.array("entities", kMaxEntities)) {
        p.entities.resize(ents->items().size());
        for (std::size_t i = 0; i < ents->items().size(); ++i) {
            icd_read_entity_telemetry(ents->items()[i], "entities." + std::to_string(i), errs, &p.entities[i]);
        }
    }
    r.forbid_extra();
    if (errs.empty()) {
        std::set<std::string> seen;
        for (std::size_t i = 0; i < p.entities.size(); ++i) {
            if (!seen.insert(p.entities[i].entity_id).second) {
                errs.add("", nullptr, "Value error, entities[" + std::to_string(i) + "] id '" + p.entities[i].entity_id +
                                          "' is a duplicate; ids must be unique");
                break;
            }
        }
    }
    const Verdict v = icd_finish(errs, "TelemetryPacket", root.find("schema_version") != nullptr);
    if (v.ok() && out) *out = std::move(p);
    return v;
}

Verdict validate_command(const json::Value& root, SutCommand* out) {
    SutCommand c;
    Errors errs;
    if (!icd_is_object(root, "", errs)) return errs.verdict("SutCommand");
    ObjectReader r(root, "", errs);
    icd_read_header(r, &c.header);
    r.identifier("entity_id", &c.entity_id);
    r.opt_float("left_track_mps", &c.left_track_mps, icd_between(-30.0, 30.0));
    r.opt_float("right_track_mps", &c.right_track_mps, icd_between(-30.0, 30.0));
    r.opt_float("speed_mps", &c.speed_mps, icd_between(-30.0, 30.0));
    r.opt_float("yaw_rate_rps", &c.yaw_rate_rps, icd_between(-10.0, 10.0));
    r.opt_vec2("waypoint_m", &c.waypoint_m);
    r.bool_field("request_resupply", &c.request_resupply, false);
    r.forbid_extra();
    if (errs.empty()) {
        const struct {
            const char* mode;
            bool a;
            bool b;
            const char* na;
            const char* nb;
        } modes[] = {
            {"tracks", c.left_track_mps.has_value(), c.right_track_mps.has_value(), "left_track_mps", "right_track_mps"},
            {"speed_yaw", c.speed_mps.has_value(), c.yaw_rate_rps.has_value(), "speed_mps", "yaw_rate_rps"},
            {"waypoint", c.waypoint_m.has_value(), c.waypoint_m.has_value(), "waypoint_m", "waypoint_m"},
        };
        int complete = 0;
        std::string names;
        for (const auto& m : modes) {
            if (m.a != m.b) {
                errs.add("", nullptr, std::string("Value error, control mode '") + m.mode + "' is incomplete: ['" + (m.a ? m.nb : m.na) + "'] missing");
                break;
            }
            if (m.a) {
                ++complete;
                names += std::string(names.empty() ? "" : ", ") + "'" + m.mode + "'";
            }
        }
        if (errs.empty() && complete != 1) {
            errs.add("", nullptr, "Value error, exactly one control mode is required (tracks, speed_yaw or waypoint); got " +
                                      (names.empty() ? std::string("none") : "[" + names + "]"));
        }
    }
    const Verdict v = icd_finish(errs, "SutCommand", root.find("schema_version") != nullptr);
    if (v.ok() && out) *out = std::move(c);
    return v;
}

Verdict validate_event(const json::Value& root, Event* out) {
    Event e;
    Errors errs;
    if (!icd_is_object(root, "", errs)) return errs.verdict("Event");
    ObjectReader r(root, "", errs);
    icd_read_header(r, &e.header);
    r.int_field("event_id", &e.event_id, icd_int_between(0, kMaxTick));
    r.enum_field("topic", kTopics, &e.topic);
    if (const Value* t = r.get("event_type", true)) {
        std::string s;
        if (r.string_value(r.loc("event_type"), *t, 1, kMaxIdLength, &s)) {
            if (icd_upper_snake(s)) {
                e.event_type = s;
            } else {
                errs.add("event_type", t, "String should match pattern '^[A-Z][A-Z0-9]*(_[A-Z0-9]+)*$'");
            }
        }
    }
    if (const Value* p = r.object("payload", false)) {
        ObjectReader pr(*p, "payload", errs);
        pr.opt_enum("threat_level", kThreatLevels, &e.payload.threat_level);
        pr.opt_float("visibility_m", &e.payload.visibility_m, icd_gt(0.0));
        pr.opt_float("fog_density", &e.payload.fog_density, icd_between(0.0, 1.0));
        pr.opt_float("interdiction_rate", &e.payload.interdiction_rate, icd_between(0.0, 1.0));
        pr.opt_float("precipitation_mm_h", &e.payload.precipitation_mm_h, icd_between(0.0, 500.0));
        pr.opt_vec2("position_m", &e.payload.position_m);
        pr.opt_float("radius_m", &e.payload.radius_m, icd_gt(0.0));
        if (const Value* n = pr.get("note", false)) {
            if (!n->is_null()) {
                std::string s;
                if (pr.string_value(pr.loc("note"), *n, 0, 256, &s)) e.payload.note = s;
            }
        }
        pr.forbid_extra();
    }
    r.forbid_extra();
    const Verdict v = icd_finish(errs, "Event", root.find("schema_version") != nullptr);
    if (v.ok() && out) *out = std::move(e);
    return v;
}

Verdict parse_manifest(std::string_view bytes, ScenarioManifest* out) { return parse_manifest(bytes, out, kMaxDatagramBytes); }

Verdict parse_manifest(std::string_view bytes, ScenarioManifest* out, std::size_t max_bytes) {
    json::Value root;
    Verdict v = icd_decode(bytes, "ScenarioManifest", &root, max_bytes);
    return v.ok() ? validate_manifest(root, out) : v;
}

Verdict parse_telemetry(std::string_view bytes, TelemetryPacket* out) {
    json::Value root;
    Verdict v = icd_decode(bytes, "TelemetryPacket", &root);
    return v.ok() ? validate_telemetry(root, out) : v;
}

Verdict parse_command(std::string_view bytes, SutCommand* out) {
    json::Value root;
    Verdict v = icd_decode(bytes, "SutCommand", &root);
    return v.ok() ? validate_command(root, out) : v;
}

Verdict parse_event(std::string_view bytes, Event* out) {
    json::Value root;
    Verdict v = icd_decode(bytes, "Event", &root);
    return v.ok() ? validate_event(root, out) : v;
}

Verdict check_message(MessageType type, std::string_view bytes) {
    switch (type) {
        case MessageType::Manifest: return parse_manifest(bytes, nullptr);
        case MessageType::Telemetry: return parse_telemetry(bytes, nullptr);
        case MessageType::Command: return parse_command(bytes, nullptr);
        case MessageType::Event: return parse_event(bytes, nullptr);
    }
    return Verdict{};
}

// ---------------------------------------------------------------------------------- encoding

namespace {

Value icd_vec(std::initializer_list<double> xs) {
    Value a = Value::array();
    for (const double x : xs) a.push_back(Value::number(x));
    return a;
}

void icd_write_header(Value& o, const Header& h) {
    o.set("schema_version", Value::string(h.schema_version));
    o.set("scenario_id", Value::string(h.scenario_id));
    o.set("tick", Value::integer(h.tick));
    o.set("sim_time_s", Value::number(h.sim_time_s));
}

}  // namespace

json::Value to_json(const ScenarioManifest& m) {
    Value o = Value::object();
    icd_write_header(o, m.header);
    Value& b = o.set("world_bounds", Value::object());
    const WorldBounds& wb = m.world_bounds;
    b.set("x_min_m", Value::number(wb.x_min_m));
    b.set("y_min_m", Value::number(wb.y_min_m));
    b.set("x_max_m", Value::number(wb.x_max_m));
    b.set("y_max_m", Value::number(wb.y_max_m));
    b.set("z_min_m", Value::number(wb.z_min_m));
    b.set("z_max_m", Value::number(wb.z_max_m));
    Value& env = o.set("environment", Value::object());
    const EnvironmentState& e = m.environment;
    env.set("time_of_day_h", Value::number(e.time_of_day_h));
    env.set("visibility_m", Value::number(e.visibility_m));
    env.set("fog_density", Value::number(e.fog_density));
    env.set("sun_azimuth_deg", Value::number(e.sun_azimuth_deg));
    env.set("sun_elevation_deg", Value::number(e.sun_elevation_deg));
    env.set("threat_level", Value::string(to_string(e.threat_level)));
    if (e.precipitation_mm_h) env.set("precipitation_mm_h", Value::number(*e.precipitation_mm_h));
    if (e.terrain_revision) env.set("terrain_revision", Value::integer(*e.terrain_revision));
    Value& ents = o.set("entities", Value::array());
    for (const EntityState& s : m.entities) {
        Value& x = ents.push_back(Value::object());
        x.set("id", Value::string(s.id));
        x.set("kind", Value::string(to_string(s.kind)));
        x.set("position_m", icd_vec({s.position_m.x, s.position_m.y, s.position_m.z}));
        x.set("quat_wxyz", icd_vec({s.quat_wxyz.w, s.quat_wxyz.x, s.quat_wxyz.y, s.quat_wxyz.z}));
        x.set("velocity_mps", icd_vec({s.velocity_mps.x, s.velocity_mps.y, s.velocity_mps.z}));
        x.set("fuel_pct", Value::number(s.fuel_pct));
        x.set("ammo", Value::integer(s.ammo));
        x.set("status", Value::string(to_string(s.status)));
        if (s.speed_mps) x.set("speed_mps", Value::number(*s.speed_mps));
        if (s.slope_deg) x.set("slope_deg", Value::number(*s.slope_deg));
        if (s.heading_deg) x.set("heading_deg", Value::number(*s.heading_deg));
    }
    Value& c = o.set("constraints", Value::object());
    c.set("interdiction_rate", Value::number(m.constraints.interdiction_rate));
    c.set("latency_ticks", Value::integer(m.constraints.latency_ticks));
    c.set("fuel_leak_pct_per_tick", Value::number(m.constraints.fuel_leak_pct_per_tick));
    c.set("speed_limit_factor", Value::number(m.constraints.speed_limit_factor));
    if (m.geo_origin) {
        Value& g = o.set("geo_origin", Value::object());
        g.set("lat_deg", Value::number(m.geo_origin->lat_deg));
        g.set("lon_deg", Value::number(m.geo_origin->lon_deg));
        g.set("alt_m", Value::number(m.geo_origin->alt_m));
        g.set("crs", Value::string(m.geo_origin->crs));
    }
    return o;
}

json::Value to_json(const TelemetryPacket& p) {
    Value o = Value::object();
    icd_write_header(o, p.header);
    o.set("source", Value::string(to_string(p.source)));
    Value& ents = o.set("entities", Value::array());
    for (const EntityTelemetry& t : p.entities) {
        Value& x = ents.push_back(Value::object());
        x.set("entity_id", Value::string(t.entity_id));
        x.set("position_m", icd_vec({t.position_m.x, t.position_m.y, t.position_m.z}));
        x.set("quat_wxyz", icd_vec({t.quat_wxyz.w, t.quat_wxyz.x, t.quat_wxyz.y, t.quat_wxyz.z}));
        x.set("velocity_mps", icd_vec({t.velocity_mps.x, t.velocity_mps.y, t.velocity_mps.z}));
        x.set("speed_mps", Value::number(t.speed_mps));
        x.set("slope_deg", Value::number(t.slope_deg));
        x.set("pitch_deg", Value::number(t.pitch_deg));
        x.set("roll_deg", Value::number(t.roll_deg));
        x.set("slip_left", Value::number(t.slip_left));
        x.set("slip_right", Value::number(t.slip_right));
        x.set("hull_collision_count", Value::integer(t.hull_collision_count));
        x.set("hull_max_force_n", Value::number(t.hull_max_force_n));
        Value& g = x.set("hull_collision_geoms", Value::array());
        for (const std::string& name : t.hull_collision_geoms) g.push_back(Value::string(name));
        x.set("wheel_contacts", Value::integer(t.wheel_contacts));
        x.set("immobilised", Value::boolean(t.immobilised));
    }
    return o;
}

std::string encode_manifest(const ScenarioManifest& m) { return json::dump(to_json(m)); }
std::string encode_telemetry(const TelemetryPacket& p) { return json::dump(to_json(p)); }

}  // namespace icd
}  // namespace mjt
