#include "server/foxglove_session.h"

#include "foxglove/channels.h"
#include "server/foxglove_protocol.h"
#include "replay/player_clock.h"

#include <algorithm>
#include <cstdio>

namespace encircle {

namespace fp = foxglove_protocol;
using nlohmann::json;

namespace {
bool is_image(std::uint32_t channel) {
  return channel == fp::channel_id(foxglove::kImage1) || channel == fp::channel_id(foxglove::kImage2);
}
}  // namespace

FoxgloveSession::FoxgloveSession(boost::asio::ip::tcp::socket&& socket, Server::Context& context, ClientId id,
                                 bool can_control, std::string subprotocol)
    : WebSocketSession(std::move(socket), context, id, can_control, std::move(subprotocol)) {}

FoxgloveSession::~FoxgloveSession() {
  if (counted_) --context_.foxglove_clients;
  context_.image_subscriptions -= image_subscriptions_;
}

void FoxgloveSession::on_open() {
  ++context_.foxglove_clients;
  counted_ = true;
  send_server_info();
  send_text(fp::advertise());
}

void FoxgloveSession::send_server_info() {
  const json hello = json::parse(context_.session->hello(can_control_, !context_.options.control_token.empty()), nullptr, false);
  json metadata = {{"program", "encircle " ENCIRCLE_VERSION}};
  std::optional<std::pair<std::uint64_t, std::uint64_t>> playback;
  replay_time_range_.reset();
  if (hello.is_object() && hello.contains("source")) {
    metadata["source"] = hello["source"].value("name", std::string());
    metadata["source_kind"] = hello["source"].value("kind", std::string());
  }
  if (hello.is_object() && hello.contains("play")) {
    const json& play = hello["play"];
    const json range = play.value("time_range", json());
    if (play.value("mode", std::string()) == "replay" && range.is_array() && range.size() == 2 && range[0].is_number() &&
        range[1].is_number()) {
      replay_time_range_ = {range[0].get<double>(), range[1].get<double>()};
      playback = {{foxglove::nanoseconds(replay_time_range_->first), foxglove::nanoseconds(replay_time_range_->second)}};
    }
  }
  metadata["can_control"] = can_control_ ? "true" : "false";
  send_text(fp::server_info("encircle", metadata, std::to_string(context_.started_us), playback));
}

void FoxgloveSession::send_playback_state(const json& play, bool did_seek, const std::string& request_id) {
  if (!play.is_object()) return;
  const auto status = play.value("finished", false) ? fp::PlaybackStatus::ended
                    : play.value("playing", false)  ? fp::PlaybackStatus::playing
                                                    : fp::PlaybackStatus::paused;
  enqueue(std::make_shared<const std::string>(fp::playback_state(status, foxglove::nanoseconds(play.value("t", 0.0)),
                                                                 static_cast<float>(play.value("speed", 1.0)), did_seek,
                                                                 request_id)),
          true);
}

void FoxgloveSession::request_playback(const fp::ClientMessage& m) {
  if (!can_control_)
    return send_text(fp::status(fp::Level::error, "this connection may watch but not control the replay: the server was "
                                                  "started with --control-token; connect with ?token=... in the URL"));
  if (!replay_time_range_)
    return send_text(fp::status(fp::Level::error, "playback control applies to replays; the run on now is not one"));
  if (pending_playback_.size() >= 4)
    return send_text(fp::status(fp::Level::error, "playback control: 4 requests already wait for the loop; this one was ignored"));
  const std::int64_t n = next_command_++;
  std::vector<protocol::Command> commands;
  auto submit = [&](protocol::Command::Action action, const std::string& suffix) -> protocol::Command& {
    protocol::Command& c = commands.emplace_back();
    c.type = protocol::Command::Type::control;
    c.action = action;
    c.id = "foxglove-" + std::to_string(n) + suffix;
    return c;
  };
  if (m.playback.seek_ns) {
    // The client's time is the run's clock; a replay seeks by the time since its first frame.
    submit(protocol::Command::Action::seek, "-seek").seek_time =
        std::max(0.0, static_cast<double>(*m.playback.seek_ns) / 1e9 - replay_time_range_->first);
  }
  const double speed = std::clamp(static_cast<double>(m.playback.speed), PlayerClock::kMinSpeed, PlayerClock::kMaxSpeed);
  if (speed != static_cast<double>(m.playback.speed)) {
    char text[160];
    std::snprintf(text, sizeof text, "a replay plays at %gx to %gx; %gx asked, %gx used", PlayerClock::kMinSpeed,
                  PlayerClock::kMaxSpeed, static_cast<double>(m.playback.speed), speed);
    send_text(fp::status(fp::Level::warning, text));
  }
  submit(protocol::Command::Action::speed, "-speed").speed = speed;
  submit(m.playback.play ? protocol::Command::Action::play : protocol::Command::Action::pause, "");
  pending_playback_[n] = {m.id.value_or(""), m.playback.seek_ns.has_value()};
  for (auto& c : commands) context_.session->submit(id_, std::move(c));
}

json FoxgloveSession::current_gains() const {
  // The newest state holds every gain in force (a few kB read once per request, which is rate-limited).
  const SharedText state = context_.session->latest_state();
  if (!state) return json::object();
  const json j = json::parse(*state, nullptr, false);
  return j.is_object() && j.contains("gains") && j["gains"].is_object() ? j["gains"] : json::object();
}

void FoxgloveSession::on_message(const std::string& data, bool text) {
  fp::ClientMessage m = text ? fp::parse(data) : fp::parse_binary(data);
  const double cost = m.op == fp::ClientMessage::Op::get_parameters ? 5.0 : 1.0;
  if (!take_command_token(cost))
    return send_text(fp::status(fp::Level::error, "rate limit: too many requests a second; this one was ignored"));
  if (!m.error.empty()) return send_text(fp::status(fp::Level::error, m.error));
  using Op = fp::ClientMessage::Op;
  switch (m.op) {
    case Op::subscribe:
      for (const auto& [sub, channel] : m.subscriptions) {
        if (channel < 1 || channel > foxglove::topics().size()) {
          send_text(fp::status(fp::Level::error, "subscribe: no channel " + std::to_string(channel)));
          continue;
        }
        if (subscriptions_.count(sub)) {
          send_text(fp::status(fp::Level::error, "subscribe: subscription id " + std::to_string(sub) + " is in use"));
          continue;
        }
        if (subscriptions_.size() >= fp::kMaxSubscriptions) {
          send_text(fp::status(fp::Level::error, "subscribe: at most 64 subscriptions"));
          break;
        }
        subscriptions_[sub] = channel;
        if (is_image(channel)) ++image_subscriptions_, ++context_.image_subscriptions;
      }
      if (last_frame_) deliver_topics(last_frame_);  // what the newest step shows, at once
      break;
    case Op::unsubscribe:
      for (std::uint32_t sub : m.subscription_ids) {
        const auto it = subscriptions_.find(sub);
        if (it == subscriptions_.end()) continue;
        if (is_image(it->second)) --image_subscriptions_, --context_.image_subscriptions;
        subscriptions_.erase(it);
      }
      break;
    case Op::get_parameters:
      send_text(fp::parameter_values(current_gains(), m.names, m.id));
      break;
    case Op::subscribe_parameters:
      if (m.names.empty()) all_parameters_ = true;
      parameter_subscriptions_.insert(m.names.begin(), m.names.end());
      break;
    case Op::unsubscribe_parameters:
      if (m.names.empty()) {
        all_parameters_ = false;
        parameter_subscriptions_.clear();
      }
      for (const auto& n : m.names) parameter_subscriptions_.erase(n);
      break;
    case Op::set_parameters: {
      if (!can_control_) {
        send_text(fp::status(fp::Level::error, "this connection may watch but not set gains: the server was started with "
                                               "--control-token; connect with ?token=... in the URL"));
        send_text(fp::parameter_values(current_gains(), {}, m.id));
        break;
      }
      if (pending_sets_.size() >= 16) {
        send_text(fp::status(fp::Level::error, "setParameters: 16 requests already wait for the loop; this one was ignored"));
        break;
      }
      // The dashboard's set_gains, checked by the session the same way; the answer comes to on_session_message.
      protocol::Command c;
      c.type = protocol::Command::Type::set_gains;
      c.id = "foxglove-" + std::to_string(next_command_);
      c.gains = m.gains;
      pending_sets_[next_command_++] = m.id;
      context_.session->submit(id_, std::move(c));
      break;
    }
    case Op::playback: request_playback(m); break;
    case Op::ignored: break;
  }
}

void FoxgloveSession::on_session_message(SharedText message) {
  const json m = json::parse(*message, nullptr, false);
  if (!m.is_object()) return;
  const std::string type = m.value("type", std::string());
  if (type == "ack" || type == "error") {
    const json& id = m.contains("id") ? m["id"] : json();
    if (!id.is_string() || id.get_ref<const std::string&>().rfind("foxglove-", 0) != 0) return;
    const std::string& id_text = id.get_ref<const std::string&>();
    const std::int64_t n = std::atoll(id_text.c_str() + 9);
    if (const auto pb = pending_playback_.find(n); pb != pending_playback_.end()) {
      // A playback request is a seek, a speed and a play or pause; the last one's answer says where the replay is.
      if (type == "error") send_text(fp::status(fp::Level::error, "playback control: " + m.value("reason", std::string())));
      if (id_text.find("-", 9) != std::string::npos) return;  // "-seek", "-speed": not the last
      send_playback_state(m.value("play", json()), pb->second.did_seek, pb->second.request_id);
      pending_playback_.erase(pb);
      return;
    }
    const auto it = pending_sets_.find(n);
    if (it == pending_sets_.end()) return;
    const std::optional<std::string> request = it->second;
    pending_sets_.erase(it);
    if (type == "error") {
      send_text(fp::status(fp::Level::error, "setParameters refused: " + m.value("reason", std::string())));
      send_text(fp::parameter_values(current_gains(), {}, request));  // what is still in force
      return;
    }
    for (const auto& p : m.value("problems", json::array()))
      if (p.value("severity", std::string()) == "outside_proof")
        send_text(fp::status(fp::Level::warning, p.value("message", std::string())));
    send_text(fp::parameter_values(m.value("gains", json::object()), {}, request));
    return;
  }
  if (type != "event") return;
  const std::string event = m.value("event", std::string());
  if (event == "source" || event == "reset") send_server_info();  // another run: its playback range, or none
  // A replay moved by someone else (the dashboard, another tool) or reaching its end: the new playback state.
  if (replay_time_range_ && event == "control" && m.value("by", std::uint64_t{0}) != id_)
    send_playback_state(m.value("play", json()), m.value("action", std::string()) == "seek", "");
  if (replay_time_range_ && event == "finished") {
    json play = {{"finished", true}, {"playing", false}, {"speed", 1.0}, {"t", last_frame_ ? last_frame_->time_ns / 1e9 : 0.0}};
    send_playback_state(play, false, "");
  }
  if (event == "gains" && (all_parameters_ || !parameter_subscriptions_.empty())) {
    std::vector<std::string> names;
    const json changed = m.value("changed", json::object());  // held: items() of a temporary would dangle
    for (const auto& [name, v] : changed.items())
      if (all_parameters_ || parameter_subscriptions_.count(name)) names.push_back(name);
    if (!names.empty()) send_text(fp::parameter_values(m.value("gains", json::object()), names, std::nullopt));
  }
  if (std::string status = fp::event_status(m); !status.empty()) send_text(std::move(status));
  // Also a message on /events, at the newest step's time.
  const std::uint64_t at = last_frame_ ? last_frame_->time_ns : 0;
  for (const auto& [sub, channel] : subscriptions_)
    if (channel == fp::channel_id(foxglove::kEvents))
      enqueue(std::make_shared<const std::string>(fp::message_data(sub, at, fp::event_message(m, at / 1e9))), true);
}

void FoxgloveSession::deliver_topics(std::shared_ptr<const TopicFrame> frame) {
  if (!open_) return;
  last_frame_ = frame;
  if (subscriptions_.empty()) return;
  std::vector<Outgoing> messages;
  {
    std::lock_guard lock(frame->framed_mutex);
    if (!frame->time_frame) frame->time_frame = std::make_shared<const std::string>(fp::time(frame->time_ns));
    messages.push_back({frame->time_frame, true});
    for (const auto& [sub, channel] : subscriptions_) {
      const std::size_t topic = channel - 1;
      if (topic >= frame->messages.size() || !frame->messages[topic]) continue;
      SharedText& framed = frame->framed[{sub, channel}];
      if (!framed) framed = std::make_shared<const std::string>(fp::message_data(sub, frame->time_ns, *frame->messages[topic]));
      messages.push_back({framed, true});
    }
  }
  set_latest(std::move(messages));
}

}  // namespace encircle
