// Fragmented manifests in the core: the part header, reassembly, and every way parts go wrong
// (shuffled, duplicated, missing, truncated, interleaved, corrupted, fuzzed headers).
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "mjt/fragment.hpp"
#include "mjt/icd.hpp"
#include "mjt_test.hpp"

using namespace mjt;

namespace {

// A deterministic stand-in for a manifest's JSON (reassembly does not look inside it).
std::string payload(std::size_t n, unsigned seed) {
    std::string s;
    s.reserve(n);
    std::uint32_t x = 2463534242u ^ seed;
    for (std::size_t i = 0; i < n; ++i) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        s.push_back(static_cast<char>('a' + x % 26));
    }
    return s;
}

struct Drops {
    std::vector<std::string> reasons;
    std::vector<std::string> messages;
    fragment::Reassembler::DropFn fn() {
        return [this](icd::DropReason r, const std::string& m) {
            reasons.push_back(icd::to_string(r));
            messages.push_back(m);
        };
    }
};

std::vector<std::string> parts_of(const std::string& json, std::uint32_t seq, std::uint64_t tick = 7) {
    return fragment::split_manifest(json, seq, tick, 1.0 / 60.0);
}

// Feeds every datagram at time t; returns the manifests completed.
std::vector<std::string> feed_all(fragment::Reassembler& r, const std::vector<std::string>& ds, const std::string& src = "a",
                                  double t = 0.0) {
    std::vector<std::string> out;
    for (const std::string& d : ds) {
        std::string whole;
        if (r.feed(d, src, t, &whole)) out.push_back(whole);
    }
    return out;
}

using Strings = std::vector<std::string>;

}  // namespace

MJT_TEST(crc32_matches_zlib) {
    // zlib.crc32(b"123456789") == 0xCBF43926, the CRC-32 check value.
    MJT_CHECK_EQ(fragment::crc32("123456789"), 0xCBF43926u);
    MJT_CHECK_EQ(fragment::crc32(""), 0u);
    // Lengths around the 8-byte steps, and a long odd one: values from Python's zlib.crc32 of
    // bytes((i * 7 + 3) % 256 for i in range(781)) and its prefixes.
    std::string data;
    for (int i = 0; i < 781; ++i) data.push_back(static_cast<char>((i * 7 + 3) % 256));
    MJT_CHECK_EQ(fragment::crc32(data), 0xC21AA6E9u);
    const std::pair<std::size_t, std::uint32_t> prefixes[] = {{1, 0x4B0BBE37u},  {7, 0x54491CDBu},  {8, 0xE2E35978u},
                                                              {9, 0x3D351CFEu},  {15, 0x7C619EDCu}, {16, 0x191F3D9Fu},
                                                              {17, 0x7BA75EE3u}};
    for (const auto& p : prefixes) MJT_CHECK_EQ(fragment::crc32(std::string_view(data).substr(0, p.first)), p.second);
}

MJT_TEST(small_manifest_is_one_plain_datagram_large_one_numbered_parts) {
    const std::string small = payload(1000, 1);
    MJT_CHECK(fragment::split_manifest(small, 1, 0) == Strings{small});
    const std::string big = payload(200000, 2);
    const Strings parts = parts_of(big, 9);
    MJT_CHECK_EQ(parts.size(), static_cast<std::size_t>(4));
    for (std::size_t i = 0; i < parts.size(); ++i) {
        MJT_CHECK(parts[i].size() <= icd::kMaxDatagramBytes);
        MJT_CHECK(fragment::is_part(parts[i]));
        fragment::PartHeader h;
        std::string_view chunk;
        const icd::Verdict v = fragment::parse_part(parts[i], &h, &chunk);
        MJT_CHECK(v.ok());
        MJT_CHECK_EQ(h.index, static_cast<std::uint16_t>(i));
        MJT_CHECK_EQ(h.count, static_cast<std::uint16_t>(4));
        MJT_CHECK_EQ(h.sequence, 9u);
        MJT_CHECK_EQ(h.total, 200000u);
        MJT_CHECK_EQ(h.crc32, fragment::crc32(big));
        MJT_CHECK_EQ(h.period_us, 16667u);
    }
}

MJT_TEST(shuffled_parts_give_the_manifest_once) {
    const std::string big = payload(300000, 3);
    Strings parts = parts_of(big, 1);
    std::reverse(parts.begin(), parts.end());
    std::swap(parts[1], parts[3]);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, parts) == Strings{big});
    MJT_CHECK(drops.reasons.empty());
    MJT_CHECK_EQ(r.pending(), static_cast<std::size_t>(0));
}

MJT_TEST(duplicated_parts_are_counted_and_delivered_once) {
    const std::string big = payload(150000, 4);
    const Strings p = parts_of(big, 1);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, {p[0], p[0], p[1], p[2], p[1]}) == Strings{big});
    MJT_CHECK(drops.reasons == (Strings{"duplicate", "duplicate"}));
}

MJT_TEST(missing_part_is_incomplete_after_one_period_and_its_late_part_stale) {
    const std::string big = payload(150000, 5);
    const Strings p = parts_of(big, 1);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, {p[0], p[1]}, "a", 10.0).empty());
    MJT_CHECK_EQ(r.expire(10.0 + 0.5 / 60), static_cast<std::size_t>(0));
    MJT_CHECK_EQ(r.expire(10.0 + 1.1 / 60), static_cast<std::size_t>(1));
    MJT_CHECK(feed_all(r, {p[2]}, "a", 10.1).empty());
    MJT_CHECK(drops.reasons == (Strings{"incomplete", "stale"}));
    MJT_CHECK(drops.messages[0].find("2 of 3 parts") != std::string::npos);
}

