#include "server/session.h"

#include "replay/log_format.h"
#include "replay/player_clock.h"
#include "replay/recorded_source.h"
#include "json/json_read.h"
#include "sensors/simulator.h"
#include "server/http_policy.h"
#include "sensors/rig_source.h"
#include "server/source_catalog.h"

#include <cstdio>
#include <optional>
#include <regex>

namespace encircle {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

/// One run: a live simulation, a recomputation on a log's measurements, or a replay of a log.
struct Session::Run {
  enum class Mode { live, recorded_input, replay };
  Mode mode = Mode::live;
  std::string source_name;             ///< the scenario's or log's file name without folder
  json source_json;
  std::int64_t length = 0;             ///< steps (live) or frames (logs)
  std::int64_t frozen_steps = 0;       ///< steps this run with a range caught frozen (range_screen.h)
  std::int64_t jump_steps = 0;         ///< ... and with a range caught jumping
  double dt = 0.1;

  // live and recorded input
  std::optional<Scenario> scenario;
  std::optional<Rig> rig;
  RigSource* rig_source = nullptr;    ///< source, when the run is on a rig
  std::unique_ptr<RangeSource> source;
  RecordedSource* recorded_source = nullptr;  ///< source, when it plays a log
  std::unique_ptr<EncirclementLoop> loop;
  LoopSetup setup;

  // replay and recorded input
  std::shared_ptr<const LogReader> log;
  std::optional<PlayerClock> clock;    ///< replay
  std::size_t shown = 0;               ///< replay: the frame on screen
  Clock::time_point last_tick{};

  Gains gains;
  std::vector<std::string> outside_proof;
  Frame frame;                         ///< the frame of the step on screen
  StepResult result;
  StepResult recorded_result;          ///< recorded input: what the recording computed at that frame
  std::int64_t steps = 0;              ///< steps computed in this run
  bool finished = false;
  LogWriter recorder;

  bool replaying() const { return mode == Mode::replay; }
  const char* mode_name() const { return mode == Mode::live ? "live" : mode == Mode::replay ? "replay" : "recorded_input"; }
};

namespace {

std::int64_t wall_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::vector<std::string> outside_proof_fields(const Gains& g) {
  std::vector<std::string> out;
  for (const auto& p : validate(g))
    if (p.severity == GainProblem::Severity::outside_proof) out.push_back(p.field);
  return out;
}

json problems_json(const std::vector<GainProblem>& problems) {
  json out = json::array();
  for (const auto& p : problems)
    out.push_back({{"field", p.field},
                   {"severity", p.severity == GainProblem::Severity::error ? "error" : "outside_proof"},
                   {"message", p.message}});
  return out;
}

/// The folder names every message to clients is given with instead of the server's paths: a reason says
/// "paper.json: targets[2]: ..." or "no scenario "x" in the scenarios folder", never "/home/op/encircle/...".
std::vector<std::pair<std::string, std::string>> public_names(const SessionOptions& o) {
  std::vector<std::pair<std::string, std::string>> out;
  auto add = [&](const std::filesystem::path& dir, const std::string& label) {
    if (dir.empty()) return;
    std::error_code ec;
    for (const auto& form : {dir, std::filesystem::absolute(dir, ec), std::filesystem::weakly_canonical(dir, ec)}) {
      std::string text = form.lexically_normal().string();
      while (text.size() > 1 && text.back() == '/') text.pop_back();
      if (text.size() > 1 && text != ".") out.emplace_back(text, label);
    }
  };
  add(o.scenarios_dir, "the scenarios folder");
  add(o.logs_dir, "the logs folder");
  add(o.rigs_dir, "the rigs folder");
  add(o.record_dir, "the recording folder");
  if (!o.scenario.empty()) add(o.scenario.parent_path(), "the scenarios folder");
  if (!o.rig.empty()) add(o.rig.parent_path(), "the rigs folder");
  if (!o.log.empty()) add(o.log.parent_path(), "the logs folder");
  // Longest first, so that a folder inside another is named for itself.
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.first.size() > b.first.size(); });
  return out;
}

}  // namespace

std::string Session::without_server_paths(std::string text) const {
  for (const auto& [path, label] : public_names_) {
    for (std::size_t at = text.find(path); at != std::string::npos; at = text.find(path, at)) {
      const std::size_t end = at + path.size();
      if (end < text.size() && text[end] == '/') {
        text.erase(at, path.size() + 1);  // a file in the folder: its name alone
      } else if (end == text.size() || text[end] == '"' || text[end] == ' ' || text[end] == ':' || text[end] == ')') {
        text.replace(at, path.size(), label);
        at += label.size();
      } else {
        at = end;  // a longer name that merely starts with the folder's
      }
    }
  }
  return text;
}

