#pragma once
// A replay: a log shown like a video, frame by frame as recorded, with the gains in force then; play, pause, step,
// seek, speed and loop move its clock (replay/player_clock.h).
#include "replay/log_reader.h"
#include "replay/player_clock.h"
#include "server/run.h"

namespace encircle {

class ReplayRun final : public Run {
 public:
  /// Plays at once when `pace` is playing, at its speed (as fast as a replay goes at speed 0).
  ReplayRun(std::shared_ptr<const LogReader> log, const Pace& pace);

  const char* mode() const override { return "replay"; }
  void begin(Pace& pace) override;
  bool advance(Clock::time_point now, Pace& pace) override;
  Clock::time_point wake_at(Clock::time_point now, const Pace& pace, Clock::time_point display) const override;
  Control control(const protocol::Command& c, Pace& pace) override;
  std::string gains_refusal() const override;
  std::unique_ptr<Run> restart(const Gains& gains, StepObserver observer) override;
  std::optional<log_format::Header> recording_header() const override { return std::nullopt; }
  protocol::PlayView play(const Pace& pace, bool recording) const override;
  void describe(protocol::StateView& v) const override;
  std::string warning() const override { return log_->warning(); }
  std::optional<std::int64_t> history(std::int64_t from, std::int64_t to, std::size_t max_rows, Clock::time_point deadline,
                       std::vector<StepRow>& out) const override;
  void rows_since(std::int64_t after_k, std::size_t max_rows, std::vector<StepRow>& out) const override;

 private:
  /// Shows recorded frame `index`; a frame that does not decode is skipped with a warning.
  void show(std::size_t index);

  std::shared_ptr<const LogReader> log_;
  PlayerClock clock_;
  std::size_t shown_ = 0;  ///< the frame on screen
  Clock::time_point last_tick_{};
  std::pair<double, double> time_range_;  ///< the first and the last frame's recorded time [s]
  /// Frame i's row once decoded (k < 0: not yet), so a second history (a seek, a reconnect) is read from memory:
  /// decoding is ~40 us a frame. Kept for logs of at most StepHistory::kMaxRows frames (56 MB at most).
  /// Touched only on the session thread, like everything else in a Run.
  mutable std::vector<StepRow> decoded_;
};

}  // namespace encircle
