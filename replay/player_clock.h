#pragma once
// The replay clock: which recorded frame to show, for play, pause, step, seek, speed and loop. Pure logic
// (no clocks of its own): the caller says how much wall time passed. Every input is taken as it comes (any dt,
// speed or wall time, finite or not): the position always stays a frame of the log.
#include "core/types.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace encircle {

class PlayerClock {
 public:
  /// `frames` recorded frames, `dt` seconds of recorded time per frame (taken into [kMinStepSeconds,
  /// kMaxStepSeconds]; logs are refused outside it, so this only guards a caller that did not check).
  PlayerClock(std::size_t frames, double dt)
      : frames_(frames), dt_(std::isfinite(dt) ? std::clamp(dt, kMinStepSeconds, kMaxStepSeconds) : 0.1) {}

  static constexpr double kMinSpeed = 0.1, kMaxSpeed = 20.0;

  void play() {
    if (at_end() && !loop_) position_ = 0.0;  // playing a finished replay starts it again
    playing_ = true;
  }
  void pause() { playing_ = false; }
  /// Clamped to [kMinSpeed, kMaxSpeed]; a value that is not a number leaves the speed as it was.
  void set_speed(double s) {
    if (!std::isnan(s)) speed_ = std::clamp(s, kMinSpeed, kMaxSpeed);
  }
  void set_loop(bool on) { loop_ = on; }
  /// Jumps to frame `index` (clamped to the last); keeps playing or paused as it was.
  void seek(std::size_t index) { position_ = static_cast<double>(std::min(index, last())); }
  /// One frame on and pause; at the end: the first frame when looping, else stays.
  void step() {
    playing_ = false;
    const std::size_t i = position();
    position_ = i < last() ? double(i + 1) : loop_ ? 0.0 : double(i);
  }
  /// Advances by `wall_seconds` of real time when playing; returns the frame to show. A negative or non-finite
  /// wall time moves nothing; more than the whole log at once moves at most once around it.
  std::size_t advance(double wall_seconds) {
    if (!playing_ || frames_ == 0) return position();
    const double frames_passed = wall_seconds * speed_ / dt_;
    if (!(frames_passed > 0.0)) return position();
    position_ += std::min(frames_passed, static_cast<double>(frames_));
    if (position_ > double(last())) {
      if (loop_) {
        position_ = std::fmod(position_, double(frames_));
      } else {
        position_ = double(last());
        playing_ = false;
      }
    }
    return position();
  }

  std::size_t position() const { return std::min(static_cast<std::size_t>(position_), last()); }
  bool playing() const { return playing_; }
  bool looping() const { return loop_; }
  double speed() const { return speed_; }
  bool at_end() const { return position() >= last(); }
  std::size_t frames() const { return frames_; }

 private:
  std::size_t last() const { return frames_ ? frames_ - 1 : 0; }
  std::size_t frames_;
  double dt_;
  double position_ = 0.0;  ///< always in [0, last()]
  double speed_ = 1.0;
  bool playing_ = false;
  bool loop_ = false;
};

}  // namespace encircle
