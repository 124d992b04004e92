#include "mjt/entity_mirror.hpp"

#include <algorithm>

namespace mjt {

namespace {
constexpr double kMirrorDegPerRad = 57.29577951308232;
}

void ErrorStats::add(double position_m, double rotation_deg) {
    ++count;
    sum_position_m += position_m;
    sum_rotation_deg += rotation_deg;
    max_position_m = std::max(max_position_m, position_m);
    max_rotation_deg = std::max(max_rotation_deg, rotation_deg);
}

void ErrorStats::merge(const ErrorStats& o) {
    count += o.count;
    sum_position_m += o.sum_position_m;
    sum_rotation_deg += o.sum_rotation_deg;
    max_position_m = std::max(max_position_m, o.max_position_m);
    max_rotation_deg = std::max(max_rotation_deg, o.max_rotation_deg);
}

EntityMirror::EntityMirror(MirrorConfig config) : config_(config), clock_(config.clock) {}

void EntityMirror::clear() {
    tracks_.clear();
    has_env_ = false;
    scenario_id_.clear();
    newest_tick_ = -1;
    newest_time_s_ = 0.0;
    clock_.reset();
}

ApplyResult EntityMirror::apply(const icd::ScenarioManifest& m, double local_time_s) {
    ApplyResult result;
    const std::int64_t tick = m.header.tick;
    const double t = m.header.sim_time_s;
    const bool restarted = newest_tick_ >= 0 && tick < newest_tick_ &&
                           t < newest_time_s_ - config_.buffer.reset_backstep_s;
    if (newest_tick_ >= 0 && (m.header.scenario_id != scenario_id_ || restarted)) {
        for (const auto& kv : tracks_) result.removed.push_back(kv.first);
        counters_.removed += tracks_.size();
        clear();
        result.reset = true;
        ++counters_.resets;
    }
    if (tick == newest_tick_) {
        ++counters_.duplicate_manifests;
        return result;
    }
    result.applied = true;
    result.stale = tick < newest_tick_;
    if (result.stale) {
        ++counters_.stale_manifests;
    } else {
        ++counters_.manifests_applied;
        scenario_id_ = m.header.scenario_id;
        newest_tick_ = tick;
        newest_time_s_ = t;
        environment_ = m.environment;
        has_env_ = true;
        clock_.observe(t, local_time_s);
    }

    const std::uint64_t serial = ++applies_;
    for (const icd::EntityState& e : m.entities) {
        auto it = tracks_.find(e.id);
        if (it == tracks_.end()) {
            if (result.stale) continue;  // never resurrect from an old manifest
            it = tracks_.emplace(e.id, EntityTrack(config_.buffer)).first;
            result.spawned.push_back(e.id);
            ++counters_.spawned;
        }
        EntityTrack& track = it->second;
        track.present_in = serial;
        PoseSample s;
        s.tick = tick;
        s.time_s = t;
        s.position_m = e.position_m;
        s.rotation = e.quat_wxyz;
        const InsertResult ins = track.buffer.push(s);
        ++track.samples_received;
        if (tick > track.latest_tick) {
            track.latest = e;
            track.latest_tick = tick;
        }
        switch (ins) {
            case InsertResult::Appended: {
                const auto& buf = track.buffer.samples();
                if (buf.size() >= 3) {
                    const PoseSample& a = buf[buf.size() - 3];
                    const PoseSample& mid = buf[buf.size() - 2];
                    const PoseSample& b = buf[buf.size() - 1];
                    const PoseQuery q = interpolate_pair(a, b, mid.time_s);
                    track.leave_one_out.add(distance(q.position_m, mid.position_m),
                                            angle_between(q.rotation, mid.rotation) * kMirrorDegPerRad);
                }
                break;
            }
            case InsertResult::InsertedOutOfOrder: ++counters_.samples_out_of_order; break;
            case InsertResult::Reset: break;
            case InsertResult::Duplicate:
            case InsertResult::TooOld:
            case InsertResult::Conflict: ++counters_.samples_dropped; break;
        }
    }
    if (!result.stale) {
        for (auto it = tracks_.begin(); it != tracks_.end();) {
            if (it->second.present_in != serial) {
                result.removed.push_back(it->first);
                ++counters_.removed;
                it = tracks_.erase(it);
            } else {
                ++it;
            }
        }
    }
    return result;
}

PoseQuery EntityMirror::pose(const std::string& id, double sim_time_s) const {
    const auto it = tracks_.find(id);
    if (it == tracks_.end()) return PoseQuery{};
    return it->second.buffer.sample(sim_time_s);
}

ErrorStats EntityMirror::leave_one_out_total() const {
    ErrorStats total;
    for (const auto& kv : tracks_) total.merge(kv.second.leave_one_out);
    return total;
}

}  // namespace mjt
