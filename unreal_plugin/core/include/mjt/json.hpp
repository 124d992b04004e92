// Strict RFC 8259 JSON: a small DOM, a parser and a compact writer.
//
// Engine-free and exception-free (Unreal builds modules with exceptions and RTTI off), so errors
// come back as values. The parser rejects what Python's strict receivers reject: NaN/Infinity
// tokens, leading zeros, trailing garbage, invalid UTF-8, lone surrogates, duplicate object keys,
// control characters in strings and nesting deeper than `kMaxDepth`.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace mjt {
namespace json {

enum class Type { Null, Bool, Number, String, Array, Object };

/// Name of a JSON type as used in error messages ("null", "boolean", "number", ...).
const char* type_name(Type type);

class Value;
using Member = std::pair<std::string, Value>;

/// One JSON value. Objects keep their members in document order.
class Value {
public:
    Value() = default;
    static Value null();
    static Value boolean(bool b);
    static Value number(double d);
    static Value integer(std::int64_t i);
    static Value string(std::string s);
    static Value array();
    static Value object();

    Type type() const { return type_; }
    bool is_null() const { return type_ == Type::Null; }
    bool is_bool() const { return type_ == Type::Bool; }
    bool is_number() const { return type_ == Type::Number; }
    bool is_string() const { return type_ == Type::String; }
    bool is_array() const { return type_ == Type::Array; }
    bool is_object() const { return type_ == Type::Object; }

    bool as_bool() const { return bool_; }
    double as_double() const { return number_; }
    /// True when the number was written as an integer literal (no fraction, no exponent) that
    /// fits in int64, or was built with `integer()`.
    bool is_integer_literal() const { return is_int_; }
    std::int64_t as_int() const { return int_; }
    const std::string& as_string() const { return string_; }
    const std::vector<Value>& items() const { return items_; }
    std::vector<Value>& items() { return items_; }
    const std::vector<Member>& members() const { return members_; }
    std::vector<Member>& members() { return members_; }

    /// Member lookup; nullptr when absent or when this is not an object.
    const Value* find(std::string_view key) const;
    /// Appends an array item (this must be an array).
    Value& push_back(Value v);
    /// Appends an object member (this must be an object; the caller keeps keys unique).
    Value& set(std::string key, Value v);

    /// In-place setters (the parser fills values where they will live, without temporaries).
    void assign_integer(std::int64_t i) {
        type_ = Type::Number;
        number_ = static_cast<double>(i);
        int_ = i;
        is_int_ = true;
    }
    void assign_number(double d) {
        type_ = Type::Number;
        number_ = d;
        is_int_ = false;
    }
    std::string& assign_string() {
        type_ = Type::String;
        string_.clear();
        return string_;
    }

private:
    Type type_ = Type::Null;
    bool bool_ = false;
    bool is_int_ = false;
    double number_ = 0.0;
    std::int64_t int_ = 0;
    std::string string_;
    std::vector<Value> items_;
    std::vector<Member> members_;
};

constexpr int kMaxDepth = 64;

struct ParseOptions {
    /// Accept NaN, Infinity, -Infinity and out-of-range literals (as NaN / +-inf values).
    bool allow_non_finite = false;
};

enum class ParseError {
    None,
    Truncated,  ///< The input ended inside a value.
    NonFinite,  ///< NaN/Infinity token or overflowing literal while allow_non_finite is off.
    Syntax,     ///< Anything else.
};

struct ParseResult {
    bool ok = false;
    ParseError kind = ParseError::None;
    Value value;
    std::string error;     ///< "offset 12: expected ':' after object key"; empty when ok.
    std::size_t offset = 0;  ///< Byte offset of the error.
};

/// Parses one JSON document (optionally surrounded by whitespace).
ParseResult parse(std::string_view text, ParseOptions options = ParseOptions{});

/// True when `text` is well-formed UTF-8 (no overlongs, no surrogates, <= U+10FFFF).
bool is_valid_utf8(std::string_view text);

/// Compact JSON (no spaces). Doubles are written with the shortest round-trip form; integers as
/// integers. Non-finite numbers are written as null (callers validate before encoding).
std::string dump(const Value& value);

/// Appends the shortest decimal form of `d` that parses back to the same double.
void append_double(std::string& out, double d);

}  // namespace json
}  // namespace mjt
