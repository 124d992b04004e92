#include "mjt/json.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <locale>
#include <sstream>
#if defined(__has_include)
#if __has_include(<version>)
#include <version>
#endif
#endif

// Floating-point <charconv> is complete in libstdc++ 11+ and MSVC; libc++ (which Unreal's Linux
// toolchain ships) lags, so fall back to classic-locale streams there (locale-independent,
// correctly rounded). MJT_JSON_NO_FP_CHARCONV forces the fallback (tested by ctest).
#if defined(MJT_JSON_NO_FP_CHARCONV)
#define MJT_JSON_HAS_FP_CHARCONV 0
#elif defined(__cpp_lib_to_chars) && __cpp_lib_to_chars >= 201611L
#define MJT_JSON_HAS_FP_CHARCONV 1
#else
#define MJT_JSON_HAS_FP_CHARCONV 0
#endif

namespace mjt {
namespace json {

const char* type_name(Type type) {
    switch (type) {
        case Type::Null: return "null";
        case Type::Bool: return "boolean";
        case Type::Number: return "number";
        case Type::String: return "string";
        case Type::Array: return "array";
        case Type::Object: return "object";
    }
    return "unknown";
}

Value Value::null() { return Value(); }

Value Value::boolean(bool b) {
    Value v;
    v.type_ = Type::Bool;
    v.bool_ = b;
    return v;
}

Value Value::number(double d) {
    Value v;
    v.type_ = Type::Number;
    v.number_ = d;
    return v;
}

Value Value::integer(std::int64_t i) {
    Value v;
    v.type_ = Type::Number;
    v.number_ = static_cast<double>(i);
    v.int_ = i;
    v.is_int_ = true;
    return v;
}

Value Value::string(std::string s) {
    Value v;
    v.type_ = Type::String;
    v.string_ = std::move(s);
    return v;
}

Value Value::array() {
    Value v;
    v.type_ = Type::Array;
    return v;
}

Value Value::object() {
    Value v;
    v.type_ = Type::Object;
    return v;
}

const Value* Value::find(std::string_view key) const {
    if (type_ != Type::Object) return nullptr;
    for (const Member& m : members_) {
        if (m.first == key) return &m.second;
    }
    return nullptr;
}

Value& Value::push_back(Value v) {
    items_.push_back(std::move(v));
    return items_.back();
}

Value& Value::set(std::string key, Value v) {
    members_.emplace_back(std::move(key), std::move(v));
    return members_.back().second;
}

namespace {

// Decodes one UTF-8 sequence at text[i]; returns its length or 0 when invalid.
std::size_t json_utf8_sequence(std::string_view text, std::size_t i, std::uint32_t* cp_out) {
    const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[k]); };
    const unsigned char b0 = byte(i);
    std::size_t len = 0;
    std::uint32_t cp = 0;
    std::uint32_t min_cp = 0;
    if (b0 < 0x80) {
        *cp_out = b0;
        return 1;
    } else if ((b0 & 0xE0) == 0xC0) {
        len = 2;
        cp = b0 & 0x1Fu;
        min_cp = 0x80;
    } else if ((b0 & 0xF0) == 0xE0) {
        len = 3;
        cp = b0 & 0x0Fu;
        min_cp = 0x800;
    } else if ((b0 & 0xF8) == 0xF0) {
        len = 4;
        cp = b0 & 0x07u;
        min_cp = 0x10000;
    } else {
        return 0;
    }
    if (i + len > text.size()) return 0;
    for (std::size_t k = 1; k < len; ++k) {
        const unsigned char b = byte(i + k);
        if ((b & 0xC0) != 0x80) return 0;
        cp = (cp << 6) | (b & 0x3Fu);
    }
    if (cp < min_cp || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
    *cp_out = cp;
    return len;
}

void json_append_utf8(std::string& out, std::uint32_t cp) {
    if (cp < 0x80) {
        out.push_back(static_cast<char>(cp));
    } else if (cp < 0x800) {
        out.push_back(static_cast<char>(0xC0 | (cp >> 6)));
        out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
    } else if (cp < 0x10000) {
        out.push_back(static_cast<char>(0xE0 | (cp >> 12)));
        out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
        out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
    } else {
        out.push_back(static_cast<char>(0xF0 | (cp >> 18)));
        out.push_back(static_cast<char>(0x80 | ((cp >> 12) & 0x3F)));
        out.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
        out.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
    }
}

bool json_parse_double(std::string_view s, double* out) {
#if MJT_JSON_HAS_FP_CHARCONV
    const char* first = s.data();
    const char* last = s.data() + s.size();
    const auto res = std::from_chars(first, last, *out);
    // Out-of-range magnitudes (1e999) parse as errors: strict JSON receivers reject them too.
    return res.ec == std::errc() && res.ptr == last;
#else
    std::istringstream in{std::string(s)};
    in.imbue(std::locale::classic());
    in >> *out;
    return !in.fail() && std::isfinite(*out);
#endif
}

class JsonParser {
public:
    JsonParser(std::string_view text, ParseOptions options) : text_(text), options_(options) {}

