#include "mjt/fragment.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace mjt {
namespace fragment {

namespace {

std::uint32_t crc_table_entry(std::uint32_t c) {
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    return c;
}

// Slicing-by-8 (Intel's method): eight bytes a step through eight derived tables, about four
// times the byte-at-a-time speed; a 1000-entity manifest (300 kB) is checked on every arrival.
struct CrcTable {
    std::uint32_t t[8][256];
    CrcTable() {
        for (std::uint32_t i = 0; i < 256; ++i) t[0][i] = crc_table_entry(i);
        for (std::uint32_t i = 0; i < 256; ++i) {
            for (int k = 1; k < 8; ++k) t[k][i] = (t[k - 1][i] >> 8) ^ t[0][t[k - 1][i] & 0xFFu];
        }
    }
};

std::uint64_t get_be(const unsigned char* p, int n) {
    std::uint64_t v = 0;
    for (int i = 0; i < n; ++i) v = (v << 8) | p[i];
    return v;
}

void put_be(std::string& out, std::uint64_t v, int n) {
    for (int i = n - 1; i >= 0; --i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFFu));
}

icd::Verdict refuse(icd::DropReason reason, std::string message) {
    icd::Verdict v;
    v.reason = reason;
    v.error = std::move(message);
    return v;
}

std::string describe(const PartHeader& h) {
    return "manifest seq " + std::to_string(h.sequence) + " (tick " + std::to_string(h.tick) + ")";
}

}  // namespace

