// Manifest structs and validation: what the ICD accepts is parsed into the structs, what it
// refuses is refused for the same reason (Python's DropReason) with the field named.
#include <algorithm>
#include <functional>
#include <limits>
#include <string>

#include "icd_fixture.hpp"
#include "mjt/icd.hpp"
#include "mjt_test.hpp"

using namespace mjt;
using fixture::at;
using json::Value;

namespace {

struct Outcome {
    icd::DropReason reason;
    std::string error;
};

Outcome mutate(const std::function<void(Value&)>& edit) {
    Value v = fixture::manifest_value();
    edit(v);
    const icd::Verdict verdict = icd::parse_manifest(json::dump(v), nullptr);
    return {verdict.reason, verdict.error};
}

void expect(const char* file, int line, const Outcome& o, icd::DropReason reason, const std::string& needle) {
    if (o.reason != reason) {
        mjt_test::report(file, line, std::string("reason ") + icd::to_string(o.reason) + ", want " +
                                         icd::to_string(reason) + " (" + o.error + ")");
    } else if (o.error.find(needle) == std::string::npos) {
        mjt_test::report(file, line, "error '" + o.error + "' does not mention '" + needle + "'");
    }
}

#define EXPECT_REJECT(edit, reason, needle) expect(__FILE__, __LINE__, mutate(edit), icd::DropReason::reason, needle)

Value& entity(Value& v, std::size_t i) { return at(v, "entities").items()[i]; }

}  // namespace

MJT_TEST(valid_manifest_fills_the_structs) {
    icd::ScenarioManifest m;
    const icd::Verdict v = icd::parse_manifest(fixture::kManifest, &m);
    MJT_CHECK(v.ok());
    MJT_CHECK_EQ(m.header.scenario_id, std::string("unit-0001"));
    MJT_CHECK(m.header.tick == 7);
    MJT_CHECK_NEAR(m.header.sim_time_s, 0.7, 0.0);
    MJT_CHECK_NEAR(m.world_bounds.z_max_m, 200.0, 0.0);
    MJT_CHECK(m.environment.threat_level == icd::ThreatLevel::High);
    MJT_CHECK_NEAR(m.environment.fog_density, 0.3, 0.0);
    MJT_CHECK(m.entities.size() == 2);
    const auto& e = m.entities[0];
    MJT_CHECK(e.kind == icd::EntityKind::TrackedVehicle && e.status == icd::OperationalStatus::Resupplying);
    MJT_CHECK_NEAR(e.quat_wxyz.z, 0.382683, 0.0);
    MJT_CHECK(e.ammo == 12 && e.speed_mps && *e.heading_deg == 45.0);
    // Defaults of the ICD for omitted fields; integers accepted for floats.
    const auto& d = m.entities[1];
    MJT_CHECK_NEAR(d.position_m.x, -99.0, 0.0);
    MJT_CHECK_NEAR(d.quat_wxyz.w, 1.0, 0.0);
    MJT_CHECK_NEAR(d.fuel_pct, 100.0, 0.0);
    MJT_CHECK(d.ammo == 0 && d.status == icd::OperationalStatus::Nominal && !d.speed_mps);
    MJT_CHECK_NEAR(m.constraints.interdiction_rate, 0.4, 0.0);
}

MJT_TEST(round_trip_through_the_encoder) {
    icd::ScenarioManifest m;
    MJT_CHECK(icd::parse_manifest(fixture::kManifest, &m).ok());
    const std::string wire = icd::encode_manifest(m);
    icd::ScenarioManifest back;
    MJT_CHECK(icd::parse_manifest(wire, &back).ok());
    MJT_CHECK_EQ(icd::encode_manifest(back), wire);
    MJT_CHECK(wire.find("\"heading_deg\":45.0") != std::string::npos);
    MJT_CHECK(wire.find("\"speed_mps\"", wire.find("depot")) == std::string::npos);  // None omitted
}

