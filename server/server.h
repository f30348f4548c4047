#pragma once
// HTTP (static files of web/) and WebSocket (/ws) on Boost.Beast, around one live Session.
// Threading: the Session has its own thread; the network runs on `threads` io_context threads; every
// WebSocket connection has its own strand, and only that strand touches its send queue.
#include "server/session.h"

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace encircle {

struct ServerOptions {
  std::string host = "127.0.0.1";           ///< loopback unless the person names another address
  unsigned short port = 8080;               ///< 0 = any free port (start() returns it)
  std::filesystem::path web_root = "web";   ///< static files; node_modules/uplot/dist is served at /vendor/uplot/
  std::string control_token;                ///< empty: every client may command; else only clients that present it
  std::vector<std::string> allowed_origins; ///< besides the server's own origin
  /// Names besides 127.0.0.1, localhost, [::1] and `host` that requests may be addressed to (Host header): any
  /// other name is refused, so a page on a name rebound to this machine cannot reach it.
  std::vector<std::string> allowed_hosts;
  int threads = 1;
  std::size_t max_clients = 2000;
  /// Connections still in HTTP (reading a request, serving a file, receiving an upload): beyond this a new one
  /// is closed at once, so a flood of stalled requests cannot take every descriptor (log files need some too).
  std::size_t max_http_connections = 512;
  std::size_t max_queued_messages = 512;    ///< acks, errors and events waiting for one client
  std::size_t max_queued_bytes = 4u << 20;
  std::chrono::milliseconds write_stall_limit{10000};  ///< a write pending this long closes the client
  std::chrono::seconds idle_timeout{30};    ///< no frames (pongs included) for this long closes the client
  std::chrono::milliseconds request_timeout{15000};  ///< an HTTP request's header must arrive within this (slowloris)
  std::size_t upload_limit_bytes = 64u << 20;  ///< largest log accepted by POST /api/logs
  int send_buffer_bytes = 0;                ///< SO_SNDBUF of each connection; 0 = the system's default
  double commands_per_second = 50.0;        ///< per client, with bursts up to command_burst
  double command_burst = 100.0;
  SessionOptions session;
};

class Server {
 public:
  explicit Server(ServerOptions options);  ///< loads the first scenario; throws json_read::Error when bad
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Binds and starts serving; returns the bound port. Throws std::system_error when it cannot bind.
  unsigned short start();
  void stop();

  Session& session();
  std::size_t client_count() const;

  struct Context;

 private:
  struct Runtime;
  std::shared_ptr<Context> context_;
  std::unique_ptr<Runtime> runtime_;  ///< listener and threads while started
};

}  // namespace encircle
