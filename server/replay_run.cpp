#include "server/replay_run.h"

#include "server/recorded_input_run.h"

#include <cmath>

namespace encircle {

using Action = protocol::Command::Action;

ReplayRun::ReplayRun(std::shared_ptr<const LogReader> log, const Pace& pace)
    : log_(std::move(log)), clock_(log_->frame_count(), log_->header().dt) {
  name_ = log_->path().filename().string();
  dt_ = log_->header().dt;
  length_ = static_cast<std::int64_t>(log_->frame_count());
  source_json_ = log_source(*log_, false);
  if (pace.playing) clock_.play();
  clock_.set_speed(pace.speed > 0 ? pace.speed : PlayerClock::kMaxSpeed);
  gains_ = log_->gains_at(log_->step_of(0));
  set_outside_proof(gains_);
  // The recorded times of the first and last frame (a frame that does not read: its step times dt).
  auto time_of = [&](std::size_t index) {
    log_format::Record rec;
    try {
      log_->read(index, rec);
      return rec.frame.t;
    } catch (const LogError&) {
      return static_cast<double>(log_->step_of(index)) * dt_;
    }
  };
  time_range_ = {time_of(0), time_of(log_->frame_count() - 1)};
}

void ReplayRun::begin(Pace&) {
  show(0);
  last_tick_ = Clock::now();
}

void ReplayRun::show(std::size_t index) {
  log_format::Record rec;
  try {
    log_->read(index, rec);
  } catch (const LogError& e) {
    // One bad frame in a log is told and skipped; the replay goes on.
    warnings_.emplace_back(log_->step_of(index), e.what());
    shown_ = index;
    return;
  }
  shown_ = index;
  frame_ = std::move(rec.frame);
  result_ = rec.result;
  const Gains g = log_->gains_at(result_.k);
  if (!(g == gains_)) {
    gains_ = g;
    set_outside_proof(g);
  }
  finished_ = clock_.at_end() && !clock_.playing() && !clock_.looping();
}

bool ReplayRun::advance(Clock::time_point now, Pace&) {
  // The player clock says which recorded frame belongs to this moment.
  const double elapsed = std::chrono::duration<double>(now - last_tick_).count();
  last_tick_ = now;
  const bool was_playing = clock_.playing();
  const std::size_t index = clock_.advance(elapsed);
  bool changed = false;
  if (index != shown_) {
    show(index);
    changed = true;
  }
  if (was_playing && !clock_.playing()) {
    finished_ = true;
    changed = true;
  }
  return changed;
}

Run::Clock::time_point ReplayRun::wake_at(Clock::time_point now, const Pace&, Clock::time_point display) const {
  const auto idle = now + std::chrono::milliseconds(200);
  return clock_.playing() ? std::min(idle, display) : idle;  // a playing replay moves at the display's rate
}

Run::Control ReplayRun::control(const protocol::Command& c, Pace& pace) {
  switch (c.action) {
    case Action::play: clock_.play(); pace.playing = true; break;
    case Action::pause: clock_.pause(); pace.playing = false; break;
    case Action::step: clock_.step(); pace.playing = false; break;
    case Action::reset: clock_.seek(0); break;
    case Action::speed:
      if (c.speed != 0.0 && (c.speed < PlayerClock::kMinSpeed || c.speed > PlayerClock::kMaxSpeed))
        return refuse("a replay plays at 0.1x to 20x (or \"max\" for 20x)");
      pace.speed = c.speed;
      clock_.set_speed(c.speed == 0.0 ? PlayerClock::kMaxSpeed : c.speed);
      break;
    case Action::seek: {
      // A time is counted from the first frame's step, in doubles: any seconds >= 0 land on a frame (the last one
      // beyond the end) without an integer overflow.
      const double first = static_cast<double>(log_->step_of(0));
      const double last = static_cast<double>(log_->step_of(log_->frame_count() - 1));
      const std::int64_t k = c.seek_time >= 0 ? static_cast<std::int64_t>(std::min(first + std::round(c.seek_time / dt_), last))
                                              : c.seek_step;
      clock_.seek(std::min(log_->index_of_step(k), log_->frame_count() - 1));
      break;
    }
    case Action::loop: clock_.set_loop(c.on); break;
    case Action::record: return refuse("a replay is a recording already; recording applies to live and recorded-input runs");
  }
  last_tick_ = Clock::now();
  show(clock_.position());
  Control done;
  done.position = shown_;
  return done;
}

std::string ReplayRun::gains_refusal() const {
  return "a replay shows the gains that were recorded; pick the log as recorded input to see what other gains "
         "would have done";
}

std::unique_ptr<Run> ReplayRun::restart(const Gains&, StepObserver) {
  Pace pace;
  pace.playing = clock_.playing();
  pace.speed = clock_.speed();
  return std::make_unique<ReplayRun>(log_, pace);
}

protocol::PlayView ReplayRun::play(const Pace&, bool recording) const {
  protocol::PlayView p;
  p.playing = clock_.playing();
  p.speed = clock_.speed();
  p.finished = finished_;
  p.mode = "replay";
  p.recording = recording;
  p.loop = clock_.looping();
  p.t = frame_.t;
  p.time_range = time_range_;
  return p;
}

void ReplayRun::describe(protocol::StateView& v) const {
  protocol::StateView::Replay r;
  r.mode = "replay";
  r.log = name_;
  r.frames = log_->frame_count();
  r.position = shown_;
  r.first_k = log_->step_of(0);
  r.last_k = log_->step_of(log_->frame_count() - 1);
  r.loop = clock_.looping();
  v.replay = r;
}

std::optional<std::int64_t> ReplayRun::history(std::int64_t from, std::int64_t to, std::size_t max_rows, Clock::time_point deadline,
                                std::vector<StepRow>& out) const {
  // From the log, frame by frame: bounded by the row count and the deadline, checked every 16 frames decoded.
  const bool cache = log_->frame_count() <= StepHistory::kMaxRows;
  if (cache && decoded_.empty()) {
    decoded_.resize(log_->frame_count());
    for (auto& row : decoded_) row.k = -1;
  }
  log_format::Record rec;
  std::size_t i = log_->index_of_step(from);
  for (std::size_t n = 0, decoded = 0; i < log_->frame_count() && log_->step_of(i) <= to; ++i, ++n) {
    if (n == max_rows) return log_->step_of(i);
    if (cache && decoded_[i].k >= 0) {
      out.push_back(decoded_[i]);
      continue;
    }
    if (++decoded % 16 == 0 && Clock::now() >= deadline) return log_->step_of(i);
    try {
      log_->read(i, rec);
    } catch (const LogError&) {
      continue;  // told as a warning when shown; a gap in the series meanwhile
    }
    out.push_back(step_row(rec.frame, rec.result));
    if (cache) decoded_[i] = out.back();
  }
  return std::nullopt;
}

void ReplayRun::rows_since(std::int64_t after_k, std::size_t max_rows, std::vector<StepRow>& out) const {
  if (max_rows > 0 && result_.k != after_k) out.push_back(step_row(frame_, result_));
}

}  // namespace encircle
