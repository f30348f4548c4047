#pragma once
// What the two runs that compute their steps share (live_run.h, recorded_input_run.h): a range source, the closed
// loop on it, and the pace of its steps: on time at the source's dt over the speed, as fast as possible at speed
// 0 (in slices, so commands are still answered), and for a live rig the wait for its poses.
#include "core/closed_loop.h"
#include "sensors/range_source.h"
#include "server/run.h"

#include <cmath>
#include <memory>

namespace encircle {

class ComputedRun : public Run {
 public:
  bool has_step() const override { return steps_ > 0; }
  void begin(Pace& pace) override;
  bool advance(Clock::time_point now, Pace& pace) override;
  Clock::time_point wake_at(Clock::time_point now, const Pace& pace, Clock::time_point display) const override;
  Control control(const protocol::Command& c, Pace& pace) override;
  void set_gains(const Gains& gains) override;
  protocol::PlayView play(const Pace& pace, bool recording) const override;
  void end(Pace& pace) override { pace.playing = false; }
  void describe(protocol::StateView& v) const override;
  std::optional<std::int64_t> history(std::int64_t from, std::int64_t to, std::size_t max_rows, Clock::time_point deadline,
                       std::vector<StepRow>& out) const override;
  void rows_since(std::int64_t after_k, std::size_t max_rows, std::vector<StepRow>& out) const override;
  void newest_images(std::vector<CameraImage>& out) override { source_->newest_images(out); }

 protected:
  /// `silence_wait`: how long a step waits for a live source that is not ready before it goes ahead [s].
  ComputedRun(std::unique_ptr<RangeSource> source, const Gains& gains, const LoopSetup& setup, StepObserver observer,
              double silence_wait);
  /// Why seek and loop do not apply to this run.
  virtual std::string seek_refusal(const std::string& action) const = 0;
  /// Called within each step, after the loop and before the source moves on.
  virtual void on_step() {}
  /// What the step's row says of a recorded run (recorded input: |C_hat now - recorded|); NaN: nothing.
  virtual double estimate_difference() const { return std::nan(""); }
  std::int64_t steps() const { return steps_; }

  std::unique_ptr<RangeSource> source_;
  StepObserver observer_;

 private:
  void step();

  ClosedLoop closed_;
  StepHistory history_;            ///< every step of this run, for states and history requests
  double silence_wait_ = 0;
  std::int64_t steps_ = 0;         ///< steps computed in this run
  /// Steps with a range caught frozen or jumping (range_screen.h), or from images far off its track
  /// (encirclement_loop.h).
  protocol::StateView::Faults faults_;
  Clock::time_point next_step_{};
};

}  // namespace encircle
