#include "server/session.h"

#include "foxglove/channels.h"

#include "json/gains_json.h"
#include "json/json_read.h"
#include "sensors/rig_source.h"
#include "server/live_run.h"
#include "server/recorded_input_run.h"
#include "server/replay_run.h"

#include <algorithm>
#include <cstdio>

namespace encircle {

using nlohmann::json;
using Action = protocol::Command::Action;

namespace {

std::int64_t wall_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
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

Recorder::Options recorder_options(const SessionOptions& o) {
  Recorder::Options r;
  r.dir = o.record_dir.empty() ? o.logs_dir : o.record_dir;
  r.folder = o.record_dir.empty() ? "the logs folder" : "the recording folder";
  r.quota = o.log_quota;
  r.files_per_minute = o.recordings_per_minute;
  return r;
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
      recorder_(recorder_options(options_)) {
  pace_.playing = options_.start_playing;
  pace_.speed = options_.speed;
  record_ = !options_.record_dir.empty();
  record_format_ = options_.record_format;
  if (!options_.log.empty()) begin(open({protocol::SourceRef::Kind::log, "", false}, options_.log));
  else if (!options_.rig.empty()) begin(open({protocol::SourceRef::Kind::rig, "", false}, options_.rig));
  else begin(open({protocol::SourceRef::Kind::scenario, "", false}, options_.scenario));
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
  recorder_.close();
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
  return without_server_paths(protocol::hello_for(hello_, can_control, needs_token, recent_events_));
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

void Session::refresh_hello() {
  protocol::HelloView v;
  v.source = &run_->source();
  v.run = run_id_;
  v.gains = &run_->gains();
  v.gains_outside_proof = &run_->gains_outside_proof();
  v.sources = &catalog_.entries();
  v.play = run_->play(pace_, recorder_.is_open());
  v.record_format = record_format_ == RunLog::Format::mcap ? "mcap" : "jsonl";
  json h = protocol::hello(v);
  std::lock_guard lock(snapshot_mutex_);
  hello_ = std::move(h);
}

Run::StepObserver Session::observer() {
  return [this](const Frame& f, const StepResult& r) { on_step(f, r); };
}

std::unique_ptr<Run> Session::open(const protocol::SourceRef& ref, const std::filesystem::path& file) {
  switch (ref.kind) {
    case protocol::SourceRef::Kind::scenario: {
      const Scenario s = load_scenario(file);
      return LiveRun::of_scenario(s, s.gains, observer());
    }
    case protocol::SourceRef::Kind::rig: {
      const Rig rig = load_rig(file);
      return LiveRun::of_rig(rig, rig.gains, observer());
    }
    case protocol::SourceRef::Kind::log: {
      auto log = std::make_shared<const LogReader>(file);
      // Recorded input starts from the gains that were recorded, so that unchanged gains reproduce the run.
      if (ref.recorded_input) return std::make_unique<RecordedInputRun>(log, log->gains_at(log->step_of(0)), observer());
      return std::make_unique<ReplayRun>(log, pace_);
    }
  }
  return nullptr;
}

void Session::begin(std::unique_ptr<Run> run) {
  recorder_.close();
  run_ = std::move(run);
  ++run_id_;
  repeat_due_ = false;
  {
    std::lock_guard lock(snapshot_mutex_);
    latest_images_ = {};  // the last run's cameras are not this one's
  }
  steps_sent_through_ = std::numeric_limits<std::int64_t>::min();
  if (record_ && run_->recording_header()) {
    // Said once, not once per run of a fast --repeat that the quota or the rate keeps from recording.
    const std::string refusal = start_recording();
    if (!refusal.empty() && refusal != last_recording_refusal_) emit_event(protocol::recording_failed(0, refusal));
    last_recording_refusal_ = refusal;
  }
  run_->begin(pace_);
  if (const std::string w = run_->warning(); !w.empty()) emit_event(protocol::warning_event(run_->result().k, w));
  emit_warnings();
  refresh_hello();
  dirty_ = true;
}

void Session::on_step(const Frame& f, const StepResult& r) {
  steps_done_.fetch_add(1);
  if (recorder_.is_open() && !recorder_.frame(f, r, run_->gains_outside_proof())) recording_lost();
}

void Session::on_finished() {
  if (options_.repeat && run_->repeats()) {
    repeat_due_ = true;
    dirty_ = true;
    return;
  }
  run_->end(pace_);
  emit_event(protocol::finished_event(run_->result().k, run_id_));
  refresh_hello();
  dirty_ = true;
}

std::string Session::start_recording() {
  const auto header = run_->recording_header();
  if (!header) return "a replay is a recording already; recording applies to live and recorded-input runs";
  const std::string refusal = recorder_.start(run_->name(), *header, record_format_);
  if (!refusal.empty()) return refusal;
  catalog_.changed();  // the new log is listed from the next hello or list
  sources_dirty_ = true;
  emit_event(protocol::recording_started(run_->result().k, recorder_.file_name()));
  return "";
}

void Session::recording_lost() {
  record_ = false;  // a recording stopped by a rule or an error is not restarted behind the person's back
  emit_event(protocol::recording_stopped(run_->result().k, recorder_.file_name(), recorder_.lines(), recorder_.reason()));
}

void Session::emit_warnings() {
  for (const auto& [k, message] : run_->take_warnings()) emit_event(protocol::warning_event(k, message));
}

void Session::stop_run_on_failure(const std::string& what) {
  std::fprintf(stderr, "encircle: the run on %s stopped: %s\n", run_->name().c_str(), what.c_str());
  // The run is no longer advanced; it shows its last step, finished, until a reset or another source.
  pace_.playing = false;
  failed_ = true;
  emit_event(protocol::error_event(run_->result().k, run_id_,
                                   "the run on " + run_->name() + " stopped: " + what + "; pick a source or reset to go on"));
  refresh_hello();
  dirty_ = true;
}

void Session::take_sources_changed() {
  if (!sources_changed_.exchange(false)) return;
  catalog_.changed();
  sources_dirty_ = true;
}

void Session::announce_sources() {
  // Names (and whether each reads) only: a recording's growing size is not news.
  std::string names;
  for (const json& e : catalog_.entries())
    names += e.value("kind", "") + ":" + e.value("name", "") + (e.contains("error") ? "!" : "") + "\n";
  if (names == announced_sources_) return;
  const bool first = announced_sources_.empty();
  announced_sources_ = std::move(names);
  if (first) return;  // the list every hello already has
  refresh_hello();
  handlers_.broadcast(std::make_shared<const std::string>(protocol::sources_event(catalog_.entries_text())));
}

void Session::publish_state() {
  const Run& r = *run_;
  protocol::StateView v;
  v.run = run_id_;
  v.frame = r.has_step() ? &r.frame() : nullptr;
  v.result = &r.result();
  v.gains = &r.gains();
  v.gains_outside_proof = &r.gains_outside_proof();
  const protocol::PlayView play = r.play(pace_, recorder_.is_open());
  v.playing = play.playing;
  v.speed = play.speed;
  v.finished = r.finished() || failed_;
  v.length = r.length();
  v.server_time_us = wall_us();
  if (recorder_.is_open()) v.recording = protocol::StateView::Recording{recorder_.file_name(), recorder_.lines()};
  r.describe(v);
  if (v.frame) {
    rows_.clear();
    r.rows_since(steps_sent_through_, protocol::kMaxStepsPerState, rows_);
    if (!rows_.empty()) steps_sent_through_ = rows_.back().k;
    v.steps = &rows_;
  }
  auto shared = std::make_shared<const std::string>(protocol::state(v));
  {
    std::lock_guard lock(snapshot_mutex_);
    latest_state_ = shared;
  }
  handlers_.state(shared);
  const bool took_images = v.frame && take_images();
  if (v.frame && handlers_.topics && handlers_.topic_listeners && handlers_.topic_listeners()) {
    auto topics = std::make_shared<TopicFrame>();
    const Frame& f = *v.frame;
    const StepResult& res = r.result();
    topics->time_ns = foxglove::nanoseconds(f.t);
    auto text = [](std::string s) { return std::make_shared<const std::string>(std::move(s)); };
    topics->messages[foxglove::kState] = text(foxglove::state(f, res, log_format::flag_names(res.flags)));
    topics->messages[foxglove::kScene] = text(foxglove::scene(f, res, {r.gains().b}));
    topics->messages[foxglove::kAgents] = text(foxglove::agent_poses(f));
    topics->messages[foxglove::kTargets] = text(foxglove::target_poses(f));
    if (took_images && handlers_.image_listeners && handlers_.image_listeners())
      for (const CameraImage& image : images_)
        topics->messages[foxglove::kImage1 + image.agent] = text(foxglove::compressed_image(image.t, image.agent, image.jpeg));
    handlers_.topics(std::move(topics));
  }
  dirty_ = false;
}

bool Session::take_images() {
  const auto now = Clock::now();
  const bool dashboard = now.time_since_epoch().count() < images_watched_until_.load();
  const bool foxglove = handlers_.image_listeners && handlers_.image_listeners();
  if (!(dashboard || foxglove) || now - images_at_ < std::chrono::milliseconds(1000 / kImagesPerSecond)) return false;
  images_at_ = now;
  images_.clear();
  run_->newest_images(images_);  // one JPEG encoding per camera with a new image, on this thread
  std::lock_guard lock(snapshot_mutex_);
  for (const CameraImage& image : images_)
    if (image.agent == 0 || image.agent == 1) latest_images_[static_cast<std::size_t>(image.agent)] = std::make_shared<const CameraImage>(image);
  return !images_.empty();
}

std::shared_ptr<const CameraImage> Session::camera_image(int agent) {
  images_watched_until_.store((Clock::now() + kImageWatch).time_since_epoch().count());
  if (agent != 0 && agent != 1) return nullptr;
  std::lock_guard lock(snapshot_mutex_);
  return latest_images_[static_cast<std::size_t>(agent)];
}

void Session::emit_event(json body) {
  if (recorder_.is_open() && !recorder_.event(body.value("k", std::int64_t{0}), body.value("event", ""), body))
    recording_lost();  // the recorder closed first, so this event of its own is not written again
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
  take_sources_changed();
  switch (c.type) {
    case T::control: handle_control(from, c); break;
    case T::set_gains: handle_set_gains(from, c); break;
    case T::select_source: handle_select_source(from, c); break;
    case T::list: reply(from, protocol::ack_with_json(c.id, "sources", catalog_.entries_text())); break;
    case T::auth: reply(from, protocol::error(c.id, "auth is answered by the connection, not the session")); break;
    case T::history: handle_history(from, c); break;
  }
}

void Session::handle_history(ClientId from, const protocol::Command& c) {
  HistoryJob job;
  job.client = from;
  job.id = c.id;
  job.run = run_id_;
  job.next = c.history_from;
  // "to" left out: up to the step on screen (a replay: its last frame, the whole log).
  const bool replay = std::string_view(run_->mode()) == "replay";
  job.to = replay ? c.history_to : std::min(c.history_to, run_->result().k);
  job.fields = c.history_fields;
  job.deflate = c.history_deflate;
  for (auto& j : history_jobs_)
    if (j.client == from) {
      reply(from, protocol::error(j.id, "history " + j.id.dump() + " was replaced by history " + c.id.dump()));
      j = std::move(job);
      return;
    }
  history_jobs_.push_back(std::move(job));
}

bool Session::serve_history(Clock::time_point until) {
  for (std::size_t i = 0; i < history_jobs_.size() && Clock::now() < until;) {
    HistoryJob& job = history_jobs_[i];
    if (job.run != run_id_) {
      reply(job.client, protocol::error(job.id, "the run changed before this history was sent whole; ask again for run " +
                                                    std::to_string(run_id_)));
      history_jobs_.erase(history_jobs_.begin() + i);
      continue;
    }
    const std::size_t backlog = handlers_.backlog ? handlers_.backlog(job.client) : 0;
    if (backlog == SIZE_MAX) {  // the client is gone
      history_jobs_.erase(history_jobs_.begin() + i);
      continue;
    }
    if (backlog > kHistoryBacklogBytes) {
      ++i;
      continue;
    }
    rows_.clear();
    const auto next = run_->history(job.next, job.to, protocol::kHistoryRowsPerMessage, until, rows_);
    const bool done = !next;
    if (next) job.next = *next;
    auto part = std::make_shared<const std::string>(protocol::history(job.id, job.run, rows_, job.fields, done));
    if (job.deflate && handlers_.reply_deflated) handlers_.reply_deflated(job.client, std::move(part));
    else handlers_.reply(job.client, std::move(part));
    if (done) history_jobs_.erase(history_jobs_.begin() + i);
    else ++i;
  }
  return !history_jobs_.empty();
}

void Session::handle_control(ClientId from, const protocol::Command& c) {
  if (c.action == Action::record) return handle_record(from, c);
  if (failed_ && c.action != Action::reset) {
    reply(from, protocol::error(c.id, "this run stopped on an error; reset or pick a source to go on"));
    return;
  }
  const bool was_finished = run_->finished();
  const Run::Control done = run_->control(c, pace_);
  if (!done.refusal.empty()) {
    reply(from, protocol::error(c.id, done.refusal));
    return;
  }
  if (done.restart) {
    failed_ = false;
    begin(run_->restart(run_->gains(), observer()));  // a reset keeps the gains the person tuned
  }
  emit_warnings();
  if (!was_finished && run_->finished()) on_finished();
  const std::string action = protocol::action_name(c);
  const std::int64_t k = run_->result().k;
  const protocol::PlayView play = run_->play(pace_, recorder_.is_open());
  reply(from, protocol::control_ack(c.id, action, k, play, done.speed, done.position));
  emit_event(protocol::control_event(action, k, from, play, run_id_));
  refresh_hello();
  publish_state();
}

void Session::handle_record(ClientId from, const protocol::Command& c) {
  if (!run_->recording_header()) {
    reply(from, protocol::error(c.id, "a replay is a recording already; recording applies to live and recorded-input runs"));
    return;
  }
  record_ = c.on;
  if (c.on && !c.record_format.empty()) record_format_ = c.record_format == "mcap" ? RunLog::Format::mcap : RunLog::Format::jsonl;
  if (c.on) {
    if (const std::string refusal = start_recording(); !refusal.empty()) {
      record_ = false;
      reply(from, protocol::error(c.id, "cannot record: " + refusal));
      return;
    }
  } else if (recorder_.is_open()) {
    const std::string file = recorder_.file_name();
    recorder_.close();
    emit_event(protocol::recording_stopped(run_->result().k, file, recorder_.lines(), ""));
  }
  const std::string action = protocol::action_name(c);
  const std::int64_t k = run_->result().k;
  const protocol::PlayView play = run_->play(pace_, recorder_.is_open());
  reply(from, protocol::control_ack(c.id, action, k, play, std::nullopt, std::nullopt));
  emit_event(protocol::control_event(action, k, from, play, run_id_));
  refresh_hello();
  publish_state();
}

void Session::handle_set_gains(ClientId from, const protocol::Command& c) {
  if (const std::string refusal = run_->gains_refusal(); !refusal.empty()) {
    reply(from, protocol::error(c.id, refusal));
    return;
  }
  Gains next;
  try {
    next = parse_gains(c.gains, "gains", run_->gains());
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
  run_->set_gains(next);
  const std::int64_t applied_at = run_->result().k + 1;  // the next step computed is the first with these gains
  const json all = gains_to_json(next);
  json changed = json::object();
  for (const auto& [k, v] : c.gains.items()) changed[k] = all[k];
  reply(from, protocol::gains_ack(c.id, applied_at, next, problems));
  emit_event(protocol::gains_event(applied_at, changed, next, problems, from));
  refresh_hello();
  publish_state();
}

void Session::handle_select_source(ClientId from, const protocol::Command& c) {
  const protocol::SourceRef& ref = c.source;
  const SourceCatalog::Pick pick = catalog_.resolve(protocol::kind_name(ref.kind), ref.name);
  if (!pick.error.empty()) {
    reply(from, protocol::error(c.id, pick.error));
    return;
  }
  std::unique_ptr<Run> next;
  try {
    if (ref.kind == protocol::SourceRef::Kind::rig) {
      const std::string refusal = network_refusal(load_rig(pick.file), pick.file);
      if (!refusal.empty()) {
        reply(from, protocol::error(c.id, refusal));
        return;
      }
    }
    next = open(ref, pick.file);
  } catch (const json_read::Error& e) {
    reply(from, protocol::error(c.id, e.what()));
    return;
  } catch (const RigError& e) {
    reply(from, protocol::error(c.id, "rig " + ref.name + ": " + e.what()));
    return;
  } catch (const LogError& e) {
    reply(from, protocol::error(c.id, e.what()));
    return;
  }
  failed_ = false;
  // Recorded input starts paused: it is picked to try other gains on a flight, and its first steps should not run
  // away before they are set.
  if (c.source.kind == protocol::SourceRef::Kind::log && c.source.recorded_input) pace_.playing = false;
  begin(std::move(next));
  reply(from, protocol::source_ack(c.id, run_->source(), run_id_));
  emit_event(protocol::source_event(run_->result().k, run_->source(), run_id_, from));
  publish_state();
}

void Session::thread_main() {
  const auto publish_interval = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / std::max(0.1, options_.display_rate_hz)));
  auto last_flush = Clock::now();
  auto last_sources_check = Clock::now();
  announce_sources();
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

    if (!failed_) {
      try {
        const bool was_finished = run_->finished();
        if (run_->advance(Clock::now(), pace_)) dirty_ = true;
        emit_warnings();
        if (!was_finished && run_->finished()) on_finished();
      } catch (const std::exception& e) {
        stop_run_on_failure(e.what());
      }
    }
    const auto now = Clock::now();
    // Publish on a fixed grid of display ticks: "an interval after the last publish" would let wake-up
    // jitter accumulate and deliver fewer than display_rate_hz states a second.
    if (dirty_ && now >= next_publish) {
      publish_state();
      next_publish += publish_interval;
      if (next_publish <= now) next_publish = now + publish_interval;
      if (repeat_due_) {
        try {
          begin(run_->restart(run_->gains(), observer()));
          emit_event(protocol::reset_event(run_id_, "repeat"));
        } catch (const std::exception& e) {
          stop_run_on_failure(e.what());
        }
      }
    }
    take_sources_changed();
    if (sources_dirty_ || now - last_sources_check > kSourcesCheck) {
      sources_dirty_ = false;
      last_sources_check = now;
      announce_sources();
    }
    // History answers take what is left of a slice after the step, a part per client per turn.
    const bool history_left = !history_jobs_.empty() && serve_history(now + kCommandSlice);
    if (recorder_.is_open() && now - last_flush > std::chrono::milliseconds(200)) {
      last_flush = now;
      // Flushed, still linked into its folder, within the quota and the free space.
      if (!recorder_.check()) recording_lost();
    }

    auto wake_at = now + std::chrono::milliseconds(200);
    if (!failed_) wake_at = std::min(wake_at, run_->wake_at(now, pace_, next_publish));
    if (dirty_) wake_at = std::min(wake_at, next_publish);
    if (history_left) wake_at = std::min(wake_at, Clock::now() + std::chrono::milliseconds(2));
    lock.lock();
    if (inbox_.empty() && !stopping_) wake_.wait_until(lock, wake_at);
  }
}

}  // namespace encircle
