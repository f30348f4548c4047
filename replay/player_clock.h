#pragma once
// The replay clock: which recorded frame to show, for play, pause, step, seek, speed and loop. Pure logic
// (no clocks of its own): the caller says how much wall time passed.
#include <algorithm>
#include <cmath>
#include <cstddef>

namespace encircle {

class PlayerClock {
 public:
  /// `frames` recorded frames, `dt` seconds of recorded time per frame.
  PlayerClock(std::size_t frames, double dt) : frames_(frames), dt_(dt) {}

  static constexpr double kMinSpeed = 0.1, kMaxSpeed = 20.0;

  void play() {
    if (at_end() && !loop_) position_ = 0.0;  // playing a finished replay starts it again
    playing_ = true;
  }
  void pause() { playing_ = false; }
  void set_speed(double s) { speed_ = std::clamp(s, kMinSpeed, kMaxSpeed); }
  void set_loop(bool on) { loop_ = on; }
  /// Jumps to frame `index` (clamped to the last); keeps playing or paused as it was.
  void seek(std::size_t index) { position_ = static_cast<double>(std::min(index, last())); }
  /// One frame on and pause; at the end: the first frame when looping, else stays.
  void step() {
    playing_ = false;
    const std::size_t i = position();
    position_ = i < last() ? double(i + 1) : loop_ ? 0.0 : double(i);
  }
  /// Advances by `wall_seconds` of real time when playing; returns the frame to show.
  std::size_t advance(double wall_seconds) {
    if (!playing_ || frames_ == 0) return position();
    position_ += wall_seconds * speed_ / dt_;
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

  std::size_t position() const { return static_cast<std::size_t>(position_); }
  bool playing() const { return playing_; }
  bool looping() const { return loop_; }
  double speed() const { return speed_; }
  bool at_end() const { return position() >= last(); }
  std::size_t frames() const { return frames_; }

 private:
  std::size_t last() const { return frames_ ? frames_ - 1 : 0; }
  std::size_t frames_;
  double dt_;
  double position_ = 0.0;
  double speed_ = 1.0;
  bool playing_ = false;
  bool loop_ = false;
};

}  // namespace encircle
