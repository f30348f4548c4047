#include "server/session.h"

#include "replay/log_format.h"
#include "sensors/json_read.h"
#include "sensors/simulator.h"

#include <regex>

namespace encircle {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct Session::Run {
  Scenario scenario;
  std::string source_name;           ///< the scenario's name in the scenarios folder, or its path
  std::unique_ptr<RangeSource> source;
  std::unique_ptr<EncirclementLoop> loop;
  Gains gains;
  std::vector<std::string> outside_proof;
  Frame frame;                       ///< the frame of the last computed step
  StepResult result;
  bool finished = false;
  LogWriter recorder;
  bool recording_failed = false;

  json source_json() const {
    return {{"kind", "scenario"}, {"name", source_name}, {"description", scenario.description},
            {"targets", scenario.targets.size()}, {"dt", scenario.dt}, {"steps", scenario.steps},
            {"detail", source->describe()}};
  }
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

bool is_plain_name(const std::string& name) {
  static const std::regex ok("[A-Za-z0-9][A-Za-z0-9._-]{0,99}");
  return std::regex_match(name, ok) && name.find("..") == std::string::npos;
}

}  // namespace

Session::Session(SessionOptions options, SessionHandlers handlers)
    : options_(std::move(options)), handlers_(std::move(handlers)), speed_(options_.speed) {
  const Scenario first = load_scenario(options_.scenario);
  playing_ = options_.start_playing;
  begin_run(first, first.gains);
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
  {
    std::lock_guard lock(inbox_mutex_);
    if (inbox_.size() >= kMaxPendingCommands) {
      const json id = command.id;
      // Reply outside the lock's purpose but still cheap: the handler only queues.
      handlers_.reply(from, std::make_shared<const std::string>(
                                protocol::error(id, "server busy: too many commands waiting; try again")));
      return;
    }
    inbox_.emplace_back(from, std::move(command));
  }
  wake_.notify_all();
}

std::string Session::hello(bool can_control, bool needs_token) const {
  std::lock_guard lock(snapshot_mutex_);
  json h = hello_;
  h["can_control"] = can_control;
  h["needs_token"] = needs_token;
  h["events"] = json(recent_events_);
  return h.dump(-1, ' ', false, json::error_handler_t::replace);
}

SharedText Session::latest_state() const {
  std::lock_guard lock(snapshot_mutex_);
  return latest_state_;
}

json Session::list_sources() const {
  json out = json::array();
  std::error_code ec;
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(options_.scenarios_dir, ec))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& p : files) {
    json entry = {{"kind", "scenario"}, {"name", p.stem().string()}};
    try {
      const Scenario s = load_scenario(p);
      entry["description"] = s.description;
      entry["targets"] = s.targets.size();
    } catch (const json_read::Error& e) {
      entry["error"] = e.what();
    }
    out.push_back(std::move(entry));
  }
  return out;
}

json Session::play_json() const {
  return {{"playing", playing_}, {"speed", speed_}, {"finished", run_->finished}};
}

void Session::refresh_hello() {
  json h = {{"type", "hello"},
            {"protocol", protocol::kVersion},
            {"program", std::string("encircle ") + ENCIRCLE_VERSION},
            {"source", run_->source_json()},
            {"run", run_id_},
            {"gains", gains_to_json(run_->gains)},
            {"gain_catalogue", protocol::gain_catalogue(run_->gains)},
            {"gains_outside_proof", run_->outside_proof},
            {"sources", list_sources()},
            {"play", play_json()},
            {"limits", {{"max_message_bytes", protocol::kMaxMessageBytes}}}};
  std::lock_guard lock(snapshot_mutex_);
  hello_ = std::move(h);
}

void Session::begin_run(const Scenario& scenario, const Gains& gains) {
  if (run_) run_->recorder.close();
  auto run = std::make_unique<Run>();
  run->scenario = scenario;
  const auto rel = std::filesystem::relative(scenario.file, options_.scenarios_dir);
  run->source_name = scenario.file.parent_path() == options_.scenarios_dir || rel.parent_path().empty()
                         ? scenario.file.stem().string()
                         : scenario.file.string();
  run->source = std::make_unique<Simulator>(scenario);
  run->gains = gains;
  run->outside_proof = outside_proof_fields(gains);
  run->loop = std::make_unique<EncirclementLoop>(gains, LoopSetup{scenario.center_estimate, scenario.target_weights()});
  run_ = std::move(run);
  ++run_id_;
  open_recording();
  step_once();  // every run shows its step 0 at once, playing or not
  refresh_hello();
}

