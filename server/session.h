#pragma once
// The live session: which run (run.h), which gains, playing or paused, recording or not. Its own thread steps the
// run at the source's rate times a speed factor; commands from clients wait in a bounded inbox and are carried out
// between steps; states are serialised once and handed to the network through the handlers, which must never
// block. The messages themselves are built in protocol.h, the recording in replay/recorder.h, the runs in their
// own files.
#include "replay/log_store.h"
#include "replay/recorder.h"
#include "sensors/rig.h"
#include "server/protocol.h"
#include "server/run.h"
#include "server/source_catalog.h"

#include <nlohmann/json.hpp>

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>

namespace encircle {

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
  RunLog::Format record_format = RunLog::Format::jsonl;  ///< what recordings are written as (serve --record-format)
  LogQuota log_quota;              ///< how full the logs and recording folders may get
  double recordings_per_minute = 12; ///< new recording files at most this often (a burst of as many at once)
  /// Rigs that listen beyond loopback or send to other machines may be picked by clients (serve
  /// --allow-network-rigs). Without it only `rig`, which the operator named, may reach the network.
  bool allow_network_rigs = false;
};

/// One step as the Foxglove topics carry it (foxglove/channels.h): its time and each topic's JSON, built once
/// for every Foxglove client.
struct TopicFrame {
  std::uint64_t time_ns = 0;
  /// By foxglove::TopicIndex: kState, kScene, kAgents, kTargets every step; kImage1, kImage2 when a camera rig has a
  /// new image for someone subscribed to it (a few a second); kEvents never (events come as they happen).
  std::array<SharedText, 7> messages;
  /// The framed messages as the connections send them, kept by (subscription id, topic) and built once: clients
  /// that chose the same subscription ids (most do, counting from 0 or 1) share the very bytes. Any thread.
  mutable std::mutex framed_mutex;
  mutable std::map<std::pair<std::uint32_t, std::uint32_t>, SharedText> framed;
  mutable SharedText time_frame;
};

/// Called on the session thread. Each must hand the text over and return at once.
struct SessionHandlers {
  std::function<void(SharedText)> state;               ///< the newest state; may be coalesced per client
  std::function<void(SharedText)> broadcast;           ///< events: to every client, never dropped
  std::function<void(ClientId, SharedText)> reply;     ///< an ack or error for one client
  /// The same, sent as one binary message of the text raw-DEFLATE compressed (protocol::deflate_raw), off the
  /// session thread. Unset: sent as text.
  std::function<void(ClientId, SharedText)> reply_deflated;
  /// Bytes replied to a client and not yet written (SIZE_MAX: gone); long answers (history) wait on it. Unset:
  /// nothing waits.
  std::function<std::size_t(ClientId)> backlog;
  /// The step's topics, to every Foxglove client; built only while topic_listeners() says one is connected.
  std::function<void(std::shared_ptr<const TopicFrame>)> topics;
  std::function<bool()> topic_listeners;
  /// Whether a Foxglove client subscribes to a camera image: images are encoded only then.
  std::function<bool()> image_listeners;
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

  /// Thread-safe: camera `agent`'s (0 or 1) newest image of the current run, JPEG with the markers drawn; null
  /// before there is one. Asking says a dashboard watches: images are encoded (kImagesPerSecond of each camera)
  /// for the next kImageWatch, and not at all while nobody asks and no Foxglove client subscribes.
  std::shared_ptr<const CameraImage> camera_image(int agent);
  static constexpr std::chrono::seconds kImageWatch{3};
  /// Thread-safe: a file appeared in one of the session's folders (an upload); the next list shows it.
  void sources_changed() { sources_changed_.store(true); }

  static constexpr std::size_t kMaxPendingCommands = 4096;
  /// Beyond this a client's command is refused at once: more than a full burst of the rate limit (100 units) can
  /// only pile up while the session is slow, and then one client must not hold the queue.
  static constexpr std::size_t kMaxPendingPerClient = 128;
  static constexpr std::chrono::milliseconds kCommandSlice{5};
  static constexpr std::size_t kRecentEvents = 50;
  static constexpr std::size_t kHistoryBacklogBytes = 1u << 20;
  static constexpr std::chrono::seconds kSourcesCheck{2};

 private:
  using Clock = std::chrono::steady_clock;

