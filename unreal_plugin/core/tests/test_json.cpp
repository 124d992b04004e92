// JSON parser and writer: strictness that mirrors Python's strict receivers, and round trips.
#include <cmath>
#include <string>

#include "mjt/json.hpp"
#include "mjt_test.hpp"

using mjt::json::parse;

MJT_TEST(parses_nested_document) {
    const auto r = parse(R"( {"a": [1, -2.5, 3e2, true, false, null], "b": {"c": "x\u00e9\ud83d\ude00"}} )");
    MJT_CHECK(r.ok);
    const auto* a = r.value.find("a");
    MJT_CHECK(a != nullptr && a->is_array() && a->items().size() == 6);
    MJT_CHECK(a->items()[0].is_integer_literal() && a->items()[0].as_int() == 1);
    MJT_CHECK(!a->items()[1].is_integer_literal());
    MJT_CHECK_NEAR(a->items()[1].as_double(), -2.5, 0.0);
    MJT_CHECK_NEAR(a->items()[2].as_double(), 300.0, 0.0);
    MJT_CHECK(!a->items()[2].is_integer_literal());
    MJT_CHECK(a->items()[3].as_bool() && !a->items()[4].as_bool() && a->items()[5].is_null());
    const auto* c = r.value.find("b")->find("c");
    MJT_CHECK(c != nullptr && c->as_string() == "x\xc3\xa9\xf0\x9f\x98\x80");
}

MJT_TEST(rejects_non_json_numbers) {
    for (const char* bad : {"NaN", "Infinity", "-Infinity", "[01]", "[1.]", "[.5]", "[1e]", "[+1]",
                            "[1e999]", "[-]", "[0x10]"}) {
        const auto r = parse(bad);
        if (r.ok) mjt_test::report(__FILE__, __LINE__, std::string("accepted ") + bad);
        MJT_CHECK(!r.error.empty());
    }
}

MJT_TEST(rejects_malformed_structure) {
    for (const char* bad : {"", "   ", "{", "[1,]", "{\"a\":1,}", "{\"a\" 1}", "{a:1}", "[1] x",
                            "\"abc", "\"a\\q\"", "\"\\ud800\"", "\"\\udc00\"", "tru", "nul",
                            "'a'", "[nan]", "[inf]"}) {
        const auto r = parse(bad);
        if (r.ok) mjt_test::report(__FILE__, __LINE__, std::string("accepted ") + bad);
    }
}

MJT_TEST(rejects_control_characters_and_bad_utf8) {
    MJT_CHECK(!parse(std::string("\"a\nb\"")).ok);
    MJT_CHECK(!parse(std::string("\"\xff\"")).ok);
    MJT_CHECK(!parse(std::string("\"\xc0\xaf\"")).ok);      // overlong '/'
    MJT_CHECK(!parse(std::string("\"\xed\xa0\x80\"")).ok);  // encoded surrogate
    MJT_CHECK(!parse(std::string("\"\xe2\x82\"")).ok);      // truncated sequence
    MJT_CHECK(parse(std::string("\"\xe2\x82\xac\"")).ok);   // euro sign
    MJT_CHECK(mjt::json::is_valid_utf8("plain \xe2\x82\xac"));
    MJT_CHECK(!mjt::json::is_valid_utf8("\x80"));
}

MJT_TEST(truncation_and_non_finite_are_told_apart) {
    using mjt::json::ParseError;
    for (const char* cut : {"{", "{\"a\"", "{\"a\":", "[1, 2", "\"abc", "[tru", "{\"a\": -", "[1e"}) {
        const auto r = parse(cut);
        if (r.ok || r.kind != ParseError::Truncated) mjt_test::report(__FILE__, __LINE__, std::string("not truncated: ") + cut);
    }
    MJT_CHECK(parse("[1,,2]").kind == ParseError::Syntax);
    MJT_CHECK(parse("[NaN]").kind == ParseError::NonFinite);
    MJT_CHECK(parse("[1e999]").kind == ParseError::NonFinite);
    mjt::json::ParseOptions lenient;
    lenient.allow_non_finite = true;
    const auto r = parse("[NaN, Infinity, -Infinity, 1e999, -1e999, 1e-999]", lenient);
    MJT_CHECK(r.ok);
    MJT_CHECK(std::isnan(r.value.items()[0].as_double()));
    MJT_CHECK(std::isinf(r.value.items()[1].as_double()) && r.value.items()[1].as_double() > 0);
    MJT_CHECK(std::isinf(r.value.items()[2].as_double()) && r.value.items()[2].as_double() < 0);
    MJT_CHECK(std::isinf(r.value.items()[3].as_double()) && r.value.items()[4].as_double() < 0);
    MJT_CHECK(r.value.items()[5].as_double() == 0.0);
    MJT_CHECK(parse("[0.000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000001]").ok);
}

MJT_TEST(repeated_key_keeps_the_last_value) {
    const auto r = parse("{\"a\": 1, \"b\": 2, \"a\": 3}");
    MJT_CHECK(r.ok);
    MJT_CHECK(r.value.members().size() == 2);
    MJT_CHECK(r.value.find("a")->as_int() == 3);
}

MJT_TEST(error_names_the_offset) {
    const auto r = parse("{\"a\": 1, \"b\": }");
    MJT_CHECK(!r.ok);
    MJT_CHECK(r.offset == 14);
    MJT_CHECK(r.error.find("offset 14") != std::string::npos);
}

MJT_TEST(depth_limit) {
    std::string deep(mjt::json::kMaxDepth + 5, '[');
    deep += std::string(mjt::json::kMaxDepth + 5, ']');
    MJT_CHECK(!parse(deep).ok);
    std::string ok(10, '[');
    ok += std::string(10, ']');
    MJT_CHECK(parse(ok).ok);
}

MJT_TEST(dump_round_trips_doubles_exactly) {
    for (double d : {0.1, 1.0 / 3.0, -123456.789e-12, 1e21, 5e-324, 1.7976931348623157e308, 2.0, -0.0}) {
        std::string s;
        mjt::json::append_double(s, d);
        const auto r = parse(s);
        MJT_CHECK(r.ok);
        MJT_CHECK(r.value.as_double() == d);
        MJT_CHECK(!r.value.is_integer_literal());
    }
    std::string two;
    mjt::json::append_double(two, 2.0);
    MJT_CHECK_EQ(two, std::string("2.0"));
}

MJT_TEST(dump_escapes_and_keeps_order) {
    auto v = mjt::json::Value::object();
    v.set("z", mjt::json::Value::integer(1));
    v.set("a", mjt::json::Value::string("q\"\\\n\x01"));
    auto& arr = v.set("arr", mjt::json::Value::array());
    arr.push_back(mjt::json::Value::boolean(true));
    arr.push_back(mjt::json::Value::null());
    const std::string s = mjt::json::dump(v);
    MJT_CHECK_EQ(s, std::string(R"({"z":1,"a":"q\"\\\n\u0001","arr":[true,null]})"));
    const auto back = parse(s);
    MJT_CHECK(back.ok && back.value.find("a")->as_string() == "q\"\\\n\x01");
}

MJT_TEST_MAIN()
