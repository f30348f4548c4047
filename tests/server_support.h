#pragma once
// What the server tests share: a synchronous WebSocket client with timeouts, raw HTTP requests, a fixture that
// starts a Server on loopback port 0, and a folder of logs written by `encircle run`.
#include "replay/log_reader.h"
#include "server/server.h"
#include "test_support.h"

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <filesystem>
#include <fstream>
#include <functional>

namespace encircle::test::server {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using nlohmann::json;
using namespace std::chrono_literals;

void set_timeouts(tcp::socket& s, std::chrono::milliseconds t);

/// A synchronous WebSocket client whose reads give up after a timeout instead of hanging the test. Compiled once,
/// in server_support.cpp: Beast's stream operations cost each test file that instantiated them 45 s to build.
class Client {
 public:
  /// Throws boost::system::system_error when the server refuses the upgrade. `host` is the Host header
  /// (default 127.0.0.1:PORT).
  /// `subprotocols`: a Sec-WebSocket-Protocol offer (e.g. "foxglove.websocket.v1"), none when empty.
  explicit Client(unsigned short port, const std::string& target = "/ws", const std::string& origin = "",
                  bool read_timeouts = true, const std::string& host = "", const std::string& subprotocols = "");

  /// Sends a close frame with `code` (any 16-bit value, valid or not) and waits for the connection to end.
  void close_with(std::uint16_t code);

  /// Next message, or null on timeout or close (error() says which). A binary message is raw DEFLATE of a JSON
  /// text (docs/protocol.md, "Compressed answers"): inflated here, and last_was_binary() says so.
  json read();
  bool last_was_binary() const { return last_binary_; }
  /// Next message as it came (a Foxglove binary frame is not compressed JSON); false on timeout or close.
  bool read_raw(std::string& data, bool& text);
  /// The subprotocol the server chose (Sec-WebSocket-Protocol of its answer).
  std::string subprotocol() const;
  /// Reads until a message satisfies `pred`, giving up after `limit` messages.
  json read_until(const std::function<bool(const json&)>& pred, int limit = 2000);
  json reply_to(int id);
  json next_state();

  void send(const json& j);
  void send_text(const std::string& t);
  void send_binary(const std::string& t);

  beast::error_code error() const { return ec_; }
  websocket::close_reason close_reason() const;

 private:
  net::io_context ioc_;
  websocket::stream<tcp::socket> ws_{ioc_};
  websocket::response_type response_;
  beast::error_code ec_;
  bool last_binary_ = false;
};

/// Picks log `name` of the logs folder as the source (`mode` "replay" or "recorded_input"); the reply (an ack with
/// the new run, or an error).
json select_log(Client& c, int id, const std::string& name, const std::string& mode);

struct HttpResult { int status; std::string content_type, body; };

HttpResult http_get(unsigned short port, const std::string& target, http::verb verb = http::verb::get);
HttpResult http_post(unsigned short port, const std::string& target, const std::string& body);
/// Reads one response from `s` (its head and a Content-Length body) within the socket's timeouts; status 0 when
/// none came whole.
HttpResult read_raw_response(tcp::socket& s);
/// Sends `bytes` as they are (for requests no HTTP library would write) and reads the first response.
HttpResult raw_http(unsigned short port, const std::string& bytes, std::chrono::milliseconds wait = 3s);
/// A folder of logs written by `encircle run`: good.jsonl (400 steps), and notalog.jsonl.
std::filesystem::path make_logs(const std::string& tag);

}  // namespace encircle::test::server

namespace encircle {

/// Starts a Server on loopback port 0 with the paper's scenario at 10x, repeating; stops it after the test.
class ServerTest : public ::testing::Test {
 protected:
  ServerOptions options() {
    ServerOptions o;
    o.host = "127.0.0.1";
    o.port = 0;
    o.web_root = test::source_dir() + "/web";
    o.session.scenarios_dir = test::source_dir() + "/scenarios";
    o.session.scenario = test::source_dir() + "/scenarios/paper.json";
    o.session.speed = 10.0;  // 100 steps a second
    o.session.repeat = true;
    return o;
  }
  /// options() with the logs folder `dir` (from make_logs): replay, recorded input, uploads, downloads.
  ServerOptions options_with_logs(const std::filesystem::path& dir) {
    ServerOptions o = options();
    o.session.logs_dir = dir;
    return o;
  }
  unsigned short start(ServerOptions o) {
    server_ = std::make_unique<Server>(std::move(o));
    return server_->start();
  }
  void TearDown() override {
    if (server_) server_->stop();
  }
  std::unique_ptr<Server> server_;
};

}  // namespace encircle