  void thread_main();
  void handle(ClientId from, const protocol::Command& c);
  void handle_control(ClientId from, const protocol::Command& c);
  void handle_record(ClientId from, const protocol::Command& c);
  void handle_set_gains(ClientId from, const protocol::Command& c);
  void handle_select_source(ClientId from, const protocol::Command& c);
  void handle_history(ClientId from, const protocol::Command& c);
  /// The next part of each history answer whose client has room for it, until `until`; true while any is left.
  bool serve_history(Clock::time_point until);
  /// The first run, or the run a client picked: throws what loading and opening it throws.
  std::unique_ptr<Run> open(const protocol::SourceRef& ref, const std::filesystem::path& file);
  /// Makes `run` the session's run: closes the recording of the last one, records this one if recording is on,
  /// shows its first step.
  void begin(std::unique_ptr<Run> run);
  /// The run reached its end: again (serve --repeat), or the finished event.
  void on_finished();
  /// A run that threw: it stops with an "error" event; the session and every client go on.
  void stop_run_on_failure(const std::string& what);
  /// Every step a run computes: the count, and the recording.
  void on_step(const Frame& f, const StepResult& r);
  Run::StepObserver observer();
  /// Starts recording the current run; returns why it cannot (quota, rate, the folder, a replay), empty when it did.
  std::string start_recording();
  /// The recording stopped by itself (deleted, disk full, quota): the event with the recorder's reason.
  void recording_lost();
  void emit_warnings();
  void publish_state();
  void emit_event(nlohmann::json body);
  void reply(ClientId to, std::string text);
  /// `text` with every server folder replaced by its name for clients (docs/protocol.md).
  std::string without_server_paths(std::string text) const;
  /// Why a client may not start `rig` from `path` (empty: it may): it reaches beyond this machine.
  std::string network_refusal(const Rig& rig, const std::filesystem::path& path) const;
  void refresh_hello();
  /// An upload said a folder changed (sources_changed): the catalogue looks again, and clients are told.
  void take_sources_changed();
  /// Tells every client when the source list's names changed (checked on a change and every kSourcesCheck).
  void announce_sources();

  SessionOptions options_;
  SessionHandlers handlers_;
  SourceCatalog catalog_;  ///< session thread only
  std::vector<std::pair<std::string, std::string>> public_names_;  ///< server folders and the names clients see

  // Session thread only.
  std::unique_ptr<Run> run_;
  Pace pace_;
  Recorder recorder_;
  bool record_ = false;            ///< record the live and recorded-input runs
  RunLog::Format record_format_;   ///< ... as this (the server's, or the last record command's)
  std::string last_recording_refusal_;
  std::int64_t run_id_ = 0;
  bool failed_ = false;            ///< the run threw: it is stopped until a reset or another source
  bool dirty_ = false;
  /// The run finished and repeats, once a state has shown its last step (at full speed a run can end between two
  /// states, and every state would show step 0 of the next one).
  bool repeat_due_ = false;
  /// The newest step whose row went out in a state ("steps"); the lowest int64 before a run's first state.
  std::int64_t steps_sent_through_ = std::numeric_limits<std::int64_t>::min();
  /// A history answer under way: one per client (a new request replaces the last), sent a part at a time while
  /// the client's backlog is under kHistoryBacklogBytes, so a long answer never piles up in its queue.
  struct HistoryJob {
    ClientId client = 0;
    nlohmann::json id;
    std::int64_t run = 0, next = 0, to = 0;
    std::uint32_t fields = 0;
    bool deflate = false;
  };
  std::vector<HistoryJob> history_jobs_;
  std::vector<StepRow> rows_;  ///< scratch for states and history parts
  static constexpr int kImagesPerSecond = 2;  ///< of each camera, to dashboards and Foxglove clients that watch
  std::vector<CameraImage> images_;           ///< scratch
  Clock::time_point images_at_{};             ///< when images were last taken
  /// Encodes the run's newest camera images when someone watches, at most kImagesPerSecond; true when it did.
  bool take_images();
  std::string announced_sources_;  ///< the names of the list clients were last told of
  bool sources_dirty_ = false;     ///< a recording began: look at the folders again on this turn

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
  std::array<std::shared_ptr<const CameraImage>, 2> latest_images_;  ///< of the current run

  std::atomic<Clock::rep> images_watched_until_{0};  ///< Clock ticks: a dashboard asked for an image

  std::atomic<std::int64_t> steps_done_{0};
  std::atomic<bool> sources_changed_{false};
  std::thread thread_;
};

}  // namespace encircle