Session::Session(SessionOptions options, SessionHandlers handlers)
    : options_(std::move(options)),
      handlers_(std::move(handlers)),
      catalog_({options_.scenarios_dir, options_.rigs_dir, options_.logs_dir},
               [this](const Rig& rig, const std::filesystem::path& file, json& entry) {
                 entry["network"] = network_reach(rig);
                 const std::string refusal = network_refusal(rig, file);
                 entry["may_start"] = refusal.empty();
                 if (!refusal.empty()) entry["refusal"] = refusal;
               }),
      public_names_(public_names(options_)),
      speed_(options_.speed) {
  playing_ = options_.start_playing;
  record_ = !options_.record_dir.empty();
  if (!options_.log.empty()) {
    begin_log_run(std::make_shared<const LogReader>(options_.log), false, Gains{});
  } else if (!options_.rig.empty()) {
    const Rig first = load_rig(options_.rig);
    begin_rig_run(first, first.gains);
  } else {
    const Scenario first = load_scenario(options_.scenario);
    begin_run(first, first.gains);
  }
}

Session::~Session() { stop(); }

void Session::start() {
  if (!thread_.joinable()) thread_ = std::thread([this] { thread_main(); });
}

void Session::stop() {
  {
    std::lock_guard lock(inbox_mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (run_) run_->recorder.close();
}

void Session::submit(ClientId from, protocol::Command command) {
  std::string refusal;
  {
    std::lock_guard lock(inbox_mutex_);
    std::size_t& mine = pending_per_client_[from];
    if (mine >= kMaxPendingPerClient) {
      refusal = "server busy: " + std::to_string(mine) + " of your commands are still waiting; wait for their answers";
    } else if (inbox_.size() >= kMaxPendingCommands) {
      refusal = "server busy: too many commands waiting; try again";
    } else {
      ++mine;
      inbox_.emplace_back(from, std::move(command));
      wake_.notify_all();
      return;
    }
  }
  handlers_.reply(from, std::make_shared<const std::string>(protocol::error(command.id, refusal)));
}

std::string Session::hello(bool can_control, bool needs_token) const {
  std::lock_guard lock(snapshot_mutex_);
  json h = hello_;
  h["can_control"] = can_control;
  h["needs_token"] = needs_token;
  h["events"] = json(recent_events_);
  return without_server_paths(h.dump(-1, ' ', false, json::error_handler_t::replace));
}

SharedText Session::latest_state() const {
  std::lock_guard lock(snapshot_mutex_);
  return latest_state_;
}

std::string Session::network_refusal(const Rig& rig, const std::filesystem::path& path) const {
  const auto reach = network_reach(rig);
  if (reach.empty() || options_.allow_network_rigs) return "";
  std::error_code ec;
  if (!options_.rig.empty() && std::filesystem::equivalent(path, options_.rig, ec)) return "";
  std::string what;
  for (const auto& r : reach) what += (what.empty() ? "" : " and ") + r;
  return "rig " + path.stem().string() + " " + what + ": a rig that reaches beyond this machine starts only when the "
         "operator allows it (serve --rig FILE, or --allow-network-rigs)";
}

json Session::play_json() const {
  json j = {{"playing", playing_}, {"speed", speed_}, {"finished", run_->finished}, {"mode", run_->mode_name()},
            {"recording", run_->recorder.is_open()}};
  if (run_->clock) {
    j["playing"] = run_->clock->playing();
    j["speed"] = run_->clock->speed();
    j["loop"] = run_->clock->looping();
  }
  return j;
}

void Session::refresh_hello() {
  json h = {{"type", "hello"},
            {"protocol", protocol::kVersion},
            {"program", std::string("encircle ") + ENCIRCLE_VERSION},
            {"source", run_->source_json},
            {"run", run_id_},
            {"gains", gains_to_json(run_->gains)},
            {"gain_catalogue", protocol::gain_catalogue(run_->gains)},
            {"gains_outside_proof", run_->outside_proof},
            {"sources", catalog_.entries()},
            {"play", play_json()},
            {"can_record", true},
            {"limits", {{"max_message_bytes", protocol::kMaxMessageBytes}}}};
  std::lock_guard lock(snapshot_mutex_);
  hello_ = std::move(h);
}

void Session::begin_run(const Scenario& scenario, const Gains& gains) {
  if (run_) run_->recorder.close();
  auto run = std::make_unique<Run>();
  run->mode = Run::Mode::live;
  run->scenario = scenario;
  run->source_name = scenario.file.empty() ? scenario.name : scenario.file.stem().string();
  run->source = std::make_unique<Simulator>(scenario);
  run->length = scenario.steps;
  run->dt = scenario.dt;
  run->setup = {scenario.center_estimate, scenario.target_weights()};
  run->gains = gains;
  run->loop = std::make_unique<EncirclementLoop>(gains, run->setup);
  run->source_json = {{"kind", "scenario"}, {"name", run->source_name}, {"description", scenario.description},
                      {"targets", scenario.targets.size()}, {"dt", scenario.dt}, {"steps", scenario.steps},
                      {"detail", run->source->describe()}};
  run_ = std::move(run);
  finish_begin();
}

void Session::begin_rig_run(const Rig& rig, const Gains& gains, std::unique_ptr<RigSource> reuse) {
  // Open the inputs first: a port in use or a missing camera leaves the current run as it was.
  std::unique_ptr<RigSource> source = std::move(reuse);
  if (source) source->restart();
  else source = std::make_unique<RigSource>(rig);
  if (run_) run_->recorder.close();
  auto run = std::make_unique<Run>();
  run->mode = Run::Mode::live;
  run->rig = rig;
  run->source_name = rig.file.empty() ? rig.name : rig.file.stem().string();
  run->length = source->length();
  run->dt = rig.dt;
  const log_format::Header h = log_format::rig_header(rig, rig.file.string());
  run->setup = h.setup;
  run->gains = gains;
  run->loop = std::make_unique<EncirclementLoop>(gains, run->setup);
  run->source_json = {{"kind", "rig"}, {"name", run->source_name}, {"description", rig.description},
                      {"type", h.source["type"]}, {"targets", rig.target_bodies.size()}, {"dt", rig.dt},
                      {"steps", run->length}, {"detail", source->describe()}};
  if (source->listen_port()) run->source_json["listen_port"] = source->listen_port();
  run->rig_source = source.get();
  run->source = std::move(source);
  run_ = std::move(run);
  finish_begin();
}

void Session::begin_log_run(std::shared_ptr<const LogReader> log, bool recorded_input, const Gains& gains) {
  if (run_) run_->recorder.close();
  auto run = std::make_unique<Run>();
  run->log = log;
  run->source_name = log->path().filename().string();
  run->length = static_cast<std::int64_t>(log->frame_count());
  run->dt = log->header().dt;
  run->setup = log->header().setup;
  if (recorded_input) {
    run->mode = Run::Mode::recorded_input;
    auto source = std::make_unique<RecordedSource>(log);
    run->recorded_source = source.get();
    run->source = std::move(source);
    run->gains = gains;
    run->loop = std::make_unique<EncirclementLoop>(gains, run->setup);
  } else {
    run->mode = Run::Mode::replay;
    run->clock.emplace(log->frame_count(), log->header().dt);
    if (playing_) run->clock->play();
    run->clock->set_speed(speed_ > 0 ? speed_ : PlayerClock::kMaxSpeed);
    run->gains = log->gains_at(log->step_of(0));
  }
  run->source_json = {{"kind", "log"}, {"name", run->source_name}, {"mode", run->mode_name()},
                      {"frames", log->frame_count()}, {"dt", log->header().dt}, {"targets", log->header().targets},
                      {"recorded_source", log->header().source}, {"created", log->header().created}};
  if (!log->warning().empty()) run->source_json["warning"] = log->warning();
  run_ = std::move(run);
  finish_begin();
}

void Session::finish_begin() {
  Run& r = *run_;
  r.outside_proof = outside_proof_fields(r.gains);
  ++run_id_;
  if (record_ && !r.replaying()) {
    // Said once, not once per run of a fast --repeat that the quota or the rate keeps from recording.
    const std::string refusal = start_recording();
    if (!refusal.empty() && refusal != last_recording_refusal_)
      emit_event({{"event", "recording"}, {"k", r.result.k}, {"state", "failed"}, {"reason", refusal}});
    last_recording_refusal_ = refusal;
  }
  if (r.replaying()) {
    show_replay_frame(0);
    r.last_tick = Clock::now();
  } else {
    // Every run shows its step 0 at once, playing or not; a live rig once every body has been heard from.
    if (r.source->started()) step_once();
  }
  if (!r.source_json.value("warning", "").empty())
    emit_event({{"event", "warning"}, {"k", r.result.k}, {"message", r.source_json["warning"]}});
  refresh_hello();
}

std::filesystem::path Session::recording_dir() const {
  return options_.record_dir.empty() ? options_.logs_dir : options_.record_dir;
}

std::string Session::start_recording() {
  Run& r = *run_;
  if (r.recorder.is_open()) return "";
  const std::string folder = options_.record_dir.empty() ? "the logs folder" : "the recording folder";
  std::string refusal = refuse_new_file(measure_folder(recording_dir()), options_.log_quota, 0, folder);
  // New files at most recordings_per_minute a minute (a token bucket holding as many): a client that resets a
  // recorded run at full speed, or --record --repeat at --speed 0, cannot fill the folder with files.
  const auto now = Clock::now();
  const double rate = options_.recordings_per_minute / 60.0;
  recording_tokens_ = std::min(std::max(1.0, options_.recordings_per_minute),
                               recording_tokens_ + rate * std::chrono::duration<double>(now - recording_tokens_at_).count());
  recording_tokens_at_ = now;
  if (refusal.empty() && recording_tokens_ < 1.0) {
    char text[160];
    std::snprintf(text, sizeof text, "at most %g new recordings a minute (serve --recordings-per-minute); this run is not recorded",
                  options_.recordings_per_minute);
    refusal = text;
  }
  if (!refusal.empty()) return refusal;
  std::error_code ec;
  std::filesystem::create_directories(recording_dir(), ec);
  std::string stamp = log_format::utc_now_iso8601();
  std::replace(stamp.begin(), stamp.end(), ':', '-');
  std::string base = r.source_name;
  if (base.size() > 6 && base.substr(base.size() - 6) == ".jsonl") base.resize(base.size() - 6);
  bool opened = false;
  for (int n = 0; n < 1000 && !opened; ++n) {  // a new recording never overwrites an old one
    opened = r.recorder.open(recording_dir() / (base + "-" + stamp + (n ? "-" + std::to_string(n) : "") + ".jsonl"));
    if (!opened && r.recorder.error().find("File exists") == std::string::npos) break;
  }
  if (!opened) return r.recorder.error();
  recording_tokens_ -= 1.0;
  catalog_.changed();  // the new log is listed from the next hello or list
  recording_usage_ = measure_folder(recording_dir());
  log_format::Header h;
  if (r.scenario) {
    h = log_format::simulation_header(*r.scenario, r.scenario->noise.seed, r.scenario->file.string());
  } else if (r.rig) {
    h = log_format::rig_header(*r.rig, r.rig->file.string());
  } else {
    h.program = std::string("encircle ") + ENCIRCLE_VERSION;
    h.created = log_format::utc_now_iso8601();
    h.source = {{"kind", "recorded_input"}, {"log", r.log->path().string()}};
    h.targets = r.log->header().targets;
    h.dt = r.dt;
    h.setup = r.setup;
  }
  h.gains = r.gains;  // the gains in force when the recording starts
  if (!r.recorder.write(log_format::header(h))) {
    stop_recording(r.recorder.error());
    return r.recorder.error();
  }
  emit_event({{"event", "recording"}, {"k", r.result.k}, {"state", "started"}, {"file", r.recorder.path().filename().string()}});
  return "";
}

void Session::stop_recording(const std::string& reason) {
  Run& r = *run_;
  r.recorder.close();
  record_ = false;  // a recording stopped by a rule or an error is not restarted behind the person's back
  emit_event({{"event", "recording"}, {"k", r.result.k}, {"state", "stopped"}, {"reason", reason},
              {"file", r.recorder.path().filename().string()}, {"lines", r.recorder.lines()}});
}

void Session::check_recording() {
  Run& r = *run_;
  if (!r.recorder.is_open()) return;
  if (!r.recorder.flush()) return stop_recording(r.recorder.error());
  const std::string folder = options_.record_dir.empty() ? "the logs folder" : "the recording folder";
  const std::string full = refuse_growth(recording_usage_, options_.log_quota, r.recorder.bytes(),
                                         free_space(recording_dir()), folder);
  if (!full.empty()) stop_recording("recording stopped after " + std::to_string(r.recorder.lines()) + " lines: " + full);
}

void Session::step_once() {
  Run& r = *run_;
  if (r.finished || r.replaying()) return;
  r.frame = r.source->frame();
  r.result = r.loop->step(r.frame);
  r.frozen_steps += r.result.has(kRangeFrozen);
  r.jump_steps += r.result.has(kRangeJump);
  if (r.recorded_source) r.recorded_result = r.recorded_source->recorded().result;
  r.source->apply(r.result.commands);
  ++r.steps;
  steps_done_.fetch_add(1);
  dirty_ = true;
  if (r.recorder.is_open()) {
    if (!r.recorder.write(log_format::frame(r.frame, r.result, r.outside_proof)))
      stop_recording(r.recorder.error());
    else if (recording_usage_.bytes + r.recorder.bytes() > options_.log_quota.max_bytes)
      check_recording();  // at --speed 0 a run writes 100 MB a second: the quota is looked at every frame
  }
  if (r.length >= 0 && r.steps >= r.length) {
    if (options_.repeat && r.scenario) {
      const Scenario again = *r.scenario;
      const Gains gains = r.gains;
      begin_run(again, gains);
      emit_event({{"event", "reset"}, {"k", 0}, {"run", run_id_}, {"reason", "repeat"}});
      return;
    }
    r.finished = true;
    playing_ = false;
    emit_event({{"event", "finished"}, {"k", r.result.k}, {"run", run_id_}});
    refresh_hello();
  }
}

void Session::show_replay_frame(std::size_t index) {
  Run& r = *run_;
  log_format::Record rec;
  try {
    r.log->read(index, rec);
  } catch (const LogError& e) {
    // One bad frame in a log is shown as an error and skipped; the replay goes on.
    emit_event({{"event", "warning"}, {"k", r.log->step_of(index)}, {"message", e.what()}});
    r.shown = index;
    return;
  }
  r.shown = index;
  r.frame = std::move(rec.frame);
  r.result = rec.result;
  const Gains g = r.log->gains_at(r.result.k);
  if (!(g == r.gains)) {
    r.gains = g;
    r.outside_proof = outside_proof_fields(g);
  }
  r.finished = r.clock->at_end() && !r.clock->playing() && !r.clock->looping();
  dirty_ = true;
}

void Session::publish_state() {
  const Run& r = *run_;
  protocol::StateView v;
  const bool computed = r.replaying() || r.steps > 0;
  v.frame = computed ? &r.frame : nullptr;
  v.result = &r.result;
  v.gains = &r.gains;
  v.gains_outside_proof = &r.outside_proof;
  v.playing = r.clock ? r.clock->playing() : playing_;
  v.finished = r.finished;
  v.speed = r.clock ? r.clock->speed() : speed_;
  v.length = r.length;
  v.server_time_us = wall_us();
  v.recording = r.recorder.is_open()
                    ? json{{"file", r.recorder.path().filename().string()}, {"lines", r.recorder.lines()}}
                    : json(nullptr);
  if (r.log) {
    v.replay = {{"mode", r.mode_name()}, {"log", r.source_name}, {"frames", r.log->frame_count()},
                {"position", r.replaying() ? r.shown : static_cast<std::size_t>(std::max<std::int64_t>(0, r.steps - 1))},
                {"first_k", r.log->step_of(0)}, {"last_k", r.log->step_of(r.log->frame_count() - 1)}};
    if (r.clock) v.replay["loop"] = r.clock->looping();
  }
  if (r.rig) v.source_status = r.source->status();
  if (!r.replaying()) v.sensor_faults = {{"range_frozen_steps", r.frozen_steps}, {"range_jump_steps", r.jump_steps}};
  if (r.recorded_source) {
    const StepResult& rec = r.recorded_result;
    v.recorded = {{"center_estimate", log_format::vec(rec.center_estimate)}, {"radius", rec.radius},
                  {"as_error_norm", rec.as_error.norm()},
                  {"estimate_difference", (r.result.center_estimate - rec.center_estimate).norm()}};
  }
  std::string text = protocol::state(v);
  // Splice the run id in without a second serialisation pass.
  text.insert(text.size() - 1, ",\"run\":" + std::to_string(run_id_));
  auto shared = std::make_shared<const std::string>(std::move(text));
  {
    std::lock_guard lock(snapshot_mutex_);
    latest_state_ = shared;
  }
  handlers_.state(shared);
  dirty_ = false;
}

void Session::emit_event(json body) {
  if (run_ && run_->recorder.is_open() &&
      !run_->recorder.write(log_format::event(body.value("k", std::int64_t{0}), body.value("event", ""), body)))
    stop_recording(run_->recorder.error());  // closes first, so its own event is not written again
  {
    std::lock_guard lock(snapshot_mutex_);
    recent_events_.push_back(body);
    if (recent_events_.size() > kRecentEvents) recent_events_.pop_front();
  }
  handlers_.broadcast(std::make_shared<const std::string>(without_server_paths(protocol::event(body))));
}

void Session::reply(ClientId to, std::string text) {
  handlers_.reply(to, std::make_shared<const std::string>(without_server_paths(std::move(text))));
}

void Session::handle(ClientId from, const protocol::Command& c) {
  using T = protocol::Command::Type;
  if (sources_changed_.exchange(false)) catalog_.changed();
  switch (c.type) {
    case T::control:
      if (run_->replaying()) handle_replay_control(from, c);
      else handle_control(from, c);
      break;
    case T::set_gains: handle_set_gains(from, c); break;
    case T::select_source: handle_select_source(from, c); break;
    case T::list: reply(from, protocol::ack_with_json(c.id, "sources", catalog_.entries_text())); break;
    case T::auth: reply(from, protocol::error(c.id, "auth is answered by the connection, not the session")); break;
  }
}

void Session::handle_control(ClientId from, const protocol::Command& c) {
  using A = protocol::Command::Action;
  Run& r = *run_;
  std::string action;
  switch (c.action) {
    case A::play:
      action = "play";
      if (r.finished) {
        reply(from, protocol::error(c.id, "the run has finished at step " + std::to_string(r.result.k) +
                                              "; reset or pick a source to run again"));
        return;
      }
      playing_ = true;
      break;
    case A::pause: action = "pause"; playing_ = false; break;
    case A::step:
      action = "step";
      if (r.finished) {
        reply(from, protocol::error(c.id, "the run has finished; reset to run again"));
        return;
      }
      if (!r.source->started()) {
        reply(from, protocol::error(c.id, "no step 0 yet: the rig is waiting for a pose from every body"));
        return;
      }
      playing_ = false;
      step_once();
      break;
    case A::reset: {
      action = "reset";
      const Gains g = r.gains;  // a reset keeps the gains the person tuned
      if (r.scenario) {
        const Scenario s = *r.scenario;
        begin_run(s, g);
      } else if (r.rig) {
        const Rig rig = *r.rig;
        std::unique_ptr<RigSource> same(r.rig_source);
        r.source.release();
        begin_rig_run(rig, g, std::move(same));
      } else {
        begin_log_run(r.log, true, g);
      }
      break;
    }
    case A::speed: action = "speed"; speed_ = c.speed; break;
    case A::record:
      action = c.on ? "record start" : "record stop";
      record_ = c.on;
      if (c.on) {
        if (const std::string refusal = start_recording(); !refusal.empty()) {
          record_ = false;
          reply(from, protocol::error(c.id, "cannot record: " + refusal));
          return;
        }
      }
      if (!c.on && r.recorder.is_open()) {
        r.recorder.close();
        emit_event({{"event", "recording"}, {"k", r.result.k}, {"state", "stopped"},
                    {"file", r.recorder.path().filename().string()}, {"lines", r.recorder.lines()}});
      }
      break;
    case A::seek:
    case A::loop:
      reply(from, protocol::error(c.id, std::string(c.action == A::seek ? "seek" : "loop") +
                                            " applies to replays; this source " +
                                            (r.log ? "re-runs the loop on a log's measurements and can only reset"
                                                   : "is a live simulation")));
      return;
  }
  const std::int64_t k = run_->result.k;
  json detail = {{"action", action}, {"k", k}, {"play", play_json()}};
  if (c.action == A::speed) detail["speed"] = speed_;
  reply(from, protocol::ack(c.id, detail));
  emit_event({{"event", "control"}, {"action", action}, {"k", k}, {"by", from}, {"play", play_json()}, {"run", run_id_}});
  refresh_hello();
  publish_state();
}

void Session::handle_replay_control(ClientId from, const protocol::Command& c) {
  using A = protocol::Command::Action;
  Run& r = *run_;
  PlayerClock& clock = *r.clock;
  std::string action;
  switch (c.action) {
    case A::play: action = "play"; clock.play(); playing_ = true; break;
    case A::pause: action = "pause"; clock.pause(); playing_ = false; break;
    case A::step: action = "step"; clock.step(); playing_ = false; break;
    case A::reset: action = "reset"; clock.seek(0); break;
    case A::speed:
      action = "speed";
      if (c.speed != 0.0 && (c.speed < PlayerClock::kMinSpeed || c.speed > PlayerClock::kMaxSpeed)) {
        reply(from, protocol::error(c.id, "a replay plays at 0.1x to 20x (or \"max\" for 20x)"));
        return;
      }
      speed_ = c.speed;
      clock.set_speed(c.speed == 0.0 ? PlayerClock::kMaxSpeed : c.speed);
      break;
    case A::seek: {
      action = "seek";
      // A time is counted from the first frame's step, in doubles: any seconds >= 0 land on a frame (the last one
      // beyond the end) without an integer overflow.
      const double first = static_cast<double>(r.log->step_of(0));
      const double last = static_cast<double>(r.log->step_of(r.log->frame_count() - 1));
      const std::int64_t k = c.seek_time >= 0 ? static_cast<std::int64_t>(std::min(first + std::round(c.seek_time / r.dt), last))
                                              : c.seek_step;
      clock.seek(std::min(r.log->index_of_step(k), r.log->frame_count() - 1));
      break;
    }
    case A::loop: action = c.on ? "loop on" : "loop off"; clock.set_loop(c.on); break;
    case A::record:
      reply(from, protocol::error(c.id, "a replay is a recording already; recording applies to live and recorded-input runs"));
      return;
  }
  r.last_tick = Clock::now();
  show_replay_frame(clock.position());
  json detail = {{"action", action}, {"k", r.result.k}, {"position", r.shown}, {"play", play_json()}};
  reply(from, protocol::ack(c.id, detail));
  emit_event({{"event", "control"}, {"action", action}, {"k", r.result.k}, {"by", from}, {"play", play_json()}, {"run", run_id_}});
  refresh_hello();
  publish_state();
}

void Session::handle_set_gains(ClientId from, const protocol::Command& c) {
  Run& r = *run_;
  if (r.replaying()) {
    reply(from, protocol::error(c.id, "a replay shows the gains that were recorded; pick the log as recorded input "
                                      "to see what other gains would have done"));
    return;
  }
  Gains next;
  try {
    next = parse_gains(c.gains, "gains", r.gains);
  } catch (const json_read::Error& e) {
    reply(from, protocol::error(c.id, e.what()));
    return;
  }
  const auto problems = validate(next);
  if (has_errors(problems)) {
    std::string reason = "gains refused:";
    for (const auto& p : problems)
      if (p.severity == GainProblem::Severity::error) reason += " " + p.message + ";";
    reason.pop_back();
    reply(from, protocol::error(c.id, reason));
    return;
  }
  r.gains = next;
  r.loop->set_gains(next);
  r.outside_proof = outside_proof_fields(next);
  const std::int64_t applied_at = r.result.k + 1;  // the next step computed is the first with these gains
  const json all = gains_to_json(next);
  json changed = json::object();
  for (const auto& [k, v] : c.gains.items()) changed[k] = all[k];
  reply(from, protocol::ack(c.id, {{"applied_at_step", applied_at}, {"gains", all}, {"problems", problems_json(problems)}}));
  emit_event({{"event", "gains"}, {"k", applied_at}, {"changed", changed}, {"gains", all},
              {"problems", problems_json(problems)}, {"by", from}});
  refresh_hello();
  publish_state();
}

void Session::handle_select_source(ClientId from, const protocol::Command& c) {
  const json& s = c.source;
  const std::string kind = s.contains("kind") && s["kind"].is_string() ? s["kind"].get<std::string>() : "";
  if (kind != "scenario" && kind != "log" && kind != "rig") {
    reply(from, protocol::error(c.id, "unknown source kind \"" + kind + "\" (available: scenario, log, rig)"));
    return;
  }
  for (const auto& [key, value] : s.items())
    if (key != "kind" && key != "name" && !(kind == "log" && key == "mode")) {
      reply(from, protocol::error(c.id, "unknown key \"" + key + "\" in a " + kind + " source"));
      return;
    }
  if (!s.contains("name") || !s["name"].is_string()) {
    reply(from, protocol::error(c.id, "a " + kind + " source needs \"name\": a file name in its folder"));
    return;
  }
  const std::string name = s["name"];
  const SourceCatalog::Pick pick = catalog_.resolve(kind, name);
  if (!pick.error.empty()) {
    reply(from, protocol::error(c.id, pick.error));
    return;
  }
  const auto& path = pick.file;
  if (kind == "scenario") {
    Scenario scenario;
    try {
      scenario = load_scenario(path);
    } catch (const json_read::Error& e) {
      reply(from, protocol::error(c.id, e.what()));
      return;
    }
    begin_run(scenario, scenario.gains);
  } else if (kind == "rig") {
    try {
      const Rig rig = load_rig(path);
      if (const std::string refusal = network_refusal(rig, path); !refusal.empty()) {
        reply(from, protocol::error(c.id, refusal));
        return;
      }
      begin_rig_run(rig, rig.gains);
    } catch (const json_read::Error& e) {
      reply(from, protocol::error(c.id, e.what()));
      return;
    } catch (const RigError& e) {
      reply(from, protocol::error(c.id, "rig " + name + ": " + e.what()));
      return;
    }
  } else {
    const std::string mode = !s.contains("mode") ? "replay" : s["mode"].is_string() ? s["mode"].get<std::string>() : "";
    if (mode != "replay" && mode != "recorded_input") {
      reply(from, protocol::error(c.id, "a log source's \"mode\" is \"replay\" or \"recorded_input\""));
      return;
    }
    std::shared_ptr<const LogReader> log;
    try {
      log = std::make_shared<const LogReader>(path);
      if (mode == "recorded_input") {
        log_format::Record first;
        log->read(0, first);  // a log whose first frame does not decode cannot feed the loop
      }
    } catch (const LogError& e) {
      reply(from, protocol::error(c.id, e.what()));
      return;
    }
    // Recorded input starts from the gains that were recorded, so that unchanged gains reproduce the run.
    begin_log_run(log, mode == "recorded_input", log->gains_at(log->step_of(0)));
  }
  reply(from, protocol::ack(c.id, {{"source", run_->source_json}, {"run", run_id_}}));
  emit_event({{"event", "source"}, {"k", run_->result.k}, {"source", run_->source_json}, {"run", run_id_}, {"by", from}});
  publish_state();
}

double Session::silence_wait() const { return run_ && run_->rig ? run_->rig->silence_timeout : 0.0; }

void Session::thread_main() {
  const auto publish_interval = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(0.1, options_.display_rate_hz)));
  auto next_step = Clock::now();
  auto last_flush = Clock::now();
  publish_state();
  auto next_publish = Clock::now() + publish_interval;
  std::unique_lock lock(inbox_mutex_);
  while (!stopping_) {
    // Commands get a slice of the loop, not all of it: what is left after kCommandSlice waits for the next turn,
    // so a flood of commands delays the steps by at most a slice.
    const auto slice_end = Clock::now() + kCommandSlice;
    while (!inbox_.empty() && Clock::now() < slice_end) {
      auto [from, cmd] = std::move(inbox_.front());
      inbox_.pop_front();
      if (auto it = pending_per_client_.find(from); it != pending_per_client_.end() && --it->second == 0)
        pending_per_client_.erase(it);
      lock.unlock();
      try {
        handle(from, cmd);
      } catch (const std::exception& e) {
        // No command may end the process: whatever a handler did not foresee is answered and the server goes on.
        std::fprintf(stderr, "encircle: a command failed unexpectedly: %s\n", e.what());
        reply(from, protocol::error(cmd.id, std::string("the server could not carry out this command (") + e.what() + ")"));
      }
      lock.lock();
    }
    lock.unlock();

    try {
      advance_run(next_step);
    } catch (const std::exception& e) {
      stop_run_on_failure(e.what());
    }
    auto now = Clock::now();
    // Publish on a fixed grid of display ticks: "an interval after the last publish" would let wake-up
    // jitter accumulate and deliver fewer than display_rate_hz states a second.
    if (dirty_ && now >= next_publish) {
      publish_state();
      next_publish += publish_interval;
      if (next_publish <= now) next_publish = now + publish_interval;
    }
    if (run_->recorder.is_open() && now - last_flush > std::chrono::milliseconds(200)) {
      last_flush = now;
      check_recording();  // flushed, still linked into its folder, within the quota and the free space
    }

    auto wake_at = now + std::chrono::milliseconds(200);
    const Run& cur = *run_;
    if (cur.replaying()) {
      if (cur.clock->playing()) wake_at = std::min(wake_at, next_publish);
    } else if (playing_ && !cur.finished) {
      // A source that is not ready is looked at again every 2 ms.
      const bool waiting = !cur.source->ready();
      wake_at = std::min(wake_at, waiting ? now + std::chrono::milliseconds(2) : speed_ == 0.0 ? now : next_step);
    }
    if (dirty_) wake_at = std::min(wake_at, next_publish);
    lock.lock();
    if (inbox_.empty() && !stopping_) wake_.wait_until(lock, wake_at);
  }
}