    ParseResult run() {
        ParseResult result;
        skip_ws();
        Value v;
        if (!parse_value(v, 0)) {
            result.error = "offset " + std::to_string(err_offset_) + ": " + err_;
            result.offset = err_offset_;
            result.kind = err_kind_;
            return result;
        }
        skip_ws();
        if (pos_ != text_.size()) {
            result.offset = pos_;
            result.kind = ParseError::Syntax;
            result.error = "offset " + std::to_string(pos_) + ": trailing characters after JSON value";
            return result;
        }
        result.ok = true;
        result.value = std::move(v);
        return result;
    }

private:
    bool fail(const std::string& msg, ParseError kind = ParseError::Syntax) {
        if (err_.empty()) {
            err_ = msg;
            err_offset_ = pos_;
            // Running off the end anywhere means the document was cut short.
            err_kind_ = pos_ >= text_.size() ? ParseError::Truncated : kind;
        }
        return false;
    }

    bool non_finite(const char* word, double value, Value& out) {
        const std::size_t n = std::strlen(word);
        if (text_.substr(pos_, n) != std::string_view(word, n)) {
            if (text_.size() - pos_ < n && std::string_view(word, n).substr(0, text_.size() - pos_) ==
                                                   text_.substr(pos_)) {
                pos_ = text_.size();
                return fail("unexpected end of input");
            }
            return fail(std::string("invalid literal (expected '") + word + "')");
        }
        if (!options_.allow_non_finite) {
            return fail(std::string("non-finite number '") + word + "' is not JSON", ParseError::NonFinite);
        }
        pos_ += n;
        out = Value::number(value);
        return true;
    }

    void skip_ws() {
        while (pos_ < text_.size()) {
            const char c = text_[pos_];
            if (c == ' ' || c == '\t' || c == '\n' || c == '\r') {
                ++pos_;
            } else {
                break;
            }
        }
    }

    bool literal(const char* word) {
        const std::size_t n = std::strlen(word);
        if (text_.substr(pos_, n) != std::string_view(word, n)) {
            if (text_.size() - pos_ < n && std::string_view(word, n).substr(0, text_.size() - pos_) ==
                                                   text_.substr(pos_)) {
                pos_ = text_.size();
                return fail("unexpected end of input");
            }
            return fail(std::string("invalid literal (expected '") + word + "')");
        }
        pos_ += n;
        return true;
    }

    bool parse_value(Value& out, int depth) {
        if (depth > kMaxDepth) return fail("nesting deeper than " + std::to_string(kMaxDepth));
        if (pos_ >= text_.size()) return fail("unexpected end of input");
        const char c = text_[pos_];
        switch (c) {
            case '{': return parse_object(out, depth);
            case '[': return parse_array(out, depth);
            case '"': return parse_string(out.assign_string());
            case 't':
                if (!literal("true")) return false;
                out = Value::boolean(true);
                return true;
            case 'f':
                if (!literal("false")) return false;
                out = Value::boolean(false);
                return true;
            case 'n':
                if (!literal("null")) return false;
                out = Value::null();
                return true;
            case 'N': return non_finite("NaN", std::numeric_limits<double>::quiet_NaN(), out);
            case 'I': return non_finite("Infinity", std::numeric_limits<double>::infinity(), out);
            default:
                if (c == '-' && pos_ + 1 < text_.size() && text_[pos_ + 1] == 'I') {
                    return non_finite("-Infinity", -std::numeric_limits<double>::infinity(), out);
                }
                if (c == '-' || (c >= '0' && c <= '9')) return parse_number(out);
                return fail(std::string("unexpected character '") + c + "'");
        }
    }