MJT_TEST(weather_fields_are_optional_and_checked) {
    icd::ScenarioManifest m;
    MJT_CHECK(icd::parse_manifest(fixture::kManifest, &m).ok());
    MJT_CHECK(!m.environment.precipitation_mm_h && !m.environment.terrain_revision);
    MJT_CHECK(icd::encode_manifest(m).find("terrain_revision") == std::string::npos);  // omitted
    m.environment.precipitation_mm_h = 12.5;
    m.environment.terrain_revision = 3;
    icd::ScenarioManifest back;
    MJT_CHECK(icd::parse_manifest(icd::encode_manifest(m), &back).ok());
    MJT_CHECK(*back.environment.precipitation_mm_h == 12.5 && *back.environment.terrain_revision == 3);
    EXPECT_REJECT([](Value& v) { at(v, "environment").set("precipitation_mm_h", Value::number(501.0)); },
                  SchemaInvalid, "environment.precipitation_mm_h=501.0: Input should be less than or equal to 500");
    EXPECT_REJECT([](Value& v) { at(v, "environment").set("terrain_revision", Value::integer(-1)); }, SchemaInvalid,
                  "environment.terrain_revision=-1: Input should be greater than or equal to 0");
}

MJT_TEST(rejects_logistics_out_of_range) {
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "fuel_pct") = Value::number(-3.0); }, SchemaInvalid,
                  "entities.0.fuel_pct=-3.0: Input should be greater than or equal to 0");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "fuel_pct") = Value::number(100.5); }, SchemaInvalid,
                  "less than or equal to 100");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "ammo") = Value::integer(-1); }, SchemaInvalid, "entities.0.ammo=-1");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "ammo") = Value::number(3.0); }, SchemaInvalid, "valid integer");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "slope_deg") = Value::number(91.0); }, SchemaInvalid, "slope_deg");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "heading_deg") = Value::number(360.0); }, SchemaInvalid,
                  "less than 360");
}

MJT_TEST(rejects_extra_fields_everywhere) {
    EXPECT_REJECT([](Value& v) { v.set("extra", Value::integer(1)); }, SchemaInvalid, "extra=1: Extra inputs are not permitted");
    EXPECT_REJECT([](Value& v) { entity(v, 1).set("colour", Value::string("red")); }, SchemaInvalid, "entities.1.colour");
    EXPECT_REJECT([](Value& v) { at(v, "environment").set("rain", Value::number(1.0)); }, SchemaInvalid, "environment.rain");
    EXPECT_REJECT([](Value& v) { at(v, "world_bounds").set("w", Value::number(1.0)); }, SchemaInvalid, "world_bounds.w");
    EXPECT_REJECT([](Value& v) { at(v, "constraints").set("x", Value::number(1.0)); }, SchemaInvalid, "constraints.x");
}

MJT_TEST(member_order_does_not_matter) {
    // Fields are looked up from the last match on: a sender writing them in any order, with an
    // extra member or a missing one anywhere, gets the same structs and the same verdicts.
    Value v = fixture::manifest_value();
    for (Value* obj : {&v, &entity(v, 0), &entity(v, 1), &at(v, "environment")}) {
        std::reverse(obj->members().begin(), obj->members().end());
    }
    icd::ScenarioManifest reversed;
    icd::ScenarioManifest original;
    MJT_CHECK(icd::parse_manifest(json::dump(v), &reversed).ok());
    MJT_CHECK(icd::parse_manifest(fixture::kManifest, &original).ok());
    MJT_CHECK_EQ(icd::encode_manifest(reversed), icd::encode_manifest(original));
    EXPECT_REJECT(
        [](Value& m) {
            Value& e = entity(m, 0);
            std::reverse(e.members().begin(), e.members().end());
            e.members().insert(e.members().begin() + 3, json::Member("colour", Value::string("red")));
        },
        SchemaInvalid, "entities.0.colour='red': Extra inputs are not permitted");
    EXPECT_REJECT(
        [](Value& m) {
            auto& members = entity(m, 0).members();
            std::reverse(members.begin(), members.end());
            members.erase(std::find_if(members.begin(), members.end(), [](const json::Member& x) { return x.first == "kind"; }));
        },
        SchemaInvalid, "entities.0.kind: Field required");
}

