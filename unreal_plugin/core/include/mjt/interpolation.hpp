// Time-stamped pose snapshots per entity and the render-time interpolation over them.
//
// The kernel sends one manifest a tick over UDP: samples can arrive late, twice, out of order,
// or not at all. `InterpolationBuffer` keeps the last `capacity` samples sorted by tick and
// answers "where is this entity at sim time t": linear in position, slerp (shortest arc) in
// rotation between the two samples that bracket t, a limited linear extrapolation past the
// newest sample, and a hold before the oldest. `PlaybackClock` maps the local clock onto sim
// time so that a renderer draws a configurable delay (about 100 ms) behind the newest sample,
// which keeps it between two real samples almost always.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>

#include "mjt/pose_math.hpp"

namespace mjt {

/// One entity pose at one kernel tick, in the ICD's frame (ENU metres, quaternion wxyz).
struct PoseSample {
    std::int64_t tick = 0;
    double time_s = 0.0;  ///< sim_time_s of the manifest.
    Vec3 position_m;
    Quat rotation;
};

struct BufferConfig {
    /// Samples kept per entity (oldest evicted first). 64 is ~1 s at 60 Hz, 6 s at 10 Hz.
    std::size_t capacity = 64;
    /// Furthest past the newest sample that motion is extrapolated, seconds; beyond it the pose
    /// is held where the extrapolation stopped.
    double max_extrapolation_s = 0.25;
    /// A sample older (in tick and in time) than the newest by more than this is taken as a
    /// restarted session: the buffer is cleared and starts again from it. Seconds.
    double reset_backstep_s = 5.0;
};

enum class InsertResult {
    Appended,            ///< Newer than everything held.
    InsertedOutOfOrder,  ///< Late, but inside the held window: put in its place.
    Duplicate,           ///< A sample with this tick is already held; dropped.
    TooOld,              ///< Older than the oldest held sample of a full buffer; dropped.
    Conflict,            ///< Tick order and time order disagree with held samples; dropped.
    Reset,               ///< Session restart detected; buffer cleared, sample kept.
};

const char* to_string(InsertResult r);

enum class SampleMode {
    Empty,         ///< No samples: the pose is meaningless.
    Interpolated,  ///< Between two samples (or exactly on one).
    Extrapolated,  ///< Past the newest sample, within max_extrapolation_s.
    HeldLast,      ///< Past the extrapolation limit: frozen at the limit.
    HeldFirst,     ///< Before the oldest sample: the oldest pose.
};

const char* to_string(SampleMode m);

struct PoseQuery {
    SampleMode mode = SampleMode::Empty;
    Vec3 position_m;
    Quat rotation;
    std::int64_t tick_before = 0;  ///< Tick of the earlier bracketing sample.
    std::int64_t tick_after = 0;   ///< Tick of the later bracketing sample.
    double alpha = 0.0;            ///< Fraction between them (> 1 when extrapolating).
};

class InterpolationBuffer {
public:
    explicit InterpolationBuffer(BufferConfig config = BufferConfig{});

    /// Adds one sample; see InsertResult. Non-finite samples must be rejected by the caller
    /// (the ICD validation does).
    InsertResult push(const PoseSample& sample);

    /// Pose at sim time `time_s`.
    PoseQuery sample(double time_s) const;

    void clear() { samples_.clear(); }
    bool empty() const { return samples_.empty(); }
    std::size_t size() const { return samples_.size(); }
    const PoseSample& oldest() const { return samples_.front(); }
    const PoseSample& newest() const { return samples_.back(); }
    const std::deque<PoseSample>& samples() const { return samples_; }
    const BufferConfig& config() const { return config_; }

private:
    BufferConfig config_;
    std::deque<PoseSample> samples_;  // strictly increasing tick and time_s
};

/// Interpolates between two samples at `time_s` (clamped to the pair's extrapolation rules by
/// the caller). Exposed for the leave-one-out error measure.
PoseQuery interpolate_pair(const PoseSample& a, const PoseSample& b, double time_s);

struct ClockConfig {
    /// How far behind the newest sample the renderer draws, seconds (about 100 ms).
    double delay_s = 0.1;
    /// Gain of the offset filter per observed manifest (0..1]. Small: smooth against jitter.
    double smoothing = 0.1;
    /// An offset error larger than this snaps the clock instead of slewing, seconds.
    double snap_threshold_s = 0.5;
};

/// Maps the renderer's local monotonic clock onto sim time, `delay_s` behind the stream.
/// Render time never runs backwards except across `reset()`.
class PlaybackClock {
public:
    explicit PlaybackClock(ClockConfig config = ClockConfig{}) : config_(config) {}

    /// Feeds one manifest arrival: its sim time and the local time it was received.
    void observe(double sim_time_s, double local_time_s);

    /// Sim time to render at local time `local_time_s`; meaningful once `started()`.
    double render_time(double local_time_s);

    bool started() const { return started_; }
    double offset_s() const { return offset_s_; }
    void reset();
    const ClockConfig& config() const { return config_; }

private:
    ClockConfig config_;
    bool started_ = false;
    bool rendered_ = false;
    double offset_s_ = 0.0;  // sim - local, filtered
    double last_render_s_ = 0.0;
};

}  // namespace mjt