    bool parse_number(Value& out) {
        const std::size_t start = pos_;
        bool integral = true;
        if (text_[pos_] == '-') ++pos_;
        if (pos_ >= text_.size()) return fail("truncated number");
        if (text_[pos_] == '0') {
            ++pos_;
            if (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') {
                return fail("leading zeros are not allowed in numbers");
            }
        } else if (text_[pos_] >= '1' && text_[pos_] <= '9') {
            while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') ++pos_;
        } else {
            return fail("invalid number");
        }
        if (pos_ < text_.size() && text_[pos_] == '.') {
            integral = false;
            ++pos_;
            const std::size_t digits = pos_;
            while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') ++pos_;
            if (pos_ == digits) return fail("expected digits after decimal point");
        }
        if (pos_ < text_.size() && (text_[pos_] == 'e' || text_[pos_] == 'E')) {
            integral = false;
            ++pos_;
            if (pos_ < text_.size() && (text_[pos_] == '+' || text_[pos_] == '-')) ++pos_;
            const std::size_t digits = pos_;
            while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') ++pos_;
            if (pos_ == digits) return fail("expected digits in exponent");
        }
        const std::string_view token = text_.substr(start, pos_ - start);
        if (integral) {
            std::int64_t i = 0;
            const auto res = std::from_chars(token.data(), token.data() + token.size(), i);
            if (res.ec == std::errc() && res.ptr == token.data() + token.size()) {
                out.assign_integer(i);
                return true;
            }
            // Too large for int64: keep it as a double below.
        }
        double d = 0.0;
        if (!json_parse_double(token, &d)) {
            // Out of double range: tiny magnitudes round to zero (as Python's float() does),
            // huge ones are infinite.
            const bool negative = token[0] == '-';
            if (decimal_exponent(token) <= 0) {
                out.assign_number(negative ? -0.0 : 0.0);
                return true;
            }
            if (!options_.allow_non_finite) {
                pos_ = start;
                return fail("number out of range", ParseError::NonFinite);
            }
            const double inf = std::numeric_limits<double>::infinity();
            out.assign_number(negative ? -inf : inf);
            return true;
        }
        out.assign_number(d);
        return true;
    }

    // Power of ten of the leading significant digit of a valid JSON number token, roughly:
    // > 0 for magnitudes >= 1, <= 0 below. Only its sign is used.
    static long decimal_exponent(std::string_view token) {
        std::size_t i = token[0] == '-' ? 1 : 0;
        long int_digits = 0;
        bool significant = false;
        long leading_frac_zeros = 0;
        for (; i < token.size() && token[i] >= '0' && token[i] <= '9'; ++i) {
            if (token[i] != '0') significant = true;
            if (significant) ++int_digits;
        }
        if (i < token.size() && token[i] == '.') {
            for (++i; i < token.size() && token[i] >= '0' && token[i] <= '9'; ++i) {
                if (!significant && token[i] == '0') ++leading_frac_zeros;
                if (token[i] != '0') significant = true;
            }
        }
        long exponent = 0;
        if (i < token.size() && (token[i] == 'e' || token[i] == 'E')) {
            ++i;
            bool neg = false;
            if (i < token.size() && (token[i] == '+' || token[i] == '-')) neg = token[i++] == '-';
            for (; i < token.size(); ++i) {
                if (exponent < 1000000) exponent = exponent * 10 + (token[i] - '0');
            }
            if (neg) exponent = -exponent;
        }
        const long base = int_digits > 0 ? int_digits : -leading_frac_zeros;
        return base + exponent;
    }

    bool parse_hex4(std::uint32_t* out) {
        if (pos_ + 4 > text_.size()) return fail("truncated \\u escape");
        std::uint32_t v = 0;
        for (int k = 0; k < 4; ++k) {
            const char h = text_[pos_++];
            v <<= 4;
            if (h >= '0' && h <= '9') {
                v |= static_cast<std::uint32_t>(h - '0');
            } else if (h >= 'a' && h <= 'f') {
                v |= static_cast<std::uint32_t>(h - 'a' + 10);
            } else if (h >= 'A' && h <= 'F') {
                v |= static_cast<std::uint32_t>(h - 'A' + 10);
            } else {
                --pos_;
                return fail("invalid hex digit in \\u escape");
            }
        }
        *out = v;
        return true;
    }

