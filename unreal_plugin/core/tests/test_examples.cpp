// Every bridge/examples/*.json validates in the core as the message its name says, and the
// core knows exactly the fields that bridge/schemas/*.json declare (a drift guard: a field
// added to the ICD fails here until the C++ validator learns it).
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>

#include "mjt/icd.hpp"
#include "mjt_test.hpp"

namespace fs = std::filesystem;
using namespace mjt;

namespace {

std::string read_file(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

bool type_for(const std::string& stem, icd::MessageType* t) {
    const std::pair<const char*, icd::MessageType> prefixes[] = {
        {"scenario_manifest", icd::MessageType::Manifest},
        {"telemetry_packet", icd::MessageType::Telemetry},
        {"sut_command", icd::MessageType::Command},
        {"event", icd::MessageType::Event},
    };
    for (const auto& p : prefixes) {
        if (stem.rfind(p.first, 0) == 0) {
            *t = p.second;
            return true;
        }
    }
    return false;
}

const fs::path kBridge = MJT_BRIDGE_DIR;

}  // namespace

MJT_TEST(every_example_validates_as_its_type) {
    std::map<icd::MessageType, int> seen;
    int files = 0;
    for (const auto& entry : fs::directory_iterator(kBridge / "examples")) {
        if (entry.path().extension() != ".json") continue;
        ++files;
        icd::MessageType t{};
        const std::string stem = entry.path().stem().string();
        if (!type_for(stem, &t)) {
            mjt_test::report(__FILE__, __LINE__, "no message type for example " + stem);
            continue;
        }
        const icd::Verdict v = icd::check_message(t, read_file(entry.path()));
        if (!v.ok()) mjt_test::report(__FILE__, __LINE__, stem + ": " + icd::to_string(v.reason) + " " + v.error);
        ++seen[t];
        std::printf("    %-32s %s ok\n", stem.c_str(), icd::to_string(t));
    }
    MJT_CHECK(files >= 4);
    for (auto t : {icd::MessageType::Manifest, icd::MessageType::Telemetry, icd::MessageType::Command,
                   icd::MessageType::Event}) {
        MJT_CHECK(seen[t] >= 1);
    }
}

MJT_TEST(manifest_examples_parse_into_matching_structs) {
    for (const auto& entry : fs::directory_iterator(kBridge / "examples")) {
        const std::string stem = entry.path().stem().string();
        if (stem.rfind("scenario_manifest", 0) != 0) continue;
        const std::string text = read_file(entry.path());
        icd::ScenarioManifest m;
        MJT_CHECK(icd::parse_manifest(text, &m).ok());
        const json::ParseResult raw = json::parse(text);
        MJT_CHECK(raw.ok);
        const auto& ents = raw.value.find("entities")->items();
        MJT_CHECK(ents.size() == m.entities.size());
        for (std::size_t i = 0; i < ents.size(); ++i) {
            MJT_CHECK_EQ(ents[i].find("id")->as_string(), m.entities[i].id);
            const auto& p = ents[i].find("position_m")->items();
            MJT_CHECK(p[0].as_double() == m.entities[i].position_m.x && p[2].as_double() == m.entities[i].position_m.z);
        }
        // Re-encoding gives a message the core accepts with the same content.
        icd::ScenarioManifest again;
        MJT_CHECK(icd::parse_manifest(icd::encode_manifest(m), &again).ok());
        MJT_CHECK_EQ(icd::encode_manifest(again), icd::encode_manifest(m));
        if (stem == "scenario_manifest_100") MJT_CHECK(m.entities.size() == 100);
    }
}

MJT_TEST(core_knows_exactly_the_schema_fields) {
    // Field names the C++ validator reads, per model (keep in step with src/icd.cpp).
    const std::map<std::string, std::set<std::string>> known = {
        {"ScenarioManifest", {"schema_version", "scenario_id", "tick", "sim_time_s", "world_bounds", "environment", "entities", "constraints", "geo_origin"}},
        {"GeoOrigin", {"lat_deg", "lon_deg", "alt_m", "crs"}},
        {"WorldBounds", {"x_min_m", "y_min_m", "x_max_m", "y_max_m", "z_min_m", "z_max_m"}},
        {"EnvironmentState", {"time_of_day_h", "visibility_m", "fog_density", "sun_azimuth_deg", "sun_elevation_deg", "threat_level", "precipitation_mm_h", "terrain_revision"}},
        {"ActiveConstraints", {"interdiction_rate", "latency_ticks", "fuel_leak_pct_per_tick", "speed_limit_factor"}},
        {"EntityState", {"id", "kind", "position_m", "quat_wxyz", "velocity_mps", "fuel_pct", "ammo", "status", "speed_mps", "slope_deg", "heading_deg"}},
        {"TelemetryPacket", {"schema_version", "scenario_id", "tick", "sim_time_s", "source", "entities"}},
        {"EntityTelemetry", {"entity_id", "position_m", "quat_wxyz", "velocity_mps", "speed_mps", "slope_deg", "pitch_deg", "roll_deg", "slip_left", "slip_right", "hull_collision_count", "hull_max_force_n", "hull_collision_geoms", "wheel_contacts", "immobilised"}},
        {"SutCommand", {"schema_version", "scenario_id", "tick", "sim_time_s", "entity_id", "left_track_mps", "right_track_mps", "speed_mps", "yaw_rate_rps", "waypoint_m", "request_resupply"}},
        {"Event", {"schema_version", "scenario_id", "tick", "sim_time_s", "event_id", "topic", "event_type", "payload"}},
        {"EventPayload", {"threat_level", "visibility_m", "fog_density", "interdiction_rate", "precipitation_mm_h", "position_m", "radius_m", "note"}},
    };
    // Enum values the C++ validator accepts.
    const std::map<std::string, std::set<std::string>> enums = {
        {"EntityKind", {"TRACKED_VEHICLE", "WHEELED_VEHICLE", "SUPPLY_DEPOT", "THREAT", "OBSTACLE", "WAYPOINT", "GOAL", "FOREIGN_ENTITY"}},
        {"OperationalStatus", {"NOMINAL", "CRITICAL", "RESUPPLYING", "DISABLED"}},
        {"ThreatLevel", {"LOW", "ELEVATED", "HIGH"}},
        {"TelemetrySource", {"MUJOCO", "CHAOS"}},
        {"EventTopic", {"ENVIRONMENT_UPDATE", "THREAT_VECTOR"}},
    };
    std::set<std::string> checked;
    int schemas = 0;
    // The core validates the four ICD messages; other schemas in bridge/schemas (the lockstep SUT
    // protocol's Lockstep*.schema.json) are for other clients.
    const std::set<std::string> core_files = {"ScenarioManifest.schema.json", "TelemetryPacket.schema.json",
                                              "SutCommand.schema.json", "Event.schema.json"};
    for (const auto& entry : fs::directory_iterator(kBridge / "schemas")) {
        if (entry.path().extension() != ".json" || !core_files.count(entry.path().filename().string())) continue;
        ++schemas;
        const json::ParseResult r = json::parse(read_file(entry.path()));
        MJT_CHECK(r.ok);
        const json::Value* v = r.value.find("x-schema-version");
        if (v) MJT_CHECK_EQ(v->as_string(), std::string(icd::kSchemaVersion));
        std::vector<std::pair<std::string, const json::Value*>> models;
        models.emplace_back(r.value.find("title")->as_string(), &r.value);
        if (const json::Value* defs = r.value.find("$defs")) {
            for (const auto& m : defs->members()) models.emplace_back(m.first, &m.second);
        }
        for (const auto& [name, schema] : models) {
            if (const json::Value* props = schema->find("properties")) {
                std::set<std::string> names;
                for (const auto& p : props->members()) names.insert(p.first);
                const auto it = known.find(name);
                if (it == known.end()) {
                    mjt_test::report(__FILE__, __LINE__, "schema model " + name + " unknown to the core");
                } else if (it->second != names) {
                    std::string diff;
                    for (const auto& n : names) if (!it->second.count(n)) diff += " +" + n;
                    for (const auto& n : it->second) if (!names.count(n)) diff += " -" + n;
                    mjt_test::report(__FILE__, __LINE__, name + " fields differ:" + diff);
                }
                const json::Value* extra = schema->find("additionalProperties");
                MJT_CHECK(extra && extra->is_bool() && !extra->as_bool());
                checked.insert(name);
            } else if (const json::Value* values = schema->find("enum")) {
                std::set<std::string> names;
                for (const auto& e : values->items()) names.insert(e.as_string());
                const auto it = enums.find(name);
                if (it == enums.end() || it->second != names) mjt_test::report(__FILE__, __LINE__, "enum " + name + " differs");
                checked.insert(name);
            }
        }
    }
    MJT_CHECK(schemas == 4);
    for (const auto& kv : known) if (!checked.count(kv.first)) mjt_test::report(__FILE__, __LINE__, "no schema for " + kv.first);
}

MJT_TEST_MAIN()
