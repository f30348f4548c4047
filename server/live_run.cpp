#include "server/live_run.h"

#include "sensors/simulator.h"

namespace encircle {

LiveRun::LiveRun(std::unique_ptr<RangeSource> source, const Gains& gains, const LoopSetup& setup, StepObserver observer,
                 double silence_wait)
    : ComputedRun(std::move(source), gains, setup, std::move(observer), silence_wait) {}

std::unique_ptr<LiveRun> LiveRun::of_scenario(const Scenario& scenario, const Gains& gains, StepObserver observer) {
  auto source = std::make_unique<Simulator>(scenario);
  const std::string detail = source->describe();
  std::unique_ptr<LiveRun> run(new LiveRun(std::move(source), gains, {scenario.center_estimate, scenario.target_weights()},
                                           std::move(observer), 0.0));
  run->scenario_ = scenario;
  run->name_ = scenario.file.empty() ? scenario.name : scenario.file.stem().string();
  run->dt_ = scenario.dt;
  run->length_ = scenario.steps;
  protocol::SourceInfo info;
  info.kind = protocol::SourceRef::Kind::scenario;
  info.name = run->name_;
  info.description = scenario.description;
  info.targets = scenario.targets.size();
  info.dt = scenario.dt;
  info.steps = scenario.steps;
  info.detail = detail;
  info.cameras = scenario.camera.has_value();
  run->source_json_ = protocol::source(info);
  return run;
}

std::unique_ptr<LiveRun> LiveRun::of_rig(const Rig& rig, const Gains& gains, StepObserver observer,
                                         std::unique_ptr<RigSource> reuse) {
  // Open the inputs first: a port in use or a missing camera leaves the current run as it was.
  std::unique_ptr<RigSource> source = std::move(reuse);
  if (source) source->restart();
  else source = std::make_unique<RigSource>(rig);
  const log_format::Header h = log_format::rig_header(rig, rig.file.string());
  protocol::SourceInfo info;
  info.kind = protocol::SourceRef::Kind::rig;
  info.name = rig.file.empty() ? rig.name : rig.file.stem().string();
  info.description = rig.description;
  info.rig_type = h.source["type"];
  info.targets = rig.target_bodies.size();
  info.dt = rig.dt;
  info.steps = source->length();
  info.detail = source->describe();
  info.listen_port = source->listen_port();
  info.cameras = rig.type == Rig::Type::camera;
  std::unique_ptr<LiveRun> run(new LiveRun(std::move(source), gains, h.setup, std::move(observer), rig.silence_timeout));
  run->rig_ = rig;
  run->name_ = info.name;
  run->dt_ = rig.dt;
  run->source_json_ = protocol::source(info);
  return run;
}

std::unique_ptr<Run> LiveRun::restart(const Gains& gains, StepObserver observer) {
  if (scenario_) return of_scenario(*scenario_, gains, std::move(observer));
  // The same rig on the same sockets and cameras (its ports stay bound).
  std::unique_ptr<RigSource> same(static_cast<RigSource*>(source_.release()));
  return of_rig(*rig_, gains, std::move(observer), std::move(same));
}

std::optional<log_format::Header> LiveRun::recording_header() const {
  log_format::Header h = scenario_ ? log_format::simulation_header(*scenario_, scenario_->noise.seed, scenario_->file.string())
                                   : log_format::rig_header(*rig_, rig_->file.string());
  h.gains = gains_;  // the gains in force when the recording starts
  return h;
}

void LiveRun::describe(protocol::StateView& v) const {
  ComputedRun::describe(v);
  if (rig_) v.source_status = source_->status();
}

std::string LiveRun::seek_refusal(const std::string& action) const {
  return action + " applies to replays; this source is a live simulation";
}

}  // namespace encircle
