#include "server/recorded_input_run.h"

namespace encircle {

nlohmann::json log_source(const LogReader& log, bool recorded_input) {
  protocol::SourceInfo info;
  info.kind = protocol::SourceRef::Kind::log;
  info.name = log.path().filename().string();
  info.recorded_input = recorded_input;
  info.steps = static_cast<std::int64_t>(log.frame_count());
  info.dt = log.header().dt;
  info.targets = log.header().targets;
  info.recorded_source = log.header().source;
  info.created = log.header().created;
  info.warning = log.warning();
  return protocol::source(info);
}

RecordedInputRun::RecordedInputRun(std::shared_ptr<const LogReader> log, const Gains& gains, StepObserver observer)
    : ComputedRun(std::make_unique<RecordedSource>(log), gains, log->header().setup, std::move(observer), 0.0),
      log_(std::move(log)),
      recorded_(static_cast<RecordedSource*>(source_.get())) {
  name_ = log_->path().filename().string();
  dt_ = log_->header().dt;
  length_ = static_cast<std::int64_t>(log_->frame_count());
  source_json_ = log_source(*log_, true);
}

void RecordedInputRun::on_step() { recorded_result_ = recorded_->recorded().result; }

double RecordedInputRun::estimate_difference() const {
  return (result_.center_estimate - recorded_result_.center_estimate).norm();
}

std::unique_ptr<Run> RecordedInputRun::restart(const Gains& gains, StepObserver observer) {
  return std::make_unique<RecordedInputRun>(log_, gains, std::move(observer));
}

std::optional<log_format::Header> RecordedInputRun::recording_header() const {
  log_format::Header h = log_format::recorded_input_header(log_->header(), log_->path().string());
  h.gains = gains_;  // the gains in force when the recording starts
  return h;
}

void RecordedInputRun::describe(protocol::StateView& v) const {
  ComputedRun::describe(v);
  protocol::StateView::Replay r;
  r.mode = "recorded_input";
  r.log = name_;
  r.frames = log_->frame_count();
  r.position = static_cast<std::size_t>(std::max<std::int64_t>(0, steps() - 1));
  r.first_k = log_->step_of(0);
  r.last_k = log_->step_of(log_->frame_count() - 1);
  v.replay = r;
  const StepResult& rec = recorded_result_;
  v.recorded = protocol::StateView::Recorded{rec.center_estimate, rec.radius, rec.as_error.norm(),
                                             estimate_difference()};
}

std::string RecordedInputRun::seek_refusal(const std::string& action) const {
  return action + " applies to replays; this source re-runs the loop on a log's measurements and can only reset";
}

}  // namespace encircle