std::uint32_t crc32(std::string_view bytes) {
    static const CrcTable table;
    const auto& t = table.t;
    std::uint32_t c = 0xFFFFFFFFu;
    const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
    std::size_t n = bytes.size();
    for (; n >= 8; n -= 8, p += 8) {
        // Little-endian assembly of the bytes by hand: the same result on any host byte order.
        const std::uint32_t lo = c ^ (static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
                                      static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24);
        c = t[7][lo & 0xFFu] ^ t[6][(lo >> 8) & 0xFFu] ^ t[5][(lo >> 16) & 0xFFu] ^ t[4][lo >> 24] ^ t[3][p[4]] ^
            t[2][p[5]] ^ t[1][p[6]] ^ t[0][p[7]];
    }
    for (; n > 0; --n, ++p) c = t[0][(c ^ *p) & 0xFFu] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

bool is_part(std::string_view d) { return d.size() >= 4 && std::memcmp(d.data(), kMagic, 4) == 0; }

icd::Verdict parse_part(std::string_view d, PartHeader* header, std::string_view* chunk, std::size_t max_manifest_bytes) {
    using icd::DropReason;
    if (d.size() < kHeaderBytes) {
        return refuse(DropReason::BadPart, "part datagram of " + std::to_string(d.size()) + " bytes is shorter than the " +
                                               std::to_string(kHeaderBytes) + "-byte part header");
    }
    const auto* p = reinterpret_cast<const unsigned char*>(d.data());
    if (std::memcmp(p, kMagic, 4) != 0) return refuse(DropReason::BadPart, "part magic is wrong");
    if (p[4] != kFormat) {
        return refuse(DropReason::Version, "part format " + std::to_string(p[4]) + " is unknown (this receiver reads " +
                                               std::to_string(kFormat) + ")");
    }
    if (p[5] != 0) return refuse(DropReason::BadPart, "part flags must be 0 (reserved)");
    PartHeader h;
    h.index = static_cast<std::uint16_t>(get_be(p + 6, 2));
    h.count = static_cast<std::uint16_t>(get_be(p + 8, 2));
    h.sequence = static_cast<std::uint32_t>(get_be(p + 10, 4));
    h.tick = get_be(p + 14, 8);
    h.total = static_cast<std::uint32_t>(get_be(p + 22, 4));
    h.crc32 = static_cast<std::uint32_t>(get_be(p + 26, 4));
    h.period_us = static_cast<std::uint32_t>(get_be(p + 30, 4));
    if (h.count == 0 || h.index >= h.count) {
        return refuse(DropReason::BadPart, "part index " + std::to_string(h.index) + " of count " + std::to_string(h.count) +
                                               ": need 0 <= index < count");
    }
    if (h.tick > static_cast<std::uint64_t>(icd::kMaxTick)) return refuse(DropReason::BadPart, "part tick is over 2**53");
    if (h.total > max_manifest_bytes) {
        return refuse(DropReason::Oversized, "manifest of " + std::to_string(h.total) + " bytes in parts is over max_manifest_bytes " +
                                                 std::to_string(max_manifest_bytes));
    }
    const std::size_t size = h.chunk_size();
    if (h.total == 0 || (static_cast<std::size_t>(h.count) - 1) * size >= h.total) {
        return refuse(DropReason::BadPart, std::to_string(h.count) + " parts cannot carry a manifest of " + std::to_string(h.total) + " bytes");
    }
    const std::size_t start = static_cast<std::size_t>(h.index) * size;
    const std::size_t want = std::min(start + size, static_cast<std::size_t>(h.total)) - start;
    const std::size_t got = d.size() - kHeaderBytes;
    if (got != want) {
        return refuse(got < want ? DropReason::Truncated : DropReason::BadPart,
                      "part " + std::to_string(h.index + 1) + "/" + std::to_string(h.count) + " of " + describe(h) + " carries " +
                          std::to_string(got) + " bytes; its header says " + std::to_string(want));
    }
    if (header) *header = h;
    if (chunk) *chunk = d.substr(kHeaderBytes);
    return {};
}

std::vector<std::string> split_manifest(std::string_view json, std::uint32_t sequence, std::uint64_t tick, double period_s,
                                        std::size_t max_datagram_bytes) {
    if (json.size() <= max_datagram_bytes) return {std::string(json)};
    const std::size_t room = max_datagram_bytes > kHeaderBytes ? max_datagram_bytes - kHeaderBytes : 0;
    if (room == 0) return {};
    const std::size_t total = json.size();
    const std::size_t count = (total + room - 1) / room;
    if (count > 0xFFFF) return {};
    const std::size_t size = (total + count - 1) / count;
    const double us = std::isfinite(period_s) && period_s > 0 ? std::min(period_s * 1e6, 4294967295.0) : 0.0;
    const std::uint32_t crc = crc32(json);
    std::vector<std::string> out;
    for (std::size_t i = 0; i < count; ++i) {
        std::string d(reinterpret_cast<const char*>(kMagic), 4);
        d.push_back(static_cast<char>(kFormat));
        d.push_back('\0');
        put_be(d, i, 2);
        put_be(d, count, 2);
        put_be(d, sequence, 4);
        put_be(d, tick, 8);
        put_be(d, total, 4);
        put_be(d, crc, 4);
        put_be(d, static_cast<std::uint64_t>(std::llround(us)), 4);
        d.append(json.substr(i * size, size));
        out.push_back(std::move(d));
    }
    return out;
}

Reassembler::Reassembler(DropFn drop, ReassemblerConfig cfg) : drop_(std::move(drop)), cfg_(cfg) {
    cfg_.max_pending = std::max<std::size_t>(1, cfg_.max_pending);
    cfg_.max_sources = std::max<std::size_t>(1, cfg_.max_sources);
    if (!(cfg_.default_timeout_s > 0)) cfg_.default_timeout_s = 0.1;
}

std::size_t Reassembler::pending() const {
    std::size_t n = 0;
    for (const auto& kv : sources_) n += kv.second.pending.size();
    return n;
}

void Reassembler::abandon(const Pending& p, const std::string& why) {
    if (p.first_of_source && !p.have[0]) {
        ++joined_;  // started listening after its first part was sent
        return;
    }
    drop_(icd::DropReason::Incomplete, describe(p.header) + ": " + std::to_string(p.received) + " of " +
                                           std::to_string(p.header.count) + " parts; " + why);
}

void Reassembler::retire(Source& src, const Pending& p, const std::string& why) {
    if (!src.any_done || newer(p.header.sequence, src.last_done)) {
        src.last_done = p.header.sequence;
        src.any_done = true;
    }
    abandon(p, why);
}

bool Reassembler::feed(std::string_view datagram, const std::string& source, double now_s, std::string* whole) {
    using icd::DropReason;
    ++parts_;
    PartHeader h;
    std::string_view chunk;
    const icd::Verdict v = parse_part(datagram, &h, &chunk, cfg_.max_manifest_bytes);
    if (!v.ok()) {
        drop_(v.reason, v.error);
        return false;
    }
    auto found = sources_.find(source);
    if (found == sources_.end()) {
        if (sources_.size() >= cfg_.max_sources) {  // forget the least recently heard sender
            auto oldest = sources_.begin();
            for (auto it = sources_.begin(); it != sources_.end(); ++it) {
                if (it->second.last_heard < oldest->second.last_heard) oldest = it;
            }
            for (const auto& kv : oldest->second.pending) abandon(kv.second, "its sender was forgotten (too many senders)");
            sources_.erase(oldest);
        }
        found = sources_.emplace(source, Source{}).first;
    }
    Source& src = found->second;
    src.last_heard = ++clock_;
    const std::string part = "part " + std::to_string(h.index + 1) + "/" + std::to_string(h.count) + " of " + describe(h);
    if (src.any_done && !newer(h.sequence, src.last_done)) {
        const bool delivered = std::find(src.delivered.begin(), src.delivered.end(), h.sequence) != src.delivered.end();
        if (delivered) {
            drop_(DropReason::Duplicate, part + " came again after the manifest was delivered");
        } else {
            drop_(DropReason::Stale, part + " is older than manifest seq " + std::to_string(src.last_done) + ", already delivered or dropped");
        }
        return false;
    }
    auto it = src.pending.find(h.sequence);
    if (it == src.pending.end()) {
        Pending p;
        p.header = h;
        p.chunks.resize(h.count);
        p.have.assign(h.count, false);
        p.period_s = h.period_us ? h.period_us / 1e6 : cfg_.default_timeout_s;
        p.first_of_source = !src.any_done && src.pending.empty();
        p.order = ++clock_;
        it = src.pending.emplace(h.sequence, std::move(p)).first;
        while (src.pending.size() > cfg_.max_pending) {
            auto oldest = src.pending.begin();
            for (auto jt = src.pending.begin(); jt != src.pending.end(); ++jt) {
                if (jt->second.order < oldest->second.order) oldest = jt;
            }
            const Pending gone = std::move(oldest->second);
            const bool was_current = oldest == it;
            src.pending.erase(oldest);
            retire(src, gone, "over max_pending=" + std::to_string(cfg_.max_pending) + " in progress");
            if (was_current) return false;
        }
    } else {
        const PartHeader& f = it->second.header;
        if (f.count != h.count || f.total != h.total || f.crc32 != h.crc32 || f.tick != h.tick) {
            drop_(DropReason::BadPart, part + " contradicts its first part (count " + std::to_string(f.count) + ", total " +
                                           std::to_string(f.total) + ", tick " + std::to_string(f.tick) + ")");
            return false;
        }
    }
    Pending& p = it->second;
    if (p.have[h.index]) {
        drop_(DropReason::Duplicate, part + " twice");
        return false;
    }
    p.chunks[h.index] = std::string(chunk);
    p.have[h.index] = true;
    p.deadline_s = now_s + p.period_s;  // one period from the latest part (a preempted sender is no loss)
    if (++p.received < h.count) return false;
    Pending done = std::move(p);
    src.pending.erase(it);
    for (auto jt = src.pending.begin(); jt != src.pending.end();) {
        if (newer(h.sequence, jt->first)) {
            const Pending gone = std::move(jt->second);
            jt = src.pending.erase(jt);
            retire(src, gone, "overtaken by manifest seq " + std::to_string(h.sequence));
        } else {
            ++jt;
        }
    }
    if (!src.any_done || newer(h.sequence, src.last_done)) {
        src.last_done = h.sequence;
        src.any_done = true;
    }
    src.delivered.push_back(h.sequence);
    if (src.delivered.size() > 8) src.delivered.pop_front();
    std::string out;
    out.reserve(h.total);
    for (const std::string& c : done.chunks) out += c;
    const std::uint32_t crc = crc32(out);
    if (crc != h.crc32) {
        drop_(DropReason::Digest, describe(h) + ": CRC-32 of the " + std::to_string(h.count) + " parts does not match its header");
        return false;
    }
    ++completed_;
    if (whole) *whole = std::move(out);
    return true;
}

std::size_t Reassembler::expire(double now_s) {
    std::size_t n = 0;
    for (auto& kv : sources_) {
        Source& src = kv.second;
        for (auto it = src.pending.begin(); it != src.pending.end();) {
            if (it->second.deadline_s < now_s) {
                const Pending gone = std::move(it->second);
                it = src.pending.erase(it);
                retire(src, gone, "a part is missing one period later");
                ++n;
            } else {
                ++it;
            }
        }
    }
    return n;
}

}  // namespace fragment
}  // namespace mjt
