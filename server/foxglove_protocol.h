#pragma once
// The Foxglove WebSocket protocol (subprotocols foxglove.websocket.v1 and foxglove.sdk.v1), as far as encircle
// speaks it: every message it sends built here, every message a client sends read here (docs/foxglove.md).
#include "server/session.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace encircle::foxglove_protocol {

/// The subprotocols accepted, in order of preference when a client offers several.
constexpr const char* kSubprotocols[] = {"foxglove.websocket.v1", "foxglove.sdk.v1"};
/// The one to answer an offer with (a Sec-WebSocket-Protocol header: names separated by commas); empty: none.
std::string choose_subprotocol(std::string_view offered);

/// Channel ids: the topics of foxglove/channels.h, from 1 in their order.
constexpr std::uint32_t channel_id(int topic_index) { return static_cast<std::uint32_t>(topic_index) + 1; }

/// Limits of what a client may ask, decided before it is held.
constexpr std::size_t kMaxSubscriptions = 64;
constexpr std::size_t kMaxParameterNames = 64;

/// `playback`: a replay's first and last time [ns]; then the capability playbackControl is offered with them as
/// dataStartTime and dataEndTime.
std::string server_info(const std::string& name, const nlohmann::json& metadata, const std::string& session_id,
                        std::optional<std::pair<std::uint64_t, std::uint64_t>> playback = std::nullopt);
std::string advertise();
enum class Level { info = 0, warning = 1, error = 2 };
std::string status(Level level, const std::string& message, const std::string& id = "");
/// Gains as parameters: numbers as float64, choices as strings, switches as booleans. `id`: the request's, if any.
std::string parameter_values(const nlohmann::json& gains, const std::vector<std::string>& names,
                             const std::optional<std::string>& id);
/// A session event (docs/protocol.md, "event") as a status message for the tools' problem list: a source switch,
/// a recording started or stopped, a warning, an error, a run finished. Empty for the others.
std::string event_status(const nlohmann::json& event);
/// The same event as a message of /events (schema encircle.Event).
std::string event_message(const nlohmann::json& event, double t);

/// Binary: message data (op 1) for a subscription, and the server's time (op 2).
std::string message_data(std::uint32_t subscription, std::uint64_t time_ns, const std::string& payload);
std::string time(std::uint64_t time_ns);
/// Binary: where a replay is (op 5), in answer to a playback request (its id) or when it changed (no id).
enum class PlaybackStatus : std::uint8_t { playing = 0, paused = 1, buffering = 2, ended = 3 };
std::string playback_state(PlaybackStatus status, std::uint64_t time_ns, float speed, bool did_seek,
                           const std::string& request_id);

/// What a client sent, read and checked; `error` says what was wrong (and then nothing else is set).
struct ClientMessage {
  enum class Op { subscribe, unsubscribe, get_parameters, set_parameters, subscribe_parameters, unsubscribe_parameters,
                  playback, ignored };
  Op op = Op::ignored;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> subscriptions;  ///< subscribe: (subscription id, channel id)
  std::vector<std::uint32_t> subscription_ids;                          ///< unsubscribe
  std::vector<std::string> names;                                       ///< parameter names (empty: all)
  nlohmann::json gains = nlohmann::json::object();                      ///< set_parameters: {name: value}
  std::optional<std::string> id;                                        ///< a parameter or playback request's id
  struct Playback {
    bool play = false;                      ///< play, else pause
    float speed = 1;                        ///< factor of real time, as the client sent it
    std::optional<std::uint64_t> seek_ns;   ///< seek to this time first
  } playback;                                                           ///< playback
  std::string error;
};
/// A text message (JSON).
ClientMessage parse(std::string_view text);
/// A binary message: a playback control request (op 3); other binary ops are refused (no clientPublish or services).
ClientMessage parse_binary(std::string_view data);

}  // namespace encircle::foxglove_protocol
