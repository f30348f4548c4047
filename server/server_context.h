#pragma once
// State shared by the listener, HTTP and WebSocket sessions of one Server. Internal to server/.
#include "server/http_policy.h"
#include "server/server.h"

#include <boost/asio.hpp>

#include <atomic>
#include <chrono>
#include <mutex>
#include <unordered_map>

namespace encircle {

class WebSocketSession;

struct Server::Context {
  explicit Context(ServerOptions o)
      : options(std::move(o)),
        policy{options.host, options.allowed_hosts, options.allowed_origins, options.control_token, options.upload_limit_bytes} {}

  // Declaration order is destruction order reversed: the registry must outlive the io_context, whose pending
  // handlers destroy WebSocketSessions that unregister themselves.
  ServerOptions options;
  http_policy::Policy policy;      ///< what a request may do, from the options
  std::filesystem::path web_root;  ///< canonical
  mutable std::mutex clients_mutex;
  std::unordered_map<ClientId, std::weak_ptr<WebSocketSession>> clients;
  std::atomic<ClientId> next_client{1};
  std::atomic<int> uploads_in_progress{0};  ///< uploads being received or checked (HttpSession::kUploadsAtOnce)
  std::atomic<int> upload_threads{0};       ///< threads checking an upload; Server::stop waits for them
  std::atomic<std::size_t> http_connections{0};
  std::atomic<int> foxglove_clients{0};  ///< open Foxglove connections: the session builds topics only while > 0
  std::atomic<int> image_subscriptions{0};  ///< Foxglove subscriptions to a camera image: encoded only while > 0
  /// When the server started [us since the epoch]: the Foxglove serverInfo's sessionId (a restart is a new one).
  const std::int64_t started_us = std::chrono::duration_cast<std::chrono::microseconds>(
      std::chrono::system_clock::now().time_since_epoch()).count();  ///< HttpSessions alive (ServerOptions::max_http_connections)
  boost::asio::io_context ioc;
  std::unique_ptr<Session> session;

  std::vector<std::shared_ptr<WebSocketSession>> snapshot_clients() const;
};

/// Quiet for the errors of a normal close; everything else goes to stderr with what was being done.
void report_failure(boost::system::error_code ec, const char* what);

}  // namespace encircle