MJT_TEST(rejects_bad_enums_and_types) {
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "status") = Value::string("nominal"); }, SchemaInvalid,
                  "'NOMINAL', 'CRITICAL', 'RESUPPLYING' or 'DISABLED'");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "kind") = Value::string("TANK"); }, SchemaInvalid, "entities.0.kind");
    EXPECT_REJECT([](Value& v) { at(at(v, "environment"), "threat_level") = Value::integer(2); }, SchemaInvalid,
                  "threat_level");
    EXPECT_REJECT([](Value& v) { at(v, "tick") = Value::boolean(true); }, SchemaInvalid, "tick=True");
    EXPECT_REJECT([](Value& v) { at(v, "tick") = Value::number(7.0); }, SchemaInvalid, "tick=7.0");
    EXPECT_REJECT([](Value& v) { at(v, "sim_time_s") = Value::boolean(false); }, SchemaInvalid, "valid number");
    EXPECT_REJECT([](Value& v) { at(v, "sim_time_s") = Value::string("0.7"); }, SchemaInvalid, "valid number");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "position_m").items().pop_back(); }, SchemaInvalid, "position_m");
    EXPECT_REJECT([](Value& v) { at(v, "entities") = Value::object(); }, SchemaInvalid, "entities");
    EXPECT_REJECT([](Value& v) { at(v, "scenario_id") = Value::string("has space"); }, SchemaInvalid, "pattern");
    EXPECT_REJECT([](Value& v) { at(v, "scenario_id") = Value::string(""); }, SchemaInvalid, "at least 1");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "id") = Value::string(std::string(65, 'a')); }, SchemaInvalid, "at most 64");
    EXPECT_REJECT([](Value& v) { at(v, "tick") = Value::integer(-1); }, SchemaInvalid, "tick=-1");
    EXPECT_REJECT([](Value& v) { at(v, "tick") = Value::integer(9007199254740993LL); }, SchemaInvalid, "tick");
    EXPECT_REJECT([](Value& v) { fixture::erase(v, "environment"); }, SchemaInvalid, "environment: Field required");
    EXPECT_REJECT([](Value& v) { fixture::erase(entity(v, 0), "position_m"); }, SchemaInvalid, "entities.0.position_m");
}

MJT_TEST(rejects_non_finite_as_nan) {
    // On the wire NaN/Infinity appear as tokens; the parser admits them and validation refuses.
    std::string text = fixture::kManifest;
    text.replace(text.find("0.7"), 3, "Infinity");
    MJT_CHECK(icd::parse_manifest(text, nullptr).error.find("sim_time_s=inf: Input should be a finite number") != std::string::npos);
    text = fixture::kManifest;
    text.replace(text.find("55.5"), 4, "NaN");
    MJT_CHECK(icd::parse_manifest(text, nullptr).reason == icd::DropReason::Nan);
    text = fixture::kManifest;
    text.replace(text.find("10.0, -20.0"), 4, "1e999");
    const auto v = icd::parse_manifest(text, nullptr);
    MJT_CHECK(v.reason == icd::DropReason::Nan);
    MJT_CHECK(v.error.find("entities.0.position_m.0=inf") != std::string::npos);
}

MJT_TEST(rejects_positions_outside_world_bounds) {
    EXPECT_REJECT([](Value& v) { at(entity(v, 1), "position_m").items()[0] = Value::number(-100.5); }, SchemaInvalid,
                  "entities[1] ('depot') position_m=[-100.5, 49.0, 0.0] lies outside world_bounds");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "position_m").items()[2] = Value::number(200.01); }, SchemaInvalid,
                  "lies outside");
    // Inclusive edges pass.
    Value v = fixture::manifest_value();
    at(entity(v, 1), "position_m").items()[0] = Value::number(-100.0);
    MJT_CHECK(icd::parse_manifest(json::dump(v), nullptr).ok());
    EXPECT_REJECT([](Value& w) { at(at(w, "world_bounds"), "x_max_m") = Value::number(-100.0); }, SchemaInvalid,
                  "x_min_m=-100.0 must be below x_max_m=-100.0");
}