MJT_TEST(truncated_part_is_refused_and_never_delivered) {
    const std::string big = payload(150000, 6);
    Strings p = parts_of(big, 1);
    p[2].resize(p[2].size() - 100);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, p).empty());
    r.expire(1.0);
    MJT_CHECK(drops.reasons == (Strings{"truncated", "incomplete"}));
}

MJT_TEST(interleaved_manifests_complete_in_order_and_an_overtaken_one_is_incomplete) {
    const std::string a = payload(150000, 7), b = payload(150000, 8);
    const Strings pa = parts_of(a, 1), pb = parts_of(b, 2, 8);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, {pa[0], pb[0], pa[1], pb[1], pa[2], pb[2]}) == (Strings{a, b}));
    MJT_CHECK(drops.reasons.empty());
    const Strings pc = parts_of(a, 3), pd = parts_of(b, 4, 8);
    MJT_CHECK(feed_all(r, {pc[0], pd[0], pd[1], pd[2], pc[1]}) == Strings{b});
    MJT_CHECK(drops.reasons == (Strings{"incomplete", "stale"}));
}

MJT_TEST(two_senders_with_the_same_sequence_do_not_mix) {
    const std::string a = payload(150000, 9), b = payload(150000, 10);
    const Strings pa = parts_of(a, 1), pb = parts_of(b, 1);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    std::vector<std::string> got;
    for (std::size_t i = 0; i < pa.size(); ++i) {
        std::string w;
        if (r.feed(pa[i], "a", 0, &w)) got.push_back(w);
        if (r.feed(pb[i], "b", 0, &w)) got.push_back(w);
    }
    MJT_CHECK(got == (Strings{a, b}));
    MJT_CHECK(drops.reasons.empty());
}

MJT_TEST(corrupted_payload_fails_the_digest_and_contradicting_header_is_a_bad_part) {
    const std::string big = payload(150000, 11);
    Strings p = parts_of(big, 1);
    p[1][fragment::kHeaderBytes + 5] ^= 0x01;
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, p).empty());
    Strings q = parts_of(big, 2);
    q[1][21] ^= 0x01;  // the low byte of the tick
    MJT_CHECK(feed_all(r, {q[0], q[1]}).empty());
    MJT_CHECK(drops.reasons == (Strings{"digest", "bad_part"}));
}

MJT_TEST(sequences_wrap_and_first_manifest_joined_midway_is_not_a_loss) {
    const std::string big = payload(150000, 12);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    MJT_CHECK(feed_all(r, {parts_of(big, 0xFFFFFFFEu)[2]}).empty());  // its start was before us
    for (std::uint32_t seq : {0xFFFFFFFFu, 0u, 1u}) MJT_CHECK(feed_all(r, parts_of(big, seq)) == Strings{big});
    r.expire(5.0);
    MJT_CHECK(drops.reasons.empty());
    MJT_CHECK_EQ(r.joined_mid_manifest(), static_cast<std::size_t>(1));
    MJT_CHECK(feed_all(r, {parts_of(big, 0xFFFFFFFDu)[0]}).empty());
    MJT_CHECK(drops.reasons == Strings{"stale"});
}

MJT_TEST(fuzzed_headers_are_counted_never_crash) {
    const std::string big = payload(150000, 13);
    const Strings good = parts_of(big, 1);
    std::uint32_t x = 12345;
    auto next = [&x] {
        x = x * 1664525u + 1013904223u;
        return x >> 8;
    };
    std::size_t refused = 0;
    for (int trial = 0; trial < 3000; ++trial) {
        Drops drops;
        fragment::Reassembler r(drops.fn());
        Strings ds = good;
        std::string& d = ds[next() % ds.size()];
        const int flips = 1 + static_cast<int>(next() % 4);
        for (int k = 0; k < flips; ++k) d[next() % (fragment::kHeaderBytes + 8)] = static_cast<char>(next() & 0xFF);
        if (next() % 3 == 0) d.resize(next() % (d.size() + 1));
        const Strings out = feed_all(r, ds);
        r.expire(10.0);
        // Never wrong bytes: what completes is the original, or nothing (and a drop says why).
        MJT_CHECK(out.empty() || out == Strings{big});
        if (out.empty()) {
            MJT_CHECK(!drops.reasons.empty());
            ++refused;
        }
    }
    MJT_CHECK(refused > 0);
    Drops drops;
    fragment::Reassembler r(drops.fn());
    std::string w;
    MJT_CHECK(!r.feed(std::string("\x89MJP\x01", 5), "a", 0, &w));
    MJT_CHECK(!r.feed(std::string("\x89MJP\x02\x00\x00\x00\x00\x02", 10) + std::string(40, '\0'), "a", 0, &w));
    MJT_CHECK(drops.reasons == (Strings{"bad_part", "version"}));
}

MJT_TEST(reassembled_manifest_is_validated_with_the_manifest_limit) {
    const std::string big(200000, ' ');
    icd::ScenarioManifest m;
    MJT_CHECK(icd::parse_manifest(big, &m).reason == icd::DropReason::Oversized);
    MJT_CHECK(icd::parse_manifest(big, &m, icd::kMaxManifestBytes).reason == icd::DropReason::MalformedJson);
}

MJT_TEST_MAIN()