void Session::open_recording() {
  if (options_.record_dir.empty()) return;
  Run& r = *run_;
  std::error_code ec;
  std::filesystem::create_directories(options_.record_dir, ec);
  std::string stamp = log_format::utc_now_iso8601();
  std::replace(stamp.begin(), stamp.end(), ':', '-');
  bool opened = false;
  for (int n = 0; n < 1000 && !opened; ++n) {
    const auto name = r.source_name.substr(r.source_name.find_last_of('/') + 1) + "-" + stamp +
                      (n ? "-" + std::to_string(n) : "") + ".jsonl";
    opened = r.recorder.open(options_.record_dir / name);
    if (!opened && r.recorder.error().find("File exists") == std::string::npos) break;
  }
  if (!opened) {
    r.recording_failed = true;
    emit_event({{"event", "recording"}, {"k", 0}, {"state", "failed"}, {"error", r.recorder.error()}});
    return;
  }
  log_format::Header h;
  h.program = std::string("encircle ") + ENCIRCLE_VERSION;
  h.created = log_format::utc_now_iso8601();
  h.source = {{"kind", "simulator"}, {"scenario", r.scenario.file.string()}, {"seed", r.scenario.noise.seed}};
  h.scenario = r.scenario.document;
  h.gains = r.gains;
  h.estimator = r.scenario.estimator;
  h.targets = r.scenario.targets.size();
  h.dt = r.scenario.dt;
  h.setup = {r.scenario.center_estimate, r.scenario.target_weights()};
  r.recorder.write(log_format::header(h));
}

