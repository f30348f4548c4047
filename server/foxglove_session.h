#pragma once
// One Foxglove (or Lichtblick) client: the Foxglove WebSocket protocol over the queues of WebSocketSession. The
// step's topics go to the channels it subscribed, latest only (a slow client skips steps, never the loop);
// gains are its parameters, set through the session exactly as the dashboard's set_gains.
#include "server/foxglove_protocol.h"
#include "server/websocket_session.h"

#include <map>
#include <optional>
#include <set>

namespace encircle {

class FoxgloveSession : public WebSocketSession {
 public:
  FoxgloveSession(boost::asio::ip::tcp::socket&& socket, Server::Context& context, ClientId id, bool can_control,
                  std::string subprotocol);
  ~FoxgloveSession() override;

  void deliver_state(SharedText) override {}  // the own protocol's states: not for this client
  void deliver_topics(std::shared_ptr<const TopicFrame> frame) override;

 private:
  void on_open() override;
  void on_message(const std::string& data, bool text) override;
  void on_session_message(SharedText message) override;
  void send_text(std::string text) { enqueue(std::make_shared<const std::string>(std::move(text))); }
  nlohmann::json current_gains() const;
  /// serverInfo for the run on now (playbackControl and its time range when it is a replay).
  void send_server_info();
  void request_playback(const foxglove_protocol::ClientMessage& m);
  void send_playback_state(const nlohmann::json& play, bool did_seek, const std::string& request_id);

  std::map<std::uint32_t, std::uint32_t> subscriptions_;  ///< subscription id -> channel id
  std::set<std::string> parameter_subscriptions_;
  bool all_parameters_ = false;                    ///< subscribed with an empty list: every gain
  std::map<std::int64_t, std::optional<std::string>> pending_sets_;  ///< our command id -> the request's id
  struct PendingPlayback {
    std::string request_id;
    bool did_seek = false;
  };
  std::map<std::int64_t, PendingPlayback> pending_playback_;  ///< our command number -> the playback request
  std::optional<std::pair<double, double>> replay_time_range_;  ///< the replay's first and last time [s]; else none
  std::int64_t next_command_ = 1;
  std::shared_ptr<const TopicFrame> last_frame_;
  bool counted_ = false;  ///< in Context::foxglove_clients
  int image_subscriptions_ = 0;  ///< of subscriptions_, those to a camera image (in Context::image_subscriptions)
};

}  // namespace encircle
