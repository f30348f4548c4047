#include "server/computed_run.h"

namespace encircle {

using Action = protocol::Command::Action;

void Run::set_outside_proof(const Gains& g) {
  outside_proof_.clear();
  for (const auto& p : validate(g))
    if (p.severity == GainProblem::Severity::outside_proof) outside_proof_.push_back(p.field);
}

void Run::set_gains(const Gains& gains) {
  gains_ = gains;
  set_outside_proof(gains);
}

ComputedRun::ComputedRun(std::unique_ptr<RangeSource> source, const Gains& gains, const LoopSetup& setup,
                         StepObserver observer, double silence_wait)
    : source_(std::move(source)), observer_(std::move(observer)), closed_(gains, setup), silence_wait_(silence_wait) {
  gains_ = gains;
  set_outside_proof(gains);
  length_ = source_->length();
}

void ComputedRun::begin(Pace&) {
  // Every run shows its step 0 at once, playing or not; a live rig once every body has been heard from.
  if (source_->started()) step();
  next_step_ = Clock::now();
}

void ComputedRun::step() {
  if (finished_) return;
  closed_.step(*source_, [&](const Frame& f, const StepResult& r) {
    frame_ = f;
    result_ = r;
    faults_.frozen_steps += r.has(kRangeFrozen);
    faults_.jump_steps += r.has(kRangeJump);
    faults_.off_track_steps += r.has(kRangeOffTrack);
    on_step();
    history_.add(step_row(f, r, estimate_difference()));
    if (observer_) observer_(f, r);
  });
  ++steps_;
  if (length_ >= 0 && steps_ >= length_) finished_ = true;
}

bool ComputedRun::advance(Clock::time_point now, Pace& pace) {
  if (steps_ == 0) {
    // Only a live rig gets here (every other run computed step 0 as it began): it waits for a pose from every
    // body, showing the counts so far, and computes step 0 as soon as there is one.
    if (source_->started()) {
      step();
      next_step_ = Clock::now();
    }
    return true;
  }
  const bool running = pace.playing && !finished_;
  const bool ready = source_->ready();
  if (running && pace.speed == 0.0 && ready) {
    const auto until = now + std::chrono::milliseconds(5);  // as fast as possible, but answer commands
    while (pace.playing && !finished_ && Clock::now() < until && source_->ready()) step();
    next_step_ = Clock::now();
    return true;
  }
  const auto wait = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(silence_wait_));
  if (running && now >= next_step_ && (ready || now >= next_step_ + wait)) {
    // A live rig's step waits for its poses, up to the rig's silence timeout; then it goes ahead with what it has
    // (missing ranges), so a silent body never freezes the loop. (Step 0 waited above.)
    step();
    const auto interval = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(pace.speed > 0 ? dt_ / pace.speed : 0.0));
    next_step_ = (ready ? next_step_ : now) + interval;
    if (now - next_step_ > std::chrono::seconds(1)) next_step_ = now + interval;  // fell behind: do not sprint
    return true;
  }
  if (!running) next_step_ = now;
  return false;
}

Run::Clock::time_point ComputedRun::wake_at(Clock::time_point now, const Pace& pace, Clock::time_point) const {
  if (!pace.playing || finished_) return now + std::chrono::milliseconds(200);
  // A source that is not ready is looked at again every 2 ms.
  if (!source_->ready()) return now + std::chrono::milliseconds(2);
  return pace.speed == 0.0 ? now : next_step_;
}

Run::Control ComputedRun::control(const protocol::Command& c, Pace& pace) {
  switch (c.action) {
    case Action::play:
      if (finished_)
        return refuse("the run has finished at step " + std::to_string(result_.k) + "; reset or pick a source to run again");
      pace.playing = true;
      return {};
    case Action::pause: pace.playing = false; return {};
    case Action::step:
      if (finished_) return refuse("the run has finished; reset to run again");
      if (!source_->started()) return refuse("no step 0 yet: the rig is waiting for a pose from every body");
      pace.playing = false;
      step();
      return {};
    case Action::reset: {
      Control restart;
      restart.restart = true;
      return restart;
    }
    case Action::speed: {
      pace.speed = c.speed;
      Control done;
      done.speed = c.speed;
      return done;
    }
    case Action::seek:
    case Action::loop: return refuse(seek_refusal(c.action == Action::seek ? "seek" : "loop"));
    case Action::record: break;
  }
  return refuse("record is handled by the session");
}

void ComputedRun::set_gains(const Gains& gains) {
  Run::set_gains(gains);
  closed_.loop().set_gains(gains);
}

protocol::PlayView ComputedRun::play(const Pace& pace, bool recording) const {
  protocol::PlayView p;
  p.playing = pace.playing;
  p.speed = pace.speed;
  p.finished = finished_;
  p.mode = mode();
  p.recording = recording;
  p.t = frame_.t;
  return p;
}

void ComputedRun::describe(protocol::StateView& v) const {
  v.sensor_faults = faults_;
}

std::optional<std::int64_t> ComputedRun::history(std::int64_t from, std::int64_t to, std::size_t max_rows, Clock::time_point,
                                  std::vector<StepRow>& out) const {
  std::size_t i = history_.lower_bound(from);
  for (; i < history_.size() && history_[i].k <= to && max_rows > 0; ++i, --max_rows) out.push_back(history_[i]);
  if (i < history_.size() && history_[i].k <= to) return history_[i].k;
  return std::nullopt;
}

void ComputedRun::rows_since(std::int64_t after_k, std::size_t max_rows, std::vector<StepRow>& out) const {
  std::size_t i = history_.lower_bound(after_k + 1);
  if (history_.size() - i > max_rows) i = history_.size() - max_rows;
  for (; i < history_.size(); ++i) out.push_back(history_[i]);
}

}  // namespace encircle
