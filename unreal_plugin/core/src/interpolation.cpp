#include "mjt/interpolation.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>

namespace mjt {

const char* to_string(InsertResult r) {
    switch (r) {
        case InsertResult::Appended: return "appended";
        case InsertResult::InsertedOutOfOrder: return "out_of_order";
        case InsertResult::Duplicate: return "duplicate";
        case InsertResult::TooOld: return "too_old";
        case InsertResult::Conflict: return "conflict";
        case InsertResult::Reset: return "reset";
    }
    return "unknown";
}

const char* to_string(SampleMode m) {
    switch (m) {
        case SampleMode::Empty: return "empty";
        case SampleMode::Interpolated: return "interpolated";
        case SampleMode::Extrapolated: return "extrapolated";
        case SampleMode::HeldLast: return "held_last";
        case SampleMode::HeldFirst: return "held_first";
    }
    return "unknown";
}

InterpolationBuffer::InterpolationBuffer(BufferConfig config) : config_(config) {
    if (config_.capacity < 2) config_.capacity = 2;
}

InsertResult InterpolationBuffer::push(const PoseSample& sample) {
    PoseSample s = sample;
    s.rotation = normalized(s.rotation);
    if (samples_.empty() || s.tick > samples_.back().tick) {
        if (!samples_.empty() && !(s.time_s > samples_.back().time_s)) return InsertResult::Conflict;
        samples_.push_back(s);
        if (samples_.size() > config_.capacity) samples_.pop_front();
        return InsertResult::Appended;
    }
    const PoseSample& newest_sample = samples_.back();
    if (s.time_s < newest_sample.time_s - config_.reset_backstep_s) {
        samples_.clear();
        samples_.push_back(s);
        return InsertResult::Reset;
    }
    // Late sample: find its place by tick.
    auto it = std::lower_bound(samples_.begin(), samples_.end(), s.tick,
                               [](const PoseSample& a, std::int64_t t) { return a.tick < t; });
    if (it != samples_.end() && it->tick == s.tick) return InsertResult::Duplicate;
    if (it == samples_.begin() && samples_.size() >= config_.capacity) return InsertResult::TooOld;
    if (it != samples_.begin() && !(std::prev(it)->time_s < s.time_s)) return InsertResult::Conflict;
    if (it != samples_.end() && !(s.time_s < it->time_s)) return InsertResult::Conflict;
    samples_.insert(it, s);
    if (samples_.size() > config_.capacity) samples_.pop_front();
    return InsertResult::InsertedOutOfOrder;
}

PoseQuery interpolate_pair(const PoseSample& a, const PoseSample& b, double time_s) {
    PoseQuery q;
    q.mode = SampleMode::Interpolated;
    q.tick_before = a.tick;
    q.tick_after = b.tick;
    const double span = b.time_s - a.time_s;
    q.alpha = span > 0.0 ? (time_s - a.time_s) / span : 0.0;
    q.position_m = lerp(a.position_m, b.position_m, q.alpha);
    q.rotation = slerp(a.rotation, b.rotation, q.alpha);
    return q;
}

PoseQuery InterpolationBuffer::sample(double time_s) const {
    PoseQuery q;
    if (samples_.empty()) return q;
    const PoseSample& first = samples_.front();
    const PoseSample& last = samples_.back();
    if (time_s <= first.time_s || samples_.size() == 1) {
        if (samples_.size() == 1 && time_s > first.time_s) {
            // One sample: nothing to extrapolate from.
            q.mode = time_s - first.time_s <= config_.max_extrapolation_s ? SampleMode::Extrapolated
                                                                           : SampleMode::HeldLast;
        } else {
            q.mode = time_s == first.time_s ? SampleMode::Interpolated : SampleMode::HeldFirst;
        }
        q.position_m = first.position_m;
        q.rotation = first.rotation;
        q.tick_before = q.tick_after = first.tick;
        return q;
    }
    if (time_s > last.time_s) {
        const PoseSample& prev = samples_[samples_.size() - 2];
        const double ahead = time_s - last.time_s;
        const bool limited = ahead > config_.max_extrapolation_s;
        const double t_eval = last.time_s + (limited ? config_.max_extrapolation_s : ahead);
        q = interpolate_pair(prev, last, t_eval);
        q.mode = limited ? SampleMode::HeldLast : SampleMode::Extrapolated;
        return q;
    }
    // first.time_s < time_s <= last.time_s: the first sample at or after time_s.
    auto it = std::lower_bound(samples_.begin(), samples_.end(), time_s,
                               [](const PoseSample& a, double t) { return a.time_s < t; });
    return interpolate_pair(*std::prev(it), *it, time_s);
}

void PlaybackClock::observe(double sim_time_s, double local_time_s) {
    const double obs = sim_time_s - local_time_s;
    if (!started_) {
        started_ = true;
        offset_s_ = obs;
        return;
    }
    const double err = obs - offset_s_;
    if (std::fabs(err) > config_.snap_threshold_s) {
        offset_s_ = obs;
        // A jump back in sim time (session restart) must be allowed through.
        if (err < 0.0) rendered_ = false;
    } else {
        offset_s_ += config_.smoothing * err;
    }
}

double PlaybackClock::render_time(double local_time_s) {
    double t = local_time_s + offset_s_ - config_.delay_s;
    if (rendered_ && t < last_render_s_) t = last_render_s_;
    rendered_ = true;
    last_render_s_ = t;
    return t;
}

void PlaybackClock::reset() {
    started_ = false;
    rendered_ = false;
    offset_s_ = 0.0;
    last_render_s_ = 0.0;
}

}  // namespace mjt
