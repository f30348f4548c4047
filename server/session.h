#pragma once
// The live session: which source, which gains, running or paused. The loop runs on the session's own thread at
// the source's rate times a speed factor; commands from clients are queued and applied between steps; states
// are serialised once and handed to the network through the handlers, which must never block.
#include "core/encirclement_loop.h"
#include "replay/log_reader.h"
#include "replay/log_store.h"
#include "replay/log_writer.h"
#include "sensors/range_source.h"
#include "sensors/rig.h"
#include "sensors/scenario.h"
#include "server/protocol.h"
#include "server/source_catalog.h"

#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>

namespace encircle {

class RigSource;
using ClientId = std::uint64_t;

using SharedText = std::shared_ptr<const std::string>;

struct SessionOptions {
  std::filesystem::path scenarios_dir = "scenarios";  ///< select_source picks scenarios by name from here
  std::filesystem::path logs_dir = "logs";            ///< ... and logs (replay, recorded input) from here
  std::filesystem::path rigs_dir = "rigs";            ///< ... and rigs (pose streams, cameras: docs/sources.md)
  std::filesystem::path scenario = "scenarios/paper.json";  ///< the first run, unless `log` or `rig` is set
  std::filesystem::path rig;       ///< run on this rig first instead of `scenario`
  std::filesystem::path log;       ///< replay this log first instead of running `scenario`
  double display_rate_hz = 30.0;   ///< states go out at most this often
  double speed = 1.0;              ///< times real time; 0 = as fast as possible
  bool start_playing = true;
  bool repeat = false;             ///< start the run again when it reaches its last step
  std::filesystem::path record_dir;  ///< record every live run here from the start; empty: only on request
  LogQuota log_quota;              ///< how full the logs and recording folders may get
  double recordings_per_minute = 12; ///< new recording files at most this often (a burst of as many at once)
  /// Rigs that listen beyond loopback or send to other machines may be picked by clients (serve
  /// --allow-network-rigs). Without it only `rig`, which the operator named, may reach the network.
  bool allow_network_rigs = false;
};

/// Called on the session thread. Each must hand the text over and return at once.
struct SessionHandlers {
  std::function<void(SharedText)> state;               ///< the newest state; may be coalesced per client
  std::function<void(SharedText)> broadcast;           ///< events: to every client, never dropped
  std::function<void(ClientId, SharedText)> reply;     ///< an ack or error for one client
};

class Session {
 public:
  /// Loads the first scenario or rig (json_read::Error when it is bad, RigError when it cannot start) or the
  /// first log (LogError).
  Session(SessionOptions options, SessionHandlers handlers);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  void start();
  void stop();

  /// Thread-safe. The command is applied on the session thread before the next step.
  void submit(ClientId from, protocol::Command command);

  /// Thread-safe: the hello message for a client that just connected.
  std::string hello(bool can_control, bool needs_token) const;
  /// Thread-safe: the newest state, for a client that just connected.
  SharedText latest_state() const;

  std::int64_t steps_done() const { return steps_done_.load(); }
  /// Thread-safe: a file appeared in one of the session's folders (an upload); the next list shows it.
  void sources_changed() { sources_changed_.store(true); }

  static constexpr std::size_t kMaxPendingCommands = 4096;
  /// Beyond this a client's command is refused at once: more than a full burst of the rate limit (100 units) can
  /// only pile up while the session is slow, and then one client must not hold the queue.
  static constexpr std::size_t kMaxPendingPerClient = 128;
  static constexpr std::chrono::milliseconds kCommandSlice{5};
  static constexpr std::size_t kRecentEvents = 50;

 private:
  struct Run;

  void thread_main();
  void handle(ClientId from, const protocol::Command& c);
  void handle_control(ClientId from, const protocol::Command& c);
  void handle_set_gains(ClientId from, const protocol::Command& c);
  void handle_select_source(ClientId from, const protocol::Command& c);
  void handle_replay_control(ClientId from, const protocol::Command& c);
  /// Starts a live run of `scenario` with `gains`; computes its step 0.
  void begin_run(const Scenario& scenario, const Gains& gains);
  /// Starts a run on a rig; throws RigError (and changes nothing) when its inputs or outputs cannot open.
  /// `reuse`: the source of the run being reset, restarted instead of opened again (its ports stay bound).
  void begin_rig_run(const Rig& rig, const Gains& gains, std::unique_ptr<RigSource> reuse = nullptr);
  /// Starts a replay of `log` (recorded_input false) or a recomputation on its measurements with `gains`.
  void begin_log_run(std::shared_ptr<const LogReader> log, bool recorded_input, const Gains& gains);
  void finish_begin();
  /// One turn of the loop: the replay clock, a rig's wait for step 0, or the steps that are due.
  void advance_run(std::chrono::steady_clock::time_point& next_step);
  /// A run that threw: it stops with an "error" event; the session and every client go on.
  void stop_run_on_failure(const std::string& what);
  void step_once();
  void show_replay_frame(std::size_t index);
  std::filesystem::path recording_dir() const;
  /// Starts recording the current run; returns why it cannot (quota, rate, the folder), empty when it started.
  std::string start_recording();
  /// Ends the recording for `reason` with an event; the loop goes on.
  void stop_recording(const std::string& reason);
  /// Every flush: the recording still reaches its file (not deleted, disk not full) and stays within the quota.
  void check_recording();
  void publish_state();
  void emit_event(nlohmann::json body);
  void reply(ClientId to, std::string text);
  /// `text` with every server folder replaced by its name for clients (without_server_paths: docs/protocol.md).
  std::string without_server_paths(std::string text) const;
  /// Why a client may not start `rig` from `path` (empty: it may): it reaches beyond this machine.
  std::string network_refusal(const Rig& rig, const std::filesystem::path& path) const;
  nlohmann::json play_json() const;
  double silence_wait() const;  ///< how long a step waits for a live source that is not ready [s]
  void refresh_hello();

  SessionOptions options_;
  SessionHandlers handlers_;
  SourceCatalog catalog_;  ///< session thread only
  std::vector<std::pair<std::string, std::string>> public_names_;  ///< server folders and the names clients see

  // Session thread only.
  std::unique_ptr<Run> run_;
  bool playing_ = false;
  bool record_ = false;            ///< record the live and recorded-input runs
  double speed_ = 1.0;
  std::int64_t run_id_ = 0;
  bool dirty_ = false;
  double recording_tokens_ = 1e9;  ///< new recordings allowed now (capped at recordings_per_minute)
  std::chrono::steady_clock::time_point recording_tokens_at_{};
  std::string last_recording_refusal_;
  FolderUsage recording_usage_;    ///< the recording folder when the current recording began

  // Shared with network threads.
  mutable std::mutex inbox_mutex_;
  std::condition_variable wake_;
  std::deque<std::pair<ClientId, protocol::Command>> inbox_;
  std::unordered_map<ClientId, std::size_t> pending_per_client_;
  bool stopping_ = false;

  mutable std::mutex snapshot_mutex_;
  nlohmann::json hello_;          ///< everything of hello except the per-client fields
  SharedText latest_state_;
  std::deque<nlohmann::json> recent_events_;

  std::atomic<std::int64_t> steps_done_{0};
  std::atomic<bool> sources_changed_{false};
  std::thread thread_;
};

}  // namespace encircle