void Session::stop_run_on_failure(const std::string& what) {
  Run& r = *run_;
  std::fprintf(stderr, "encircle: the run on %s stopped: %s\n", r.source_name.c_str(), what.c_str());
  r.finished = true;
  playing_ = false;
  if (r.clock) r.clock->pause();
  emit_event({{"event", "error"}, {"k", r.result.k}, {"run", run_id_},
              {"message", "the run on " + r.source_name + " stopped: " + what + "; pick a source or reset to go on"}});
  refresh_hello();
  dirty_ = true;
}

void Session::advance_run(Clock::time_point& next_step) {
  auto now = Clock::now();
  Run& r = *run_;
  if (r.replaying()) {
    // The player clock says which recorded frame belongs to this moment.
    const double elapsed = std::chrono::duration<double>(now - r.last_tick).count();
    r.last_tick = now;
    const bool was_playing = r.clock->playing();
    const std::size_t index = r.clock->advance(elapsed);
    if (index != r.shown) show_replay_frame(index);
    if (was_playing && !r.clock->playing()) {
      r.finished = true;
      emit_event({{"event", "finished"}, {"k", r.result.k}, {"run", run_id_}});
      refresh_hello();
      dirty_ = true;
    }
  } else if (r.steps == 0) {
    // Only a live rig gets here (every other run computed step 0 as it began): it waits for a pose from every
    // body, showing the counts so far, and computes step 0 as soon as there is one.
    if (r.source->started()) {
      step_once();
      next_step = Clock::now();
    } else {
      dirty_ = true;
    }
  } else {
    const bool running = playing_ && !r.finished;
    const bool ready = r.source->ready();
    const auto wait = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(silence_wait()));
    if (running && speed_ == 0.0 && ready) {
      const auto until = now + std::chrono::milliseconds(5);  // as fast as possible, but answer commands
      while (playing_ && !run_->finished && !run_->replaying() && Clock::now() < until && run_->source->ready())
        step_once();
      next_step = Clock::now();
    } else if (running && now >= next_step && (ready || now >= next_step + wait)) {
      // A live rig's step waits for its poses, up to the rig's silence timeout; then it goes ahead with
      // what it has (missing ranges), so a silent body never freezes the loop. (Step 0 waited above.)
      step_once();
      const auto interval = std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(speed_ > 0 ? run_->dt / speed_ : 0.0));
      next_step = (ready ? next_step : now) + interval;
      if (now - next_step > std::chrono::seconds(1)) next_step = now + interval;  // fell behind: do not sprint
    } else if (!running) {
      next_step = now;
    }
  }
}

}  // namespace encircle
