// Fragmented manifests (ICD 1.1): the part header and reassembly, as mjtestbed/transport/fragment.py.
//
// A manifest whose JSON fits one datagram is that JSON; a larger one is n part datagrams, each a
// 34-byte big-endian header and a chunk of the JSON:
//
//   0 magic 89 4D 4A 50 | 4 format u8 = 1 | 5 flags u8 = 0 | 6 index u16 | 8 count u16
//   10 sequence u32 | 14 tick u64 | 22 total u32 | 26 crc32 u32 (of the whole) | 30 period_us u32
//   34 chunk i = bytes [i*S, min((i+1)*S, total)) of the JSON, S = ceil(total / count)
//
// The Reassembler returns the whole JSON only when every part is in and the CRC-32 matches: a
// half manifest is never delivered. A manifest still missing a part one period after its latest
// part (or overtaken by a newer manifest of the same sender) is dropped as "incomplete"; a part
// of a manifest older than one delivered or dropped is "stale".
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "mjt/icd.hpp"

namespace mjt {
namespace fragment {

constexpr unsigned char kMagic[4] = {0x89, 'M', 'J', 'P'};
constexpr int kFormat = 1;
constexpr std::size_t kHeaderBytes = 34;

struct PartHeader {
    std::uint16_t index = 0;
    std::uint16_t count = 0;
    std::uint32_t sequence = 0;
    std::uint64_t tick = 0;
    std::uint32_t total = 0;
    std::uint32_t crc32 = 0;
    std::uint32_t period_us = 0;
    std::size_t chunk_size() const { return count ? (total + count - 1) / count : 0; }
};

/// CRC-32 (IEEE 802.3, the one zlib.crc32 computes).
std::uint32_t crc32(std::string_view bytes);

/// True when the datagram starts with the part magic.
bool is_part(std::string_view datagram);

/// Decodes and checks one part; `verdict.reason` is bad_part, version, oversized or truncated.
icd::Verdict parse_part(std::string_view datagram, PartHeader* header, std::string_view* chunk,
                        std::size_t max_manifest_bytes = icd::kMaxManifestBytes);

/// The datagrams of one manifest's JSON: {json} when it fits max_datagram_bytes.
std::vector<std::string> split_manifest(std::string_view json, std::uint32_t sequence, std::uint64_t tick,
                                        double period_s = 0.0, std::size_t max_datagram_bytes = icd::kMaxDatagramBytes);

struct ReassemblerConfig {
    double default_timeout_s = 0.1;  ///< when the header gives no period
    std::size_t max_pending = 4;     ///< manifests in progress per sender
    std::size_t max_sources = 64;    ///< senders tracked
    std::size_t max_manifest_bytes = icd::kMaxManifestBytes;
};

/// Collects parts per sender (any string key, e.g. "127.0.0.1:5000"). Not thread-safe: one
/// receive thread owns it.
class Reassembler {
public:
    /// Called for every refused part or dropped manifest (reason, message).
    using DropFn = std::function<void(icd::DropReason, const std::string&)>;

    explicit Reassembler(DropFn drop, ReassemblerConfig cfg = {});

    /// Takes one part datagram received at `now_s`; true when it completed a manifest, whose
    /// JSON is then in `*whole`.
    bool feed(std::string_view datagram, const std::string& source, double now_s, std::string* whole);

    /// Drops every manifest still missing parts one period after its latest part; returns how many.
    std::size_t expire(double now_s);

    std::size_t pending() const;
    std::size_t parts() const { return parts_; }
    std::size_t completed() const { return completed_; }
    /// First manifests of a sender that had begun before this receiver started (not a loss).
    std::size_t joined_mid_manifest() const { return joined_; }

private:
    struct Pending {
        PartHeader header;
        std::vector<std::string> chunks;
        std::vector<bool> have;
        std::size_t received = 0;
        double period_s = 0.1;
        double deadline_s = 0.0;
        bool first_of_source = false;
        std::uint64_t order = 0;
    };
    struct Source {
        std::map<std::uint32_t, Pending> pending;  // by sequence
        bool any_done = false;
        std::uint32_t last_done = 0;
        std::deque<std::uint32_t> delivered;
        std::uint64_t last_heard = 0;
    };
    void retire(Source& src, const Pending& p, const std::string& why);
    void abandon(const Pending& p, const std::string& why);

    DropFn drop_;
    ReassemblerConfig cfg_;
    std::map<std::string, Source> sources_;
    std::size_t parts_ = 0, completed_ = 0, joined_ = 0;
    std::uint64_t clock_ = 0;  // arrival order of parts and sources
};

/// Serial-number order (RFC 1982) of 32-bit sequences: a comes after b.
inline bool newer(std::uint32_t a, std::uint32_t b) { return a != b && static_cast<std::uint32_t>(a - b) < 0x80000000u; }

}  // namespace fragment
}  // namespace mjt
