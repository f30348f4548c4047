#pragma once
// The WebSocket wire format, in one place: parsing of commands from browsers, serialisation of everything the
// server sends. Versioned; documented message by message in docs/protocol.md.
#include "core/gains.h"
#include "core/types.h"

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>

namespace encircle::protocol {

constexpr int kVersion = 1;
constexpr std::size_t kMaxMessageBytes = 64 * 1024;  ///< larger frames close the connection (1009, too big)

struct Command {
  enum class Type { set_gains, control, select_source, list, auth };
  enum class Action { play, pause, step, reset, speed, seek, loop, record };
  Type type = Type::list;
  nlohmann::json id;          ///< echoed in the ack or error; an integer or a string
  nlohmann::json gains;       ///< set_gains: {name: value}, validated against the current gains by the session
  Action action = Action::play;
  double speed = 1.0;         ///< control speed: factor of real time; 0 means as fast as possible
  std::int64_t seek_step = 0; ///< control seek: to step K ...
  double seek_time = -1.0;    ///< ... or, when >= 0, to this recorded time [s]
  bool on = false;            ///< control loop / record: on or off
  nlohmann::json source;      ///< select_source: {"kind": "scenario", "name": "paper-drift"}
  std::string token;          ///< auth
};

struct Parsed {
  std::optional<Command> command;
  nlohmann::json id;          ///< what could be read of the id, for the error reply (null if none)
  std::string error;          ///< a reason a person can read, when command is empty
};

/// Parses one text message. Never throws.
Parsed parse_command(std::string_view text);

/// What a command costs from its client's budget (ServerOptions::commands_per_second): a control or a gain change
/// 1, a list or an auth 5, a source switch (files read, a log indexed) 10. A message that does not parse costs 1.
double command_cost(const Parsed& parsed);

constexpr double kMinSpeed = 0.05, kMaxSpeed = 1000.0;

// Serialisation. Each returns the message text, ready to share between clients.
std::string ack(const nlohmann::json& id, const nlohmann::json& detail = nlohmann::json::object());
std::string error(const nlohmann::json& id, const std::string& reason);
/// An ack whose one detail `key` is JSON text serialised once elsewhere (the source list), spliced in as it is.
std::string ack_with_json(const nlohmann::json& id, const std::string& key, const std::string& json_text);
std::string event(const nlohmann::json& body);  ///< body has "event" and "k"; "type" is added

/// The parts of hello that describe gains: every field with its help and kind, and the proven ranges.
nlohmann::json gain_catalogue(const Gains& g);

/// One state: the latest step as the dashboard draws it.
struct StateView {
  const Frame* frame = nullptr;  ///< null: no step yet (a live rig waiting for step 0); "k" is then null
  const StepResult* result = nullptr;
  const Gains* gains = nullptr;
  const std::vector<std::string>* gains_outside_proof = nullptr;
  bool playing = false;
  bool finished = false;
  double speed = 1.0;
  std::int64_t length = -1;
  nlohmann::json replay;     ///< null, or {"mode", "log", "position", "frames", "loop"} for log sources
  nlohmann::json recorded;   ///< recorded input: what the recording computed at this frame
  std::int64_t server_time_us = 0;  ///< wall clock when the state was serialised, for delivery latency
  nlohmann::json recording;  ///< null or {"file": ..., "lines": ...}
  nlohmann::json source_status;  ///< null, or what a rig's inputs and outputs counted (RangeSource::status)
  nlohmann::json sensor_faults;  ///< null (replay) or {"range_frozen_steps": n, "range_jump_steps": n} this run
};
std::string state(const StateView& v);

}  // namespace encircle::protocol
