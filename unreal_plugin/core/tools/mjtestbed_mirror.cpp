// mjtestbed_mirror: an Unreal-free stand-in for the plugin in a SIL session.
//
// Receives the ScenarioManifest stream (UDP, default 127.0.0.1:3000), reassembles manifests sent
// as numbered parts (ICD 1.1, mjt/fragment.hpp), validates each manifest with the ICD rules, feeds the same EntityMirror / InterpolationBuffer code the Unreal actor
// subsystem uses, renders interpolated poses at a fixed frame rate a delay behind the stream,
// and can answer each manifest with a TelemetryPacket (source CHAOS) so that the kernel's
// telemetry return channel (UDP 3001) is exercised without Unreal.
//
//   mjtestbed_mirror [--port P] [--bind ADDR] [--duration S] [--count N] [--idle-timeout S]
//                    [--telemetry-to HOST:PORT] [--delay-ms MS] [--render-hz HZ] [--json]
//   mjtestbed_mirror validate [--type manifest|telemetry|command|event] (FILE... | --lines)
//
// On start it prints one line to stderr: {"listening": {"host": ..., "port": N}} (use --port 0
// for an ephemeral port). The summary goes to stdout when it stops (count, duration, idle
// timeout, SIGINT or SIGTERM).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <algorithm>
#include <chrono>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "mjt/coords.hpp"
#include "mjt/entity_mirror.hpp"
#include "mjt/fragment.hpp"
#include "mjt/icd.hpp"
#include "mjt/json.hpp"
#include "mjt/telemetry.hpp"

