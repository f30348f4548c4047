#pragma once
// The WebSocket wire format, in one place: parsing of commands from browsers, and every message the server sends
// (hello, state, ack, error, event), built here from plain views of what the session holds. Versioned;
// documented message by message in docs/protocol.md.
#include "core/gains.h"
#include "core/types.h"
#include "server/step_history.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace encircle::protocol {

constexpr int kVersion = 1;
constexpr std::size_t kMaxMessageBytes = 64 * 1024;  ///< larger frames close the connection (1009, too big)

/// A source a client picks by name from the server's folders (select_source).
struct SourceRef {
  enum class Kind { scenario, rig, log };
  Kind kind = Kind::scenario;
  std::string name;                 ///< a file name in the kind's folder (scenarios and rigs without .json)
  bool recorded_input = false;      ///< log: feed its measurements to the loop again, instead of a replay
};
const char* kind_name(SourceRef::Kind k);

/// The series of a history answer and of a state's "steps", as bits (docs/protocol.md, "history").
enum SeriesField : std::uint32_t {
  kSeriesT = 1u << 0,
  kSeriesAsError = 1u << 1,
  kSeriesAgentErrors = 1u << 2,
  kSeriesRadius = 1u << 3,
  kSeriesRadiusRequirement = 1u << 4,
  kSeriesClearance = 1u << 5,
  kSeriesCenterError = 1u << 6,
  kSeriesEstimateDifference = 1u << 7,
  kSeriesFlags = 1u << 8,
  kSeriesAll = (1u << 9) - 1,
};

struct Command {
  enum class Type { set_gains, control, select_source, list, auth, history };
  enum class Action { play, pause, step, reset, speed, seek, loop, record };
  Type type = Type::list;
  nlohmann::json id;          ///< echoed in the ack or error; an integer or a string
  nlohmann::json gains;       ///< set_gains: {name: value}, validated against the current gains by the session
  Action action = Action::play;
  double speed = 1.0;         ///< control speed: factor of real time; 0 means as fast as possible
  std::int64_t seek_step = 0; ///< control seek: to step K ...
  double seek_time = -1.0;    ///< ... or, when >= 0, to this recorded time [s]
  bool on = false;            ///< control loop / record: on or off
  std::string record_format;  ///< control record: "jsonl" or "mcap"; empty: the server's (serve --record-format)
  SourceRef source;           ///< select_source
  std::string token;          ///< auth
  std::int64_t history_from = 0;  ///< history: steps from ...
  std::int64_t history_to = std::numeric_limits<std::int64_t>::max();  ///< ... to (inclusive); max: the newest
  std::uint32_t history_fields = kSeriesAll;  ///< history: which series (SeriesField bits)
  bool history_deflate = false;  ///< history: each part as a binary message, raw DEFLATE ("compression": "deflate")
};

struct Parsed {
  std::optional<Command> command;
  nlohmann::json id;          ///< what could be read of the id, for the error reply (null if none)
  std::string error;          ///< a reason a person can read, when command is empty
};

/// Parses one text message, keys and types included (unknown keys are errors). Never throws.
Parsed parse_command(std::string_view text);

/// What a command costs from its client's budget (ServerOptions::commands_per_second): a control or a gain change
/// 1, a list, an auth or a history 5, a source switch (files read, a log indexed) 10. A message that does not
/// parse costs 1.
double command_cost(const Parsed& parsed);

/// The name of a control action in acks and events: "play", "speed", "loop on", "record stop", ...
std::string action_name(const Command& c);

constexpr double kMinSpeed = 0.05, kMaxSpeed = 1000.0;

// ---- plain views of what the session holds, for the messages below ----

/// What is running, for hello, acks and events ("source").
struct SourceInfo {
  SourceRef::Kind kind = SourceRef::Kind::scenario;
  std::string name, description, detail;
  std::size_t targets = 0;
  double dt = 0.1;
  std::int64_t steps = -1;          ///< scenario, rig: steps (-1: no end); log: frames
  std::string rig_type;             ///< rig: "pose_stream" or "camera"
  bool cameras = false;             ///< scenario, rig: it has cameras, whose images GET /api/camera/N.jpg serves
  unsigned short listen_port = 0;   ///< rig: where poses are received, when it receives them
  bool recorded_input = false;      ///< log: recomputed rather than replayed
  nlohmann::json recorded_source;   ///< log: the header's source
  std::string created;              ///< log: when it was recorded
  std::string warning;              ///< log: its last line was cut off
};

/// The play state ("play" of hello, acks and control events).
struct PlayView {
  bool playing = false;
  double speed = 1.0;
  bool finished = false;
  const char* mode = "live";        ///< "live", "recorded_input" or "replay"
  bool recording = false;
  std::optional<bool> loop;         ///< replays only
  double t = 0;                     ///< the time of the step on screen [s]
  /// Replays only: the first and the last frame's time [s] (what a player's seek bar spans).
  std::optional<std::pair<double, double>> time_range;
};

struct HelloView {
  const nlohmann::json* source = nullptr;
  std::int64_t run = 0;
  const Gains* gains = nullptr;
  const std::vector<std::string>* gains_outside_proof = nullptr;
  const nlohmann::json* sources = nullptr;  ///< the source catalogue's entries
  PlayView play;
  const char* record_format = "jsonl";      ///< what the record action writes unless told: "jsonl" or "mcap"
};

