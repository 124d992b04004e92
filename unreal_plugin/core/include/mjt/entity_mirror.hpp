// The state a renderer mirrors from the manifest stream: one interpolation buffer per entity,
// spawn/remove bookkeeping, the latest environment, and a playback clock. The Unreal actor
// subsystem and mjtestbed_mirror both drive this class, so they share one code path.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "mjt/icd.hpp"
#include "mjt/interpolation.hpp"

namespace mjt {

struct MirrorConfig {
    BufferConfig buffer;
    ClockConfig clock;
};

/// Leave-one-out interpolation error: each time a sample k+1 arrives in order, sample k is
/// predicted from k-1 and k+1 and compared with what was sent. This is the error a renderer
/// makes between two received samples.
struct ErrorStats {
    std::size_t count = 0;
    double sum_position_m = 0.0;
    double max_position_m = 0.0;
    double sum_rotation_deg = 0.0;
    double max_rotation_deg = 0.0;
    void add(double position_m, double rotation_deg);
    void merge(const ErrorStats& other);
    double mean_position_m() const { return count ? sum_position_m / double(count) : 0.0; }
    double mean_rotation_deg() const { return count ? sum_rotation_deg / double(count) : 0.0; }
};

struct EntityTrack {
    icd::EntityState latest;       ///< The newest state received (by tick).
    std::int64_t latest_tick = -1;
    InterpolationBuffer buffer;
    ErrorStats leave_one_out;
    std::size_t samples_received = 0;
    std::uint64_t present_in = 0;  ///< The last apply() whose manifest listed this entity.
    explicit EntityTrack(const BufferConfig& cfg) : buffer(cfg) {}
};

struct ApplyResult {
    bool applied = false;    ///< False for a duplicate manifest (same tick as the newest).
    bool stale = false;      ///< Older than the newest: samples filled in, presence not changed.
    bool reset = false;      ///< New scenario or restarted session: everything was removed first.
    std::vector<std::string> spawned;
    std::vector<std::string> removed;
};

struct MirrorCounters {
    std::size_t manifests_applied = 0;
    std::size_t duplicate_manifests = 0;
    std::size_t stale_manifests = 0;
    std::size_t resets = 0;
    std::size_t samples_out_of_order = 0;
    std::size_t samples_dropped = 0;  ///< Duplicate / too old / conflicting samples.
    std::size_t spawned = 0;
    std::size_t removed = 0;
};

class EntityMirror {
public:
    explicit EntityMirror(MirrorConfig config = MirrorConfig{});

    /// Applies one validated manifest received at local time `local_time_s` (monotonic, s).
    ApplyResult apply(const icd::ScenarioManifest& manifest, double local_time_s);

    /// Sim time to draw at local time `local_time_s` (delay_s behind the stream).
    double render_time(double local_time_s) { return clock_.render_time(local_time_s); }
    bool has_stream() const { return clock_.started(); }

    /// Interpolated pose of one entity at sim time `sim_time_s` (Empty when unknown).
    PoseQuery pose(const std::string& id, double sim_time_s) const;

    const std::map<std::string, EntityTrack>& tracks() const { return tracks_; }
    /// Environment of the newest manifest; nullptr before the first.
    const icd::EnvironmentState* environment() const { return has_env_ ? &environment_ : nullptr; }
    const std::string& scenario_id() const { return scenario_id_; }
    std::int64_t newest_tick() const { return newest_tick_; }
    double newest_sim_time_s() const { return newest_time_s_; }
    const MirrorCounters& counters() const { return counters_; }
    ErrorStats leave_one_out_total() const;
    const MirrorConfig& config() const { return config_; }
    void clear();

private:
    MirrorConfig config_;
    PlaybackClock clock_;
    std::map<std::string, EntityTrack> tracks_;
    icd::EnvironmentState environment_;
    bool has_env_ = false;
    std::string scenario_id_;
    std::int64_t newest_tick_ = -1;
    double newest_time_s_ = 0.0;
    MirrorCounters counters_;
    std::uint64_t applies_ = 0;  // apply() calls so far (stamps EntityTrack::present_in)
};

}  // namespace mjt