MJT_TEST(rejects_duplicates_and_bad_quaternions) {
    EXPECT_REJECT([](Value& v) { at(entity(v, 1), "id") = Value::string("v-0"); }, SchemaInvalid, "is a duplicate");
    EXPECT_REJECT([](Value& v) { at(entity(v, 0), "quat_wxyz").items()[0] = Value::number(0.5); }, SchemaInvalid,
                  "unit quaternion");
    Value v = fixture::manifest_value();
    at(entity(v, 0), "quat_wxyz").items()[0] = Value::number(0.9243);  // norm off by < 1e-3
    MJT_CHECK(icd::parse_manifest(json::dump(v), nullptr).ok());
}

MJT_TEST(schema_version_is_required_and_exact) {
    EXPECT_REJECT([](Value& v) { at(v, "schema_version") = Value::string("1.2"); }, Version, "schema_version='1.2'");
    EXPECT_REJECT([](Value& v) { at(v, "schema_version") = Value::string("2.0"); }, Version, "'1.0' or '1.1'");
    Value older = fixture::manifest_value();  // a 1.0 message is a valid 1.1 message
    at(older, "schema_version") = Value::string("1.0");
    MJT_CHECK(icd::parse_manifest(json::dump(older), nullptr).ok());
    EXPECT_REJECT([](Value& v) { fixture::erase(v, "schema_version"); }, Version, "missing");
    // A non-finite float outranks a version error, as in Python's classification.
    std::string text = fixture::kManifest;
    text.replace(text.find("\"1.0\""), 5, "\"2.0\"");
    text.replace(text.find("0.7"), 3, "NaN");
    const icd::Verdict v = icd::parse_manifest(text, nullptr);
    MJT_CHECK(v.reason == icd::DropReason::Nan);
    MJT_CHECK(v.error.find("schema_version='2.0'") != std::string::npos);
}

MJT_TEST(wire_level_reasons) {
    std::string text = fixture::kManifest;
    MJT_CHECK(icd::parse_manifest(text.substr(0, text.size() / 2), nullptr).reason == icd::DropReason::Truncated);
    MJT_CHECK(icd::parse_manifest("{\"tick\": 01}", nullptr).reason == icd::DropReason::MalformedJson);
    MJT_CHECK(icd::parse_manifest("garbage", nullptr).reason == icd::DropReason::MalformedJson);
    MJT_CHECK(icd::parse_manifest("", nullptr).reason == icd::DropReason::MalformedJson);  // "empty datagram"
    MJT_CHECK(icd::parse_manifest(" \n", nullptr).reason == icd::DropReason::MalformedJson);
    MJT_CHECK(icd::parse_manifest("{", nullptr).reason == icd::DropReason::Truncated);
    MJT_CHECK(icd::parse_manifest("[1, 2]", nullptr).reason == icd::DropReason::SchemaInvalid);
    std::string bad_utf8 = text;
    bad_utf8[bad_utf8.find("unit-0001")] = '\xff';
    MJT_CHECK(icd::parse_manifest(bad_utf8, nullptr).reason == icd::DropReason::NonUtf8);
    std::string big = text;
    big.insert(big.size() - 1, std::string(70000, ' '));
    MJT_CHECK(icd::parse_manifest(big, nullptr).reason == icd::DropReason::Oversized);
    MJT_CHECK_EQ(std::string(icd::to_string(icd::DropReason::MalformedJson)), std::string("malformed_json"));
}