    bool parse_string(std::string& out) {
        ++pos_;  // opening quote
        while (true) {
            if (pos_ >= text_.size()) return fail("unterminated string");
            const unsigned char c = static_cast<unsigned char>(text_[pos_]);
            if (c == '"') {
                ++pos_;
                return true;
            }
            if (c < 0x20) return fail("control character in string");
            if (c < 0x80 && c != '\\') {
                // Fast path: a run of plain ASCII, appended at once.
                std::size_t end = pos_ + 1;
                while (end < text_.size()) {
                    const unsigned char d = static_cast<unsigned char>(text_[end]);
                    if (d < 0x20 || d >= 0x80 || d == '"' || d == '\\') break;
                    ++end;
                }
                out.append(text_.data() + pos_, end - pos_);
                pos_ = end;
                continue;
            }
            if (c == '\\') {
                ++pos_;
                if (pos_ >= text_.size()) return fail("unterminated escape");
                const char e = text_[pos_++];
                switch (e) {
                    case '"': out.push_back('"'); break;
                    case '\\': out.push_back('\\'); break;
                    case '/': out.push_back('/'); break;
                    case 'b': out.push_back('\b'); break;
                    case 'f': out.push_back('\f'); break;
                    case 'n': out.push_back('\n'); break;
                    case 'r': out.push_back('\r'); break;
                    case 't': out.push_back('\t'); break;
                    case 'u': {
                        std::uint32_t cp = 0;
                        if (!parse_hex4(&cp)) return false;
                        if (cp >= 0xD800 && cp <= 0xDBFF) {
                            std::uint32_t lo = 0;
                            if (text_.substr(pos_, 2) != "\\u") return fail("lone high surrogate");
                            pos_ += 2;
                            if (!parse_hex4(&lo)) return false;
                            if (lo < 0xDC00 || lo > 0xDFFF) return fail("invalid low surrogate");
                            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
                        } else if (cp >= 0xDC00 && cp <= 0xDFFF) {
                            return fail("lone low surrogate");
                        }
                        json_append_utf8(out, cp);
                        break;
                    }
                    default:
                        --pos_;
                        return fail(std::string("invalid escape '\\") + e + "'");
                }
                continue;
            }
            std::uint32_t cp = 0;
            const std::size_t len = json_utf8_sequence(text_, pos_, &cp);
            if (len == 0) return fail("invalid UTF-8 in string");
            out.append(text_.data() + pos_, len);
            pos_ += len;
        }
    }

    bool parse_array(Value& out, int depth) {
        ++pos_;
        out = Value::array();
        out.items().reserve(4);
        skip_ws();
        if (pos_ < text_.size() && text_[pos_] == ']') {
            ++pos_;
            return true;
        }
        while (true) {
            skip_ws();
            // Parsed in place: nothing below touches `out` until the item is complete.
            if (!parse_value(out.push_back(Value()), depth + 1)) return false;
            skip_ws();
            if (pos_ >= text_.size()) return fail("unterminated array");
            if (text_[pos_] == ',') {
                ++pos_;
                continue;
            }
            if (text_[pos_] == ']') {
                ++pos_;
                return true;
            }
            return fail("expected ',' or ']' in array");
        }
    }

    bool parse_object(Value& out, int depth) {
        ++pos_;
        out = Value::object();
        out.members().reserve(16);  // a manifest entity has 11
        skip_ws();
        if (pos_ < text_.size() && text_[pos_] == '}') {
            ++pos_;
            return true;
        }
        while (true) {
            skip_ws();
            if (pos_ >= text_.size() || text_[pos_] != '"') return fail("expected string key in object");
            std::string key;
            if (!parse_string(key)) return false;
            skip_ws();
            if (pos_ >= text_.size() || text_[pos_] != ':') return fail("expected ':' after object key");
            ++pos_;
            skip_ws();
            // A repeated key keeps the last value (at the first one's place), as Python's json
            // and pydantic do.
            Value* slot = nullptr;
            for (Member& m : out.members()) {
                if (m.first == key) {
                    m.second = Value();
                    slot = &m.second;
                    break;
                }
            }
            if (slot == nullptr) slot = &out.set(std::move(key), Value());
            if (!parse_value(*slot, depth + 1)) return false;
            skip_ws();
            if (pos_ >= text_.size()) return fail("unterminated object");
            if (text_[pos_] == ',') {
                ++pos_;
                continue;
            }
            if (text_[pos_] == '}') {
                ++pos_;
                return true;
            }
            return fail("expected ',' or '}' in object");
        }
    }