namespace {

using mjt::json::Value;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

double now_s() {
    using clock = std::chrono::steady_clock;
    static const clock::time_point t0 = clock::now();
    return std::chrono::duration<double>(clock::now() - t0).count();
}

int usage(const char* msg) {
    if (msg) std::fprintf(stderr, "mjtestbed_mirror: %s\n", msg);
    std::fprintf(stderr,
                 "usage: mjtestbed_mirror [--port P] [--bind ADDR] [--duration S] [--count N]\n"
                 "                        [--idle-timeout S] [--telemetry-to HOST:PORT]\n"
                 "                        [--delay-ms MS] [--render-hz HZ] [--json]\n"
                 "       mjtestbed_mirror validate [--type manifest|telemetry|command|event]\n"
                 "                        (FILE... | --lines)\n"
                 "       mjtestbed_mirror bench MANIFEST_FILE\n");
    return 2;
}

bool parse_double(const char* s, double* out) {
    char* end = nullptr;
    errno = 0;
    const double d = std::strtod(s, &end);
    if (errno != 0 || end == s || *end != '\0') return false;
    *out = d;
    return true;
}

bool parse_host_port(const std::string& s, sockaddr_in* addr) {
    const std::size_t colon = s.rfind(':');
    if (colon == std::string::npos) return false;
    const std::string host = s.substr(0, colon);
    double port = 0;
    if (!parse_double(s.substr(colon + 1).c_str(), &port) || port < 1 || port > 65535) return false;
    std::memset(addr, 0, sizeof(*addr));
    addr->sin_family = AF_INET;
    addr->sin_port = htons(static_cast<std::uint16_t>(port));
    const std::string h = host == "localhost" ? "127.0.0.1" : host;
    return inet_pton(AF_INET, h.c_str(), &addr->sin_addr) == 1;
}

Value vec_json(std::initializer_list<double> xs) {
    Value a = Value::array();
    for (double x : xs) a.push_back(Value::number(x));
    return a;
}

// ------------------------------------------------------------------------------- validate mode

bool type_from_filename(const std::string& path, mjt::icd::MessageType* t) {
    std::string base = path.substr(path.find_last_of('/') == std::string::npos ? 0 : path.find_last_of('/') + 1);
    const std::pair<const char*, mjt::icd::MessageType> prefixes[] = {
        {"scenario_manifest", mjt::icd::MessageType::Manifest}, {"telemetry_packet", mjt::icd::MessageType::Telemetry},
        {"sut_command", mjt::icd::MessageType::Command},        {"event", mjt::icd::MessageType::Event},
    };
    for (const auto& p : prefixes) {
        if (base.rfind(p.first, 0) == 0) {
            *t = p.second;
            return true;
        }
    }
    return false;
}

void print_verdict(const std::string& label, mjt::icd::MessageType t, const mjt::icd::Verdict& v) {
    Value o = Value::object();
    o.set("input", Value::string(label));
    o.set("type", Value::string(mjt::icd::to_string(t)));
    o.set("ok", Value::boolean(v.ok()));
    o.set("reason", v.ok() ? Value::null() : Value::string(mjt::icd::to_string(v.reason)));
    // Error texts quote the input, which may not be UTF-8; keep the output valid JSON.
    o.set("error", v.ok() ? Value::null()
                          : Value::string(mjt::json::is_valid_utf8(v.error) ? v.error : std::string("(not UTF-8)")));
    std::cout << mjt::json::dump(o) << "\n";
}

int run_validate(int argc, char** argv) {
    bool have_type = false;
    bool lines = false;
    mjt::icd::MessageType type = mjt::icd::MessageType::Manifest;
    std::vector<std::string> files;
    for (int i = 2; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--type" && i + 1 < argc) {
            if (!mjt::icd::message_type_from_name(argv[++i], &type)) return usage("unknown --type");
            have_type = true;
        } else if (a == "--lines") {
            lines = true;
        } else if (!a.empty() && a[0] == '-') {
            return usage(("unknown option " + a).c_str());
        } else {
            files.push_back(a);
        }
    }
    bool all_ok = true;
    if (lines) {
        // One message per line on stdin (the line's bytes exactly, without the newline).
        std::string line;
        std::size_t n = 0;
        while (std::getline(std::cin, line)) {
            const mjt::icd::Verdict v = mjt::icd::check_message(type, line);
            all_ok = all_ok && v.ok();
            print_verdict("line " + std::to_string(++n), type, v);
        }
        return all_ok ? 0 : 1;
    }
    if (files.empty()) return usage("validate needs FILE... or --lines");
    for (const std::string& f : files) {
        std::ifstream in(f, std::ios::binary);
        if (!in) {
            std::fprintf(stderr, "mjtestbed_mirror: cannot read %s\n", f.c_str());
            return 2;
        }
        std::ostringstream ss;
        ss << in.rdbuf();
        mjt::icd::MessageType t = type;
        if (!have_type && !type_from_filename(f, &t)) {
            std::fprintf(stderr, "mjtestbed_mirror: cannot tell the message type of %s; pass --type\n", f.c_str());
            return 2;
        }
        const mjt::icd::Verdict v = mjt::icd::check_message(t, ss.str());
        all_ok = all_ok && v.ok();
        print_verdict(f, t, v);
    }
    return all_ok ? 0 : 1;
}

// ------------------------------------------------------------------------------- bench mode

// Median over `reps` of the mean time of `batch` calls, microseconds.
template <typename F>
double bench_us(F&& f, int reps, int batch) {
    std::vector<double> t;
    for (int r = 0; r < reps; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        for (int i = 0; i < batch; ++i) f();
        t.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() / batch);
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
}