MJT_TEST(telemetry_command_and_event_rules) {
    const char* telemetry = R"({"schema_version":"1.0","scenario_id":"s","tick":1,"sim_time_s":0.1,"source":"CHAOS",
      "entities":[{"entity_id":"v-0","position_m":[0,0,0],"quat_wxyz":[1,0,0,0],"velocity_mps":[0,0,0],
      "speed_mps":0,"slope_deg":0,"pitch_deg":0,"roll_deg":0,"slip_left":0,"slip_right":1,
      "hull_collision_count":0,"hull_max_force_n":0,"wheel_contacts":12,"immobilised":false}]})";
    icd::TelemetryPacket p;
    MJT_CHECK(icd::parse_telemetry(telemetry, &p).ok());
    MJT_CHECK(p.source == icd::TelemetrySource::Chaos && p.entities.size() == 1 && p.entities[0].wheel_contacts == 12);
    std::string t2 = telemetry;
    t2.replace(t2.find("\"slip_right\":1"), 14, "\"slip_right\":1.5");
    MJT_CHECK(icd::parse_telemetry(t2, nullptr).reason == icd::DropReason::SchemaInvalid);
    t2 = telemetry;
    t2.replace(t2.find("false"), 5, "0");
    MJT_CHECK(icd::parse_telemetry(t2, nullptr).error.find("valid boolean") != std::string::npos);

    const char* base = R"({"schema_version":"1.0","scenario_id":"s","tick":1,"sim_time_s":0.1,"entity_id":"v-0",)";
    icd::SutCommand c;
    MJT_CHECK(icd::parse_command(std::string(base) + R"("speed_mps":2.0,"yaw_rate_rps":-0.1})", &c).ok());
    MJT_CHECK(c.speed_mps && *c.yaw_rate_rps == -0.1 && !c.waypoint_m);
    MJT_CHECK(icd::parse_command(std::string(base) + R"("waypoint_m":[1,2],"speed_mps":null,"request_resupply":true})", &c).ok());
    MJT_CHECK(c.waypoint_m && c.request_resupply);
    auto v = icd::parse_command(std::string(base) + R"("speed_mps":2.0})", nullptr);
    MJT_CHECK(!v.ok() && v.error.find("incomplete") != std::string::npos);
    v = icd::parse_command(std::string(base) + R"("speed_mps":2.0,"yaw_rate_rps":0,"waypoint_m":[1,2]})", nullptr);
    MJT_CHECK(!v.ok() && v.error.find("exactly one control mode") != std::string::npos);
    v = icd::parse_command(std::string(base) + R"("request_resupply":false})", nullptr);
    MJT_CHECK(!v.ok() && v.error.find("got none") != std::string::npos);
    MJT_CHECK(!icd::parse_command(std::string(base) + R"("speed_mps":31.0,"yaw_rate_rps":0})", nullptr).ok());

    const char* ev = R"({"schema_version":"1.0","scenario_id":"s","tick":1,"sim_time_s":0.1,"event_id":3,
      "topic":"THREAT_VECTOR","event_type":"POPUP_THREAT","payload":{"threat_level":"HIGH","position_m":[5,6],"radius_m":50}})";
    icd::Event e;
    MJT_CHECK(icd::parse_event(ev, &e).ok());
    MJT_CHECK(e.topic == icd::EventTopic::ThreatVector && e.payload.threat_level == icd::ThreatLevel::High);
    std::string e2 = ev;
    e2.replace(e2.find("POPUP_THREAT"), 12, "SOMETHING_NEW");  // unknown types pass
    MJT_CHECK(icd::parse_event(e2, nullptr).ok());
    e2 = ev;
    e2.replace(e2.find("POPUP_THREAT"), 12, "popup__threat");
    MJT_CHECK(icd::parse_event(e2, nullptr).error.find("pattern") != std::string::npos);
    e2 = ev;
    e2.replace(e2.find("\"radius_m\":50"), 13, "\"radius_m\":0");
    MJT_CHECK(!icd::parse_event(e2, nullptr).ok());
}

MJT_TEST_MAIN()