    std::string_view text_;
    ParseOptions options_;
    std::size_t pos_ = 0;
    std::string err_;
    std::size_t err_offset_ = 0;
    ParseError err_kind_ = ParseError::None;
};

void json_dump_string(std::string& out, const std::string& s) {
    static const char* const kHex = "0123456789abcdef";
    out.push_back('"');
    for (const char ch : s) {
        const unsigned char c = static_cast<unsigned char>(ch);
        switch (c) {
            case '"': out += "\\\""; break;
            case '\\': out += "\\\\"; break;
            case '\n': out += "\\n"; break;
            case '\r': out += "\\r"; break;
            case '\t': out += "\\t"; break;
            case '\b': out += "\\b"; break;
            case '\f': out += "\\f"; break;
            default:
                if (c < 0x20) {
                    out += "\\u00";
                    out.push_back(kHex[c >> 4]);
                    out.push_back(kHex[c & 0xF]);
                } else {
                    out.push_back(ch);
                }
        }
    }
    out.push_back('"');
}

void json_dump_value(std::string& out, const Value& v) {
    switch (v.type()) {
        case Type::Null: out += "null"; break;
        case Type::Bool: out += v.as_bool() ? "true" : "false"; break;
        case Type::Number:
            if (v.is_integer_literal()) {
                out += std::to_string(v.as_int());
            } else {
                append_double(out, v.as_double());
            }
            break;
        case Type::String: json_dump_string(out, v.as_string()); break;
        case Type::Array: {
            out.push_back('[');
            bool first = true;
            for (const Value& item : v.items()) {
                if (!first) out.push_back(',');
                first = false;
                json_dump_value(out, item);
            }
            out.push_back(']');
            break;
        }
        case Type::Object: {
            out.push_back('{');
            bool first = true;
            for (const Member& m : v.members()) {
                if (!first) out.push_back(',');
                first = false;
                json_dump_string(out, m.first);
                out.push_back(':');
                json_dump_value(out, m.second);
            }
            out.push_back('}');
            break;
        }
    }
}

}  // namespace

ParseResult parse(std::string_view text, ParseOptions options) {
    return JsonParser(text, options).run();
}

bool is_valid_utf8(std::string_view text) {
    std::size_t i = 0;
    const std::size_t n = text.size();
    while (i < n) {
        // ASCII runs (all of a manifest but its odd non-ASCII string) skip the decoder, eight
        // bytes at a time.
        if (i + 8 <= n) {
            std::uint64_t word = 0;
            std::memcpy(&word, text.data() + i, 8);
            if ((word & 0x8080808080808080ull) == 0) {
                i += 8;
                continue;
            }
        }
        if (static_cast<unsigned char>(text[i]) < 0x80) {
            ++i;
            continue;
        }
        std::uint32_t cp = 0;
        const std::size_t len = json_utf8_sequence(text, i, &cp);
        if (len == 0) return false;
        i += len;
    }
    return true;
}

void append_double(std::string& out, double d) {
    if (!std::isfinite(d)) {
        out += "null";
        return;
    }
    if (d == 0.0) {
        out += std::signbit(d) ? "-0.0" : "0.0";
        return;
    }
#if MJT_JSON_HAS_FP_CHARCONV
    char buf[64];
    const auto res = std::to_chars(buf, buf + sizeof(buf), d);
    std::string_view s(buf, static_cast<std::size_t>(res.ptr - buf));
#else
    std::string s;
    for (int precision = 15; precision <= 17; ++precision) {
        std::ostringstream os;
        os.imbue(std::locale::classic());
        os.precision(precision);
        os << d;
        s = os.str();
        double back = 0.0;
        if (json_parse_double(s, &back) && back == d) break;
    }
#endif
    out.append(s.data(), s.size());
    // Keep doubles recognisable as floats on the wire ("2.0", not "2").
    if (s.find_first_of(".eEn") == std::string_view::npos) out += ".0";
}

std::string dump(const Value& value) {
    std::string out;
    json_dump_value(out, value);
    return out;
}

}  // namespace json
}  // namespace mjt