int run_bench(int argc, char** argv) {
    if (argc < 3) return usage("bench needs a manifest FILE");
    std::ifstream in(argv[2], std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    // The wire form: compact JSON, as the publisher sends it.
    const mjt::json::ParseResult doc = mjt::json::parse(ss.str());
    if (!doc.ok) return usage("bench: FILE is not JSON");
    const std::string wire = mjt::json::dump(doc.value);
    mjt::icd::ScenarioManifest m;
    const mjt::icd::Verdict v = mjt::icd::parse_manifest(wire, &m);
    if (!v.ok()) {
        std::fprintf(stderr, "mjtestbed_mirror: bench: %s\n", v.error.c_str());
        return 1;
    }
    volatile std::size_t sink = 0;
    const double parse = bench_us([&] { sink = sink + mjt::json::parse(wire).value.members().size(); }, 15, 50);
    const double full = bench_us([&] {
        mjt::icd::ScenarioManifest x;
        sink = sink + (mjt::icd::parse_manifest(wire, &x).ok() ? x.entities.size() : 0);
    }, 15, 50);
    mjt::EntityMirror mirror;
    std::int64_t tick = 0;
    const double apply = bench_us([&] {
        m.header.tick = ++tick;
        m.header.sim_time_s = 0.01 * static_cast<double>(tick);
        mirror.apply(m, m.header.sim_time_s);
    }, 15, 50);
    const double render = bench_us([&] {
        const double t = mirror.render_time(0.01 * static_cast<double>(tick));
        for (const auto& kv : mirror.tracks()) sink = sink + static_cast<std::size_t>(kv.second.buffer.sample(t).mode);
    }, 15, 50);
    Value o = Value::object();
    o.set("bytes", Value::integer(static_cast<std::int64_t>(wire.size())));
    o.set("entities", Value::integer(static_cast<std::int64_t>(m.entities.size())));
    o.set("json_parse_us", Value::number(parse));
    o.set("parse_validate_us", Value::number(full));
    o.set("mirror_apply_us", Value::number(apply));
    o.set("render_all_entities_us", Value::number(render));
    std::cout << mjt::json::dump(o) << std::endl;
    return 0;
}

// ------------------------------------------------------------------------------- mirror mode

struct Options {
    std::string bind = "127.0.0.1";
    int port = 3000;
    double duration_s = 0.0;  // 0: no limit
    long count = 0;           // 0: no limit
    double idle_timeout_s = 0.0;
    std::string telemetry_to;
    double delay_ms = 100.0;
    double render_hz = 60.0;
    bool json = false;
};

struct RawSample {
    std::int64_t tick = -1;
    mjt::icd::EntityState state;
};

int run_mirror(const Options& opt) {
    const int sock = ::socket(AF_INET, SOCK_DGRAM, 0);
    if (sock < 0) {
        std::perror("socket");
        return 1;
    }
    int rcvbuf = 4 * 1024 * 1024;
    ::setsockopt(sock, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<std::uint16_t>(opt.port));
    if (inet_pton(AF_INET, opt.bind.c_str(), &addr.sin_addr) != 1) return usage("--bind must be an IPv4 address");
    if (::bind(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
        std::fprintf(stderr, "mjtestbed_mirror: cannot bind %s:%d: %s\n", opt.bind.c_str(), opt.port, std::strerror(errno));
        return 1;
    }
    socklen_t alen = sizeof(addr);
    ::getsockname(sock, reinterpret_cast<sockaddr*>(&addr), &alen);
    const int bound_port = ntohs(addr.sin_port);

    int tsock = -1;
    sockaddr_in taddr{};
    if (!opt.telemetry_to.empty()) {
        if (!parse_host_port(opt.telemetry_to, &taddr)) return usage("--telemetry-to must be HOST:PORT (IPv4)");
        tsock = ::socket(AF_INET, SOCK_DGRAM, 0);
        if (tsock < 0) {
            std::perror("socket");
            return 1;
        }
    }

    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    std::fprintf(stderr, "{\"listening\": {\"host\": \"%s\", \"port\": %d}}\n", opt.bind.c_str(), bound_port);
    std::fflush(stderr);

    mjt::MirrorConfig cfg;
    cfg.clock.delay_s = opt.delay_ms / 1000.0;
    mjt::EntityMirror mirror(cfg);

    std::map<std::string, std::size_t> invalid_by_reason;
    std::string first_invalid_error;
    std::size_t datagrams = 0, valid = 0, invalid = 0, parts = 0;
    auto count_drop = [&](mjt::icd::DropReason reason, const std::string& error) {
        ++invalid;
        if (invalid_by_reason[mjt::icd::to_string(reason)]++ == 0) {
            std::fprintf(stderr, "mjtestbed_mirror: dropped (%s): %.300s\n", mjt::icd::to_string(reason), error.c_str());
            if (first_invalid_error.empty()) first_invalid_error = error;
        }
    };
    mjt::fragment::Reassembler reassembler(count_drop);
    std::string whole;
    std::size_t telemetry_sent = 0, telemetry_errors = 0;
    std::int64_t first_tick = -1, last_tick = -1;
    std::set<std::int64_t> ticks;
    std::unordered_map<std::string, RawSample> raw;  // newest raw sample per entity, by tick
    std::unordered_set<std::string> seen_ids;
    double first_arrival = -1.0, last_arrival = -1.0;
    std::size_t render_frames = 0;
    std::map<mjt::SampleMode, std::size_t> mode_frames;  // entity-frames rendered per mode
    std::vector<char> buf(65536 + 1);

    const double start = now_s();
    const double frame_dt = opt.render_hz > 0 ? 1.0 / opt.render_hz : 0.0;
    double next_frame = start;

    while (!g_stop) {
        const double t = now_s();
        if (opt.duration_s > 0 && t - start >= opt.duration_s) break;
        if (opt.count > 0 && static_cast<long>(valid) >= opt.count) break;
        if (opt.idle_timeout_s > 0 && last_arrival >= 0 && t - last_arrival >= opt.idle_timeout_s) break;

        double wait = 0.05;
        if (frame_dt > 0) wait = std::max(0.0, std::min(wait, next_frame - t));
        pollfd pfd{sock, POLLIN, 0};
        const int pr = ::poll(&pfd, 1, static_cast<int>(wait * 1000.0));
        if (pr < 0 && errno != EINTR) {
            std::perror("poll");
            break;
        }
        // Drain everything queued (non-blocking).
        while (true) {
            sockaddr_in from{};
            socklen_t from_len = sizeof(from);
            const ssize_t n =
                ::recvfrom(sock, buf.data(), buf.size(), MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&from), &from_len);
            if (n < 0) break;
            ++datagrams;
            const double arrival = now_s();
            mjt::icd::ScenarioManifest m;
            std::string_view bytes(buf.data(), static_cast<std::size_t>(n));
            mjt::icd::Verdict v;
            if (mjt::fragment::is_part(bytes)) {
                ++parts;
                const std::string source = std::to_string(from.sin_addr.s_addr) + ":" + std::to_string(from.sin_port);
                if (!reassembler.feed(bytes, source, arrival, &whole)) continue;
                v = mjt::icd::parse_manifest(whole, &m, mjt::icd::kMaxManifestBytes);
            } else {
                v = mjt::icd::parse_manifest(bytes, &m);
            }
            if (!v.ok()) {
                count_drop(v.reason, v.error);
                continue;
            }
            ++valid;
            if (first_arrival < 0) first_arrival = arrival;
            last_arrival = arrival;
            if (first_tick < 0) first_tick = m.header.tick;
            last_tick = std::max(last_tick, m.header.tick);
            ticks.insert(m.header.tick);
            const mjt::ApplyResult r = mirror.apply(m, arrival);
            if (r.reset) raw.clear();
            for (const auto& e : m.entities) {
                seen_ids.insert(e.id);
                RawSample& s = raw[e.id];
                if (m.header.tick > s.tick) {
                    s.tick = m.header.tick;
                    s.state = e;
                }
            }
            for (const auto& id : r.removed) raw.erase(id);
            if (tsock >= 0 && r.applied && !r.stale) {
                mjt::icd::TelemetryPacket p;
                p.header.scenario_id = m.header.scenario_id;
                p.header.tick = m.header.tick;
                p.header.sim_time_s = m.header.sim_time_s;
                p.source = mjt::icd::TelemetrySource::Chaos;
                for (const auto& e : m.entities) {
                    if (e.kind != mjt::icd::EntityKind::TrackedVehicle && e.kind != mjt::icd::EntityKind::WheeledVehicle) continue;
                    mjt::icd::EntityTelemetry et = mjt::telemetry_from_pose(e.id, e.position_m, e.quat_wxyz, e.velocity_mps,
                                                                            e.slope_deg ? *e.slope_deg : -1.0);
                    et.wheel_contacts = 0;
                    et.immobilised = e.status == mjt::icd::OperationalStatus::Disabled;
                    p.entities.push_back(std::move(et));
                }
                std::string wire;
                const mjt::icd::Verdict tv = mjt::encode_telemetry_checked(p, &wire);
                if (tv.ok() && ::sendto(tsock, wire.data(), wire.size(), 0, reinterpret_cast<sockaddr*>(&taddr), sizeof(taddr)) ==
                                   static_cast<ssize_t>(wire.size())) {
                    ++telemetry_sent;
                } else {
                    if (telemetry_errors++ == 0) {
                        std::fprintf(stderr, "mjtestbed_mirror: telemetry not sent: %s\n",
                                     tv.ok() ? std::strerror(errno) : tv.error.c_str());
                    }
                }
            }
        }
        reassembler.expire(now_s());  // after draining: parts already queued get their chance first
        // Render frames a delay behind the stream, as the actor subsystem does each tick.
        const double tf = now_s();
        if (frame_dt > 0 && tf >= next_frame) {
            next_frame += frame_dt;
            if (next_frame < tf) next_frame = tf + frame_dt;  // fell behind: skip, no burst
            if (mirror.has_stream()) {
                const double rt = mirror.render_time(tf);
                ++render_frames;
                for (const auto& kv : mirror.tracks()) ++mode_frames[kv.second.buffer.sample(rt).mode];
            }
        }
    }
    const double elapsed = now_s() - start;
    std::map<std::string, std::size_t> modes;  // by name, for the report
    for (const auto& kv : mode_frames) modes[mjt::to_string(kv.first)] = kv.second;

    // Exactness check of the shared buffer code: sampled at each retained sample's own time,
    // the interpolation must give back the sample.
    double reproduction_max_m = 0.0;
    for (const auto& kv : mirror.tracks()) {
        for (const auto& s : kv.second.buffer.samples()) {
            const mjt::PoseQuery q = kv.second.buffer.sample(s.time_s);
            reproduction_max_m = std::max(reproduction_max_m, mjt::distance(q.position_m, s.position_m));
        }
    }
    const mjt::ErrorStats loo = mirror.leave_one_out_total();
    const mjt::MirrorCounters& c = mirror.counters();

    Value out = Value::object();
    out.set("host", Value::string(opt.bind));
    out.set("port", Value::integer(bound_port));
    out.set("elapsed_s", Value::number(elapsed));
    out.set("datagrams", Value::integer(static_cast<std::int64_t>(datagrams)));
    out.set("parts", Value::integer(static_cast<std::int64_t>(parts)));
    out.set("pending_manifests", Value::integer(static_cast<std::int64_t>(reassembler.pending())));
    out.set("joined_mid_manifest", Value::integer(static_cast<std::int64_t>(reassembler.joined_mid_manifest())));
    out.set("manifests_received", Value::integer(static_cast<std::int64_t>(valid)));
    out.set("invalid_packets", Value::integer(static_cast<std::int64_t>(invalid)));
    Value& reasons = out.set("invalid_by_reason", Value::object());
    for (const auto& kv : invalid_by_reason) reasons.set(kv.first, Value::integer(static_cast<std::int64_t>(kv.second)));
    out.set("first_invalid_error", first_invalid_error.empty() ? Value::null() : Value::string(first_invalid_error));
    out.set("scenario_id", Value::string(mirror.scenario_id()));
    out.set("first_tick", Value::integer(first_tick));
    out.set("last_tick", Value::integer(last_tick));
    out.set("unique_ticks", Value::integer(static_cast<std::int64_t>(ticks.size())));
    out.set("ticks_missing", Value::integer(last_tick >= 0 ? (last_tick - first_tick + 1) - static_cast<std::int64_t>(ticks.size()) : 0));
    out.set("rate_hz", Value::number(valid > 1 && last_arrival > first_arrival ? double(valid - 1) / (last_arrival - first_arrival) : 0.0));
    out.set("manifests_applied", Value::integer(static_cast<std::int64_t>(c.manifests_applied)));
    out.set("duplicate_manifests", Value::integer(static_cast<std::int64_t>(c.duplicate_manifests)));
    out.set("stale_manifests", Value::integer(static_cast<std::int64_t>(c.stale_manifests)));
    out.set("resets", Value::integer(static_cast<std::int64_t>(c.resets)));
    out.set("entities", Value::integer(static_cast<std::int64_t>(mirror.tracks().size())));
    out.set("entities_seen", Value::integer(static_cast<std::int64_t>(seen_ids.size())));
    out.set("entities_spawned", Value::integer(static_cast<std::int64_t>(c.spawned)));
    out.set("entities_removed", Value::integer(static_cast<std::int64_t>(c.removed)));
    Value& interp = out.set("interpolation", Value::object());
    interp.set("delay_ms", Value::number(opt.delay_ms));
    interp.set("leave_one_out_samples", Value::integer(static_cast<std::int64_t>(loo.count)));
    interp.set("leave_one_out_mean_m", Value::number(loo.mean_position_m()));
    interp.set("leave_one_out_max_m", Value::number(loo.max_position_m));
    interp.set("leave_one_out_mean_deg", Value::number(loo.mean_rotation_deg()));
    interp.set("leave_one_out_max_deg", Value::number(loo.max_rotation_deg));
    interp.set("sample_reproduction_max_m", Value::number(reproduction_max_m));
    interp.set("samples_out_of_order", Value::integer(static_cast<std::int64_t>(c.samples_out_of_order)));
    interp.set("samples_dropped", Value::integer(static_cast<std::int64_t>(c.samples_dropped)));
    interp.set("render_frames", Value::integer(static_cast<std::int64_t>(render_frames)));
    Value& mv = interp.set("render_modes", Value::object());
    for (const auto& kv : modes) mv.set(kv.first, Value::integer(static_cast<std::int64_t>(kv.second)));
    Value& tel = out.set("telemetry", Value::object());
    tel.set("target", opt.telemetry_to.empty() ? Value::null() : Value::string(opt.telemetry_to));
    tel.set("sent", Value::integer(static_cast<std::int64_t>(telemetry_sent)));
    tel.set("errors", Value::integer(static_cast<std::int64_t>(telemetry_errors)));
    if (const mjt::icd::EnvironmentState* env = mirror.environment()) {
        Value& e = out.set("environment", Value::object());
        const mjt::UeRotator sun = mjt::sun_light_rotator(env->sun_azimuth_deg, env->sun_elevation_deg);
        e.set("fog_density", Value::number(env->fog_density));
        e.set("sun_azimuth_deg", Value::number(env->sun_azimuth_deg));
        e.set("sun_elevation_deg", Value::number(env->sun_elevation_deg));
        e.set("sun_light_rotator_pyr_deg", vec_json({sun.pitch_deg, sun.yaw_deg, sun.roll_deg}));
        e.set("threat_level", Value::string(mjt::icd::to_string(env->threat_level)));
    }
    Value& poses = out.set("poses", Value::object());
    for (const auto& kv : mirror.tracks()) {
        const auto it = raw.find(kv.first);
        if (it == raw.end()) continue;
        const RawSample& s = it->second;
        const mjt::PoseQuery q = kv.second.buffer.sample(kv.second.buffer.newest().time_s);
        const mjt::Vec3 ue = mjt::enu_to_ue_position(q.position_m);
        const mjt::Quat qu = mjt::enu_to_ue_rotation(q.rotation);
        Value& p = poses.set(kv.first, Value::object());
        p.set("tick", Value::integer(s.tick));
        p.set("samples", Value::integer(static_cast<std::int64_t>(kv.second.samples_received)));
        p.set("position_m", vec_json({q.position_m.x, q.position_m.y, q.position_m.z}));
        p.set("quat_wxyz", vec_json({q.rotation.w, q.rotation.x, q.rotation.y, q.rotation.z}));
        p.set("raw_position_m", vec_json({s.state.position_m.x, s.state.position_m.y, s.state.position_m.z}));
        p.set("raw_quat_wxyz", vec_json({s.state.quat_wxyz.w, s.state.quat_wxyz.x, s.state.quat_wxyz.y, s.state.quat_wxyz.z}));
        p.set("position_ue_cm", vec_json({ue.x, ue.y, ue.z}));
        p.set("quat_ue_xyzw", vec_json({qu.x, qu.y, qu.z, qu.w}));
        p.set("fuel_pct", Value::number(s.state.fuel_pct));
        p.set("status", Value::string(mjt::icd::to_string(s.state.status)));
    }

    if (opt.json) {
        std::cout << mjt::json::dump(out) << std::endl;
    } else {
        std::printf("mjtestbed_mirror on %s:%d for %.2f s\n", opt.bind.c_str(), bound_port, elapsed);
        std::printf("  manifests received  %zu (%.1f Hz), ticks %lld..%lld, %lld missing\n", valid,
                    out.find("rate_hz")->as_double(), static_cast<long long>(first_tick), static_cast<long long>(last_tick),
                    static_cast<long long>(out.find("ticks_missing")->as_int()));
        std::printf("  invalid packets     %zu", invalid);
        for (const auto& kv : invalid_by_reason) std::printf(" %s=%zu", kv.first.c_str(), kv.second);
        std::printf("\n  entities            %zu now, %zu seen\n", mirror.tracks().size(), seen_ids.size());
        std::printf("  interpolation       leave-one-out mean %.4f m / max %.4f m, mean %.3f deg / max %.3f deg (%zu samples)\n",
                    loo.mean_position_m(), loo.max_position_m, loo.mean_rotation_deg(), loo.max_rotation_deg, loo.count);
        std::printf("  render              %zu frames at %.0f Hz, %.0f ms behind;", render_frames, opt.render_hz, opt.delay_ms);
        for (const auto& kv : modes) std::printf(" %s=%zu", kv.first.c_str(), kv.second);
        std::printf("\n  telemetry           %zu sent, %zu errors%s%s\n", telemetry_sent, telemetry_errors,
                    opt.telemetry_to.empty() ? "" : " -> ", opt.telemetry_to.c_str());
    }
    ::close(sock);
    if (tsock >= 0) ::close(tsock);
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
#if defined(__GLIBC__)
    // A 1000-entity manifest's DOM is a few hundred kB, built and freed on every arrival: keep
    // glibc from returning that memory to the kernel each time (brk/munmap and page faults were
    // a fifth of the mirror's CPU at 60 Hz).
    mallopt(M_MMAP_THRESHOLD, 64 << 20);
    mallopt(M_TRIM_THRESHOLD, 256 << 20);
#endif
    if (argc > 1 && std::string(argv[1]) == "validate") return run_validate(argc, argv);
    if (argc > 1 && std::string(argv[1]) == "bench") return run_bench(argc, argv);
    Options opt;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        auto value = [&](double* out) {
            if (i + 1 >= argc || !parse_double(argv[i + 1], out)) return false;
            ++i;
            return true;
        };
        double d = 0;
        if (a == "--port") {
            if (!value(&d) || d < 0 || d > 65535) return usage("--port needs 0..65535");
            opt.port = static_cast<int>(d);
        } else if (a == "--bind") {
            if (i + 1 >= argc) return usage("--bind needs an address");
            opt.bind = argv[++i];
        } else if (a == "--duration") {
            if (!value(&opt.duration_s) || opt.duration_s < 0) return usage("--duration needs seconds >= 0");
        } else if (a == "--count") {
            if (!value(&d) || d < 0) return usage("--count needs N >= 0");
            opt.count = static_cast<long>(d);
        } else if (a == "--idle-timeout") {
            if (!value(&opt.idle_timeout_s) || opt.idle_timeout_s < 0) return usage("--idle-timeout needs seconds >= 0");
        } else if (a == "--telemetry-to") {
            if (i + 1 >= argc) return usage("--telemetry-to needs HOST:PORT");
            opt.telemetry_to = argv[++i];
        } else if (a == "--delay-ms") {
            if (!value(&opt.delay_ms) || opt.delay_ms < 0) return usage("--delay-ms needs ms >= 0");
        } else if (a == "--render-hz") {
            if (!value(&opt.render_hz) || opt.render_hz < 0) return usage("--render-hz needs Hz >= 0");
        } else if (a == "--json") {
            opt.json = true;
        } else if (a == "-h" || a == "--help") {
            usage(nullptr);
            return 0;
        } else {
            return usage(("unknown option " + a).c_str());
        }
    }
    return run_mirror(opt);
}