/// One state: the latest step as the dashboard draws it.
struct StateView {
  struct Replay {
    const char* mode = "replay";   ///< or "recorded_input"
    std::string log;
    std::size_t frames = 0, position = 0;
    std::int64_t first_k = 0, last_k = 0;
    std::optional<bool> loop;      ///< replays only
  };
  struct Recording { std::string file; std::uint64_t lines = 0; };
  struct Recorded { Vec3 center_estimate = Vec3::Zero(); double radius = 0, as_error_norm = 0, estimate_difference = 0; };
  struct Faults { std::int64_t frozen_steps = 0, jump_steps = 0, off_track_steps = 0; };

  std::int64_t run = 0;
  const Frame* frame = nullptr;  ///< null: no step yet (a live rig waiting for step 0); "k" is then null
  const StepResult* result = nullptr;
  const Gains* gains = nullptr;
  const std::vector<std::string>* gains_outside_proof = nullptr;
  bool playing = false;
  bool finished = false;
  double speed = 1.0;
  std::int64_t length = -1;
  std::int64_t server_time_us = 0;   ///< wall clock when the state was serialised, for delivery latency
  std::optional<Replay> replay;      ///< log sources
  std::optional<Recording> recording;
  nlohmann::json source_status;      ///< null, or what a rig's inputs and outputs counted (RangeSource::status)
  std::optional<Faults> sensor_faults;  ///< computed runs: steps this run with a frozen, jumping or off-track range
  std::optional<Recorded> recorded;  ///< recorded input: what the recording computed at this frame
  const std::vector<StepRow>* steps = nullptr;  ///< every step since the previous state, newest last
};

/// The parts of hello that describe gains: every field with its help and kind, and the proven ranges.
nlohmann::json gain_catalogue(const Gains& g);
nlohmann::json problems(const std::vector<GainProblem>& problems);
nlohmann::json source(const SourceInfo& s);
nlohmann::json play(const PlayView& p);

// ---- messages. Each returns the text, ready to share between clients, or (events) the body, which the
// session also records and keeps for late clients. ----

/// Everything of hello but what differs per client.
nlohmann::json hello(const HelloView& v);
/// The hello for one client, with the last events (oldest first).
std::string hello_for(const nlohmann::json& hello, bool can_control, bool needs_token, const std::deque<nlohmann::json>& events);
std::string state(const StateView& v);

std::string ack(const nlohmann::json& id, const nlohmann::json& detail = nlohmann::json::object());
std::string error(const nlohmann::json& id, const std::string& reason);
/// An ack whose one detail `key` is JSON text serialised once elsewhere (the source list), spliced in as it is.
std::string ack_with_json(const nlohmann::json& id, const std::string& key, const std::string& json_text);
std::string control_ack(const nlohmann::json& id, const std::string& action, std::int64_t k, const PlayView& play,
                        std::optional<double> speed, std::optional<std::size_t> position);
std::string gains_ack(const nlohmann::json& id, std::int64_t applied_at_step, const Gains& gains,
                      const std::vector<GainProblem>& problems);
std::string source_ack(const nlohmann::json& id, const nlohmann::json& source, std::int64_t run);
std::string auth_ack(const nlohmann::json& id);
/// One part of a history answer: the rows' `fields`, as columns; `done` on the last part.
std::string history(const nlohmann::json& id, std::int64_t run, const std::vector<StepRow>& rows, std::uint32_t fields,
                    bool done);
/// A message as RFC 1951 raw DEFLATE, for a binary WebSocket message (docs/protocol.md, "Compressed answers"):
/// what a browser's DecompressionStream("deflate-raw") reads. Level 1: about a third of the JSON's size at
/// ~80 MB/s, where higher levels save a few per cent more at two to five times the cost.
std::string deflate_raw(std::string_view text);

/// Steps of a history answer's part: at most this many rows each (about 60 bytes a row with every series).
constexpr std::size_t kHistoryRowsPerMessage = 5000;
/// A state carries at most this many rows in "steps" (the newest); a client that sees a gap asks history for it.
constexpr std::size_t kMaxStepsPerState = 1000;

/// {"type": "event", "event": "sources", "sources": [...]}: the source list changed (a recording, an upload, a file
/// put in a folder). Not recorded and not kept for late clients, whose hello has the list.
std::string sources_event(const std::string& entries_text);
/// An event body as text for the wire: "type" added.
std::string event(const nlohmann::json& body);
nlohmann::json control_event(const std::string& action, std::int64_t k, std::uint64_t by, const PlayView& play, std::int64_t run);
nlohmann::json gains_event(std::int64_t k, const nlohmann::json& changed, const Gains& gains,
                           const std::vector<GainProblem>& problems, std::uint64_t by);
nlohmann::json source_event(std::int64_t k, const nlohmann::json& source, std::int64_t run, std::uint64_t by);
nlohmann::json finished_event(std::int64_t k, std::int64_t run);
nlohmann::json reset_event(std::int64_t run, const std::string& reason);
nlohmann::json recording_started(std::int64_t k, const std::string& file);
nlohmann::json recording_stopped(std::int64_t k, const std::string& file, std::uint64_t lines, const std::string& reason);
nlohmann::json recording_failed(std::int64_t k, const std::string& reason);
nlohmann::json warning_event(std::int64_t k, const std::string& message);
nlohmann::json error_event(std::int64_t k, std::int64_t run, const std::string& message);

}  // namespace encircle::protocol