void Session::step_once() {
  Run& r = *run_;
  if (r.finished) return;
  r.frame = r.source->frame();
  r.result = r.loop->step(r.frame);
  r.source->apply(r.result.commands);
  steps_done_.fetch_add(1);
  dirty_ = true;
  if (r.recorder.is_open() && !r.recorder.write(log_format::frame(r.frame, r.result, r.outside_proof))) {
    r.recording_failed = true;
    emit_event({{"event", "recording"}, {"k", r.result.k}, {"state", "stopped"}, {"error", r.recorder.error()}});
  }
  const std::int64_t length = std::max(r.scenario.steps, r.source->length());
  if (r.result.k + 1 >= length) {
    if (options_.repeat) {
      const Scenario again = r.scenario;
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

void Session::publish_state() {
  const Run& r = *run_;
  protocol::StateView v;
  v.frame = &r.frame;
  v.result = &r.result;
  v.gains = &r.gains;
  v.gains_outside_proof = &r.outside_proof;
  v.started = true;
  v.playing = playing_;
  v.finished = r.finished;
  v.speed = speed_;
  v.length = r.scenario.steps;
  v.server_time_us = wall_us();
  v.recording = r.recorder.is_open()
                    ? json{{"file", r.recorder.path().filename().string()}, {"lines", r.recorder.lines()}}
                    : json(nullptr);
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
  if (run_ && run_->recorder.is_open()) {
    run_->recorder.write(log_format::event(body.value("k", std::int64_t{0}), body.value("event", ""), body));
  }
  {
    std::lock_guard lock(snapshot_mutex_);
    recent_events_.push_back(body);
    if (recent_events_.size() > kRecentEvents) recent_events_.pop_front();
  }
  handlers_.broadcast(std::make_shared<const std::string>(protocol::event(body)));
}

void Session::reply(ClientId to, std::string text) {
  handlers_.reply(to, std::make_shared<const std::string>(std::move(text)));
}

void Session::handle(ClientId from, const protocol::Command& c) {
  using T = protocol::Command::Type;
  switch (c.type) {
    case T::control: handle_control(from, c); break;
    case T::set_gains: handle_set_gains(from, c); break;
    case T::select_source: handle_select_source(from, c); break;
    case T::list: reply(from, protocol::ack(c.id, {{"sources", list_sources()}})); break;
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
      playing_ = false;
      step_once();
      break;
    case A::reset: {
      action = "reset";
      const Scenario s = r.scenario;
      const Gains g = r.gains;  // a reset keeps the gains the person tuned
      begin_run(s, g);
      break;
    }
    case A::speed: action = "speed"; speed_ = c.speed; break;
  }
  const std::int64_t k = run_->result.k;
  json detail = {{"action", action}, {"k", k}, {"play", play_json()}};
  if (c.action == A::speed) detail["speed"] = speed_;
  reply(from, protocol::ack(c.id, detail));
  json ev = {{"event", "control"}, {"action", action}, {"k", k}, {"by", from}, {"play", play_json()}, {"run", run_id_}};
  emit_event(std::move(ev));
  refresh_hello();
  publish_state();
}

void Session::handle_set_gains(ClientId from, const protocol::Command& c) {
  Run& r = *run_;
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
  json changed = json::object();
  for (const auto& [k, v] : c.gains.items()) changed[k] = gains_to_json(next)[k];
  reply(from, protocol::ack(c.id, {{"applied_at_step", applied_at}, {"gains", gains_to_json(next)},
                                   {"problems", problems_json(problems)}}));
  emit_event({{"event", "gains"}, {"k", applied_at}, {"changed", changed}, {"gains", gains_to_json(next)},
              {"problems", problems_json(problems)}, {"by", from}});
  refresh_hello();
  publish_state();
}

void Session::handle_select_source(ClientId from, const protocol::Command& c) {
  const json& s = c.source;
  const std::string kind = s.value("kind", "");
  if (kind != "scenario") {
    reply(from, protocol::error(c.id, "unknown source kind \"" + kind + "\" (available: scenario)"));
    return;
  }
  if (!s.contains("name") || !s["name"].is_string() || !is_plain_name(s["name"])) {
    reply(from, protocol::error(c.id, "a scenario source needs \"name\": a scenario's file name in " +
                                          options_.scenarios_dir.string() + " without .json"));
    return;
  }
  for (const auto& [key, value] : s.items())
    if (key != "kind" && key != "name") {
      reply(from, protocol::error(c.id, "unknown key \"" + key + "\" in source"));
      return;
    }
  const auto path = options_.scenarios_dir / (s["name"].get<std::string>() + ".json");
  if (!std::filesystem::is_regular_file(path)) {
    reply(from, protocol::error(c.id, "no scenario \"" + s["name"].get<std::string>() + "\" in " +
                                          options_.scenarios_dir.string()));
    return;
  }
  Scenario scenario;
  try {
    scenario = load_scenario(path);
  } catch (const json_read::Error& e) {
    reply(from, protocol::error(c.id, e.what()));
    return;
  }
  begin_run(scenario, scenario.gains);
  reply(from, protocol::ack(c.id, {{"source", run_->source_json()}, {"run", run_id_}}));
  emit_event({{"event", "source"}, {"k", 0}, {"source", run_->source_json()}, {"run", run_id_}, {"by", from}});
  publish_state();
}

void Session::thread_main() {
  const auto publish_interval = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(0.1, options_.display_rate_hz)));
  auto next_step = Clock::now();
  auto last_flush = Clock::now();
  publish_state();
  auto next_publish = Clock::now() + publish_interval;
  std::unique_lock lock(inbox_mutex_);
  while (!stopping_) {
    while (!inbox_.empty()) {
      auto [from, cmd] = std::move(inbox_.front());
      inbox_.pop_front();
      lock.unlock();
      handle(from, cmd);
      lock.lock();
    }
    lock.unlock();

    auto now = Clock::now();
    const bool running = playing_ && !run_->finished;
    if (running && speed_ == 0.0) {
      const auto until = now + std::chrono::milliseconds(5);  // as fast as possible, but answer commands
      while (playing_ && !run_->finished && Clock::now() < until) step_once();
      next_step = Clock::now();
    } else if (running && now >= next_step) {
      step_once();
      const auto interval = std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(run_->scenario.dt / speed_));
      next_step += interval;
      if (now - next_step > std::chrono::seconds(1)) next_step = now + interval;  // fell behind: do not sprint
    } else if (!running) {
      next_step = now;
    }
    now = Clock::now();
    // Publish on a fixed grid of display ticks: "an interval after the last publish" would let wake-up
    // jitter accumulate and deliver fewer than display_rate_hz states a second.
    if (dirty_ && now >= next_publish) {
      publish_state();
      next_publish += publish_interval;
      if (next_publish <= now) next_publish = now + publish_interval;
    }
    if (run_->recorder.is_open() && now - last_flush > std::chrono::milliseconds(200)) {
      last_flush = now;
      if (!run_->recorder.flush()) {
        emit_event({{"event", "recording"}, {"k", run_->result.k}, {"state", "stopped"}, {"error", run_->recorder.error()}});
      }
    }

    auto wake_at = now + std::chrono::milliseconds(200);
    if (playing_ && !run_->finished) wake_at = std::min(wake_at, speed_ == 0.0 ? now : next_step);
    if (dirty_) wake_at = std::min(wake_at, next_publish);
    lock.lock();
    if (inbox_.empty() && !stopping_) wake_.wait_until(lock, wake_at);
  }
}

}  // namespace encircle
