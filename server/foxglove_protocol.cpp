#include "server/foxglove_protocol.h"

#include "foxglove/channels.h"
#include "server/protocol.h"

#include <cmath>
#include <cstring>

namespace encircle::foxglove_protocol {

using nlohmann::json;

namespace {

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

void u32(std::string& o, std::uint32_t v) { for (int i = 0; i < 4; ++i) o += static_cast<char>(v >> (8 * i)); }
void u64(std::string& o, std::uint64_t v) { for (int i = 0; i < 8; ++i) o += static_cast<char>(v >> (8 * i)); }

bool read_u32(const json& j, std::uint32_t& out) {
  if (!j.is_number_unsigned() && !(j.is_number_integer() && j.get<std::int64_t>() >= 0)) return false;
  const auto v = j.get<std::uint64_t>();
  if (v > 0xFFFFFFFFu) return false;
  out = static_cast<std::uint32_t>(v);
  return true;
}

ClientMessage failed(std::string why) {
  ClientMessage m;
  m.error = std::move(why);
  return m;
}

/// "parameterNames": a list of strings, at most kMaxParameterNames.
bool read_names(const json& j, ClientMessage& m) {
  if (!j.contains("parameterNames")) return true;
  const json& names = j["parameterNames"];
  if (!names.is_array() || names.size() > kMaxParameterNames) return false;
  for (const json& n : names) {
    if (!n.is_string() || n.get_ref<const std::string&>().size() > 64) return false;
    m.names.push_back(n);
  }
  return true;
}

bool read_id(const json& j, ClientMessage& m) {
  if (!j.contains("id")) return true;
  if (!j["id"].is_string() || j["id"].get_ref<const std::string&>().size() > 64) return false;
  m.id = j["id"].get<std::string>();
  return true;
}

}  // namespace

std::string choose_subprotocol(std::string_view offered) {
  std::vector<std::string_view> names;
  while (!offered.empty()) {
    const auto comma = offered.find(',');
    std::string_view name = offered.substr(0, comma);
    while (!name.empty() && (name.front() == ' ' || name.front() == '\t')) name.remove_prefix(1);
    while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.remove_suffix(1);
    names.push_back(name);
    if (comma == std::string_view::npos) break;
    offered.remove_prefix(comma + 1);
  }
  for (const char* mine : kSubprotocols)
    for (std::string_view n : names)
      if (n == mine) return mine;
  return "";
}

std::string server_info(const std::string& name, const json& metadata, const std::string& session_id,
                        std::optional<std::pair<std::uint64_t, std::uint64_t>> playback) {
  json j = {{"op", "serverInfo"}, {"name", name}, {"capabilities", {"parameters", "parametersSubscribe", "time"}},
            {"metadata", metadata}, {"sessionId", session_id}};
  if (playback) {
    // Times as {sec, nsec}: nanoseconds beyond 2^53 would not survive a JSON number.
    auto stamp = [](std::uint64_t ns) { return json{{"sec", ns / 1'000'000'000u}, {"nsec", ns % 1'000'000'000u}}; };
    j["capabilities"].push_back("playbackControl");
    j["dataStartTime"] = stamp(playback->first);
    j["dataEndTime"] = stamp(playback->second);
  }
  return dump(j);
}

std::string advertise() {
  json channels = json::array();
  const auto& topics = foxglove::topics();
  for (std::size_t i = 0; i < topics.size(); ++i)
    channels.push_back({{"id", channel_id(static_cast<int>(i))}, {"topic", topics[i].name}, {"encoding", "json"},
                        {"schemaName", topics[i].schema_name}, {"schema", topics[i].schema}, {"schemaEncoding", "jsonschema"}});
  return dump({{"op", "advertise"}, {"channels", channels}});
}

std::string status(Level level, const std::string& message, const std::string& id) {
  json j = {{"op", "status"}, {"level", static_cast<int>(level)}, {"message", message}};
  if (!id.empty()) j["id"] = id;
  return dump(j);
}

std::string parameter_values(const json& gains, const std::vector<std::string>& names, const std::optional<std::string>& id) {
  json parameters = json::array();
  for (const auto& [name, value] : gains.items()) {
    if (!names.empty() && std::find(names.begin(), names.end(), name) == names.end()) continue;
    json p = {{"name", name}, {"value", value}};
    if (value.is_number()) p["type"] = "float64";
    parameters.push_back(std::move(p));
  }
  json j = {{"op", "parameterValues"}, {"parameters", parameters}};
  if (id) j["id"] = *id;
  return dump(j);
}

std::string event_status(const json& e) {
  const std::string kind = e.value("event", std::string());
  auto text = [&](const char* key) { return e.contains(key) && e[key].is_string() ? e[key].get<std::string>() : std::string(); };
  if (kind == "source" && e.contains("source") && e["source"].is_object())
    return status(Level::info, "source: " + e["source"].value("name", std::string()) + " (" + e["source"].value("kind", std::string()) +
                                   "), run " + std::to_string(e.value("run", 0)), "source");
  if (kind == "recording") {
    const std::string state = text("state");
    return status(state == "failed" ? Level::error : Level::info,
                  "recording " + state + (state == "failed" ? ": " + text("reason") : ": " + text("file")), "recording");
  }
  if (kind == "warning") return status(Level::warning, text("message"), "warning");
  if (kind == "error") return status(Level::error, text("message"), "error");
  if (kind == "finished") return status(Level::info, "the run finished at step " + std::to_string(e.value("k", 0)), "run");
  if (kind == "reset") return status(Level::info, "the run was reset: " + text("reason"), "run");
  return "";
}

std::string event_message(const json& e, double t) {
  json detail = e;
  detail.erase("type");
  return dump(foxglove::event(e.value("k", std::int64_t{0}), t, e.value("event", std::string("event")), detail));
}

std::string message_data(std::uint32_t subscription, std::uint64_t time_ns, const std::string& payload) {
  std::string out;
  out.reserve(13 + payload.size());
  out += '\x01';
  u32(out, subscription);
  u64(out, time_ns);
  out += payload;
  return out;
}

std::string time(std::uint64_t time_ns) {
  std::string out(1, '\x02');
  u64(out, time_ns);
  return out;
}

std::string playback_state(PlaybackStatus status, std::uint64_t time_ns, float speed, bool did_seek,
                           const std::string& request_id) {
  std::string out(1, '\x05');
  out += static_cast<char>(status);
  u64(out, time_ns);
  std::uint32_t speed_bits = 0;
  std::memcpy(&speed_bits, &speed, 4);
  u32(out, speed_bits);
  out += static_cast<char>(did_seek ? 1 : 0);
  u32(out, static_cast<std::uint32_t>(request_id.size()));
  out += request_id;
  return out;
}

ClientMessage parse_binary(std::string_view data) {
  if (data.empty()) return failed("an empty binary message");
  const auto op = static_cast<unsigned char>(data[0]);
  if (op != 3)
    return failed("binary op " + std::to_string(op) + " is not accepted: this server offers no clientPublish or services");
  // op 3: command (1 byte), speed (f32), had seek (1 byte), seek time (u64), request id length (u32), request id.
  constexpr std::size_t kFixed = 1 + 1 + 4 + 1 + 8 + 4;
  if (data.size() < kFixed) return failed("playback control: " + std::to_string(data.size()) + " bytes, at least 19 expected");
  auto le = [&](std::size_t at, int bytes) {
    std::uint64_t v = 0;
    for (int i = bytes - 1; i >= 0; --i) v = v << 8 | static_cast<unsigned char>(data[at + i]);
    return v;
  };
  ClientMessage m;
  const auto command = static_cast<unsigned char>(data[1]);
  if (command > 1) return failed("playback control: command " + std::to_string(command) + " (0 play, 1 pause)");
  m.playback.play = command == 0;
  const auto speed_bits = static_cast<std::uint32_t>(le(2, 4));
  std::memcpy(&m.playback.speed, &speed_bits, 4);
  if (!std::isfinite(m.playback.speed) || m.playback.speed <= 0)
    return failed("playback control: speed must be a positive number");
  if (data[6] != 0) m.playback.seek_ns = le(7, 8);
  const std::uint64_t id_length = le(15, 4);
  if (id_length > 64 || id_length != data.size() - kFixed)
    return failed("playback control: request id of " + std::to_string(id_length) + " bytes in a message with " +
                  std::to_string(data.size() - kFixed) + " after the fixed part (at most 64)");
  m.id = std::string(data.substr(kFixed));
  m.op = ClientMessage::Op::playback;
  return m;
}

ClientMessage parse(std::string_view text) {
  if (text.size() > protocol::kMaxMessageBytes)
    return failed("message larger than " + std::to_string(protocol::kMaxMessageBytes) + " bytes");
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return failed("not a JSON object");
  if (!j.contains("op") || !j["op"].is_string()) return failed("a message needs \"op\"");
  const std::string op = j["op"];
  ClientMessage m;
  if (op == "subscribe") {
    const json& subs = j.value("subscriptions", json());
    if (!subs.is_array() || subs.empty() || subs.size() > kMaxSubscriptions)
      return failed("subscribe needs \"subscriptions\": 1 to " + std::to_string(kMaxSubscriptions) + " of {id, channelId}");
    for (const json& s : subs) {
      std::uint32_t id = 0, channel = 0;
      if (!s.is_object() || !s.contains("id") || !s.contains("channelId") || !read_u32(s["id"], id) || !read_u32(s["channelId"], channel))
        return failed("subscribe: each subscription is {\"id\": uint32, \"channelId\": uint32}");
      m.subscriptions.emplace_back(id, channel);
    }
    m.op = ClientMessage::Op::subscribe;
  } else if (op == "unsubscribe") {
    const json& ids = j.value("subscriptionIds", json());
    if (!ids.is_array() || ids.size() > kMaxSubscriptions) return failed("unsubscribe needs \"subscriptionIds\": a list of ids");
    for (const json& i : ids) {
      std::uint32_t id = 0;
      if (!read_u32(i, id)) return failed("unsubscribe: subscription ids are uint32");
      m.subscription_ids.push_back(id);
    }
    m.op = ClientMessage::Op::unsubscribe;
  } else if (op == "getParameters" || op == "subscribeParameterUpdates" || op == "unsubscribeParameterUpdates") {
    if (!read_names(j, m)) return failed(op + ": \"parameterNames\" is a list of at most 64 names");
    if (!read_id(j, m)) return failed(op + ": \"id\" is a string of at most 64 characters");
    m.op = op == "getParameters" ? ClientMessage::Op::get_parameters
         : op == "subscribeParameterUpdates" ? ClientMessage::Op::subscribe_parameters
                                             : ClientMessage::Op::unsubscribe_parameters;
  } else if (op == "setParameters") {
    if (!read_id(j, m)) return failed("setParameters: \"id\" is a string of at most 64 characters");
    const json& params = j.value("parameters", json());
    if (!params.is_array() || params.empty() || params.size() > kMaxParameterNames)
      return failed("setParameters needs \"parameters\": 1 to 64 of {name, value}");
    for (const json& p : params) {
      if (!p.is_object() || !p.contains("name") || !p["name"].is_string() || !p.contains("value"))
        return failed("setParameters: each parameter is {\"name\": string, \"value\": ...}; unsetting a gain is not possible");
      const json& v = p["value"];
      if (!v.is_number() && !v.is_boolean() && !v.is_string())
        return failed("setParameters: " + p["name"].get<std::string>().substr(0, 64) + " must be a number, a string or a boolean");
      m.gains[p["name"].get<std::string>()] = v;
    }
    m.op = ClientMessage::Op::set_parameters;
  } else if (op == "subscribeConnectionGraph" || op == "unsubscribeConnectionGraph" || op == "fetchAsset" ||
             op == "advertise" || op == "unadvertise") {
    return failed(op + " is not offered by this server (capabilities: parameters, parametersSubscribe, time)");
  } else {
    return failed("unknown op \"" + op.substr(0, 40) + "\"");
  }
  return m;
}

}  // namespace encircle::foxglove_protocol
