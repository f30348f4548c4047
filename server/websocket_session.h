#pragma once
// One browser on /ws. Sends are queued on the connection's strand with exactly one write in flight:
// states coalesce to the newest (a slow client skips states, never falls behind on them); acks, errors and
// events are never dropped, and a client that lets too many of them pile up, or whose writes stall, is closed.
#include "server/server_context.h"

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <atomic>
#include <deque>

namespace encircle {

/// One WebSocket connection speaking encircle's own protocol (docs/protocol.md); FoxgloveSession speaks the
/// Foxglove protocol over the same queues by overriding the hooks below.
class WebSocketSession : public std::enable_shared_from_this<WebSocketSession> {
 public:
  /// `subprotocol`: the one chosen from the client's offer, echoed in the handshake (empty: none).
  WebSocketSession(boost::asio::ip::tcp::socket&& socket, Server::Context& context, ClientId id, bool can_control,
                   std::string subprotocol = "");
  virtual ~WebSocketSession();

  void run(boost::beast::http::request<boost::beast::http::string_body> request);
  /// Thread-safe. The newest state replaces an unsent older one.
  void send_state(SharedText state);
  /// The same, for a caller already on this connection's executor (the single network thread).
  virtual void deliver_state(SharedText state);
  /// The topics of one step (Foxglove clients); the same rules as a state. Thread-safe.
  void send_topics(std::shared_ptr<const TopicFrame> frame);
  virtual void deliver_topics(std::shared_ptr<const TopicFrame>) {}
  /// Thread-safe. Delivered in order, never dropped (an ack, an error, an event from the session).
  void send(SharedText message);
  /// The same, as one binary message: the text raw-DEFLATE compressed here, on the network thread.
  void send_deflated(SharedText message);

  ClientId id() const { return id_; }
  /// Thread-safe: bytes handed to send() and not yet written (an estimate the session paces long answers by);
  /// SIZE_MAX once the connection is closing or closed.
  std::size_t backlog() const;

 protected:
  struct Outgoing {
    SharedText bytes;
    bool binary = false;
  };
  /// Hooks, all on the connection's executor. Opened: the first messages (own protocol: hello and the state).
  virtual void on_open();
  /// A message from the client.
  virtual void on_message(const std::string& data, bool text);
  /// A message from the session (an ack, an error, an event), in order.
  virtual void on_session_message(SharedText message) { enqueue(std::move(message)); }

  void enqueue(SharedText message, bool binary = false);
  /// The newest of a stream (a state, a step's topics): replaces what of the last one is still unsent.
  void set_latest(std::vector<Outgoing> messages);
  bool take_command_token(double cost);

  Server::Context& context_;
  const ClientId id_;
  bool can_control_;
  bool open_ = false;

 private:
  void on_accept(boost::system::error_code ec);
  void do_read();
  void on_read(boost::system::error_code ec, std::size_t bytes);
  void handle_text(const std::string& text);
  void write_next();
  void on_write(boost::system::error_code ec, std::size_t bytes);
  void close_with(boost::beast::websocket::close_code code, const std::string& reason);
  bool write_stalled() const;
  void drop(const char* why);

  boost::beast::websocket::stream<boost::beast::tcp_stream> ws_;
  std::string subprotocol_;
  boost::beast::flat_buffer buffer_;
  std::deque<Outgoing> queue_;
  std::size_t queued_bytes_ = 0;
  std::atomic<std::size_t> posted_bytes_{0};   ///< in send() and not yet queued
  std::atomic<std::size_t> queued_mirror_{0};  ///< queued_bytes_, for backlog() on other threads
  std::atomic<bool> gone_{false};
  std::deque<Outgoing> latest_;  ///< what of the newest state (or step's topics) is still to be sent
  // The last state taken for this client: a client that joins while a state is being published gets it both as
  // its first state and from the broadcast; held (not just its address) so a new state cannot reuse the address.
  SharedText last_state_;
  SharedText in_flight_;
  bool writing_ = false;
  bool closing_ = false;
  std::string close_reason_;
  boost::beast::websocket::close_code close_code_ = boost::beast::websocket::close_code::normal;
  std::chrono::steady_clock::time_point write_started_{};
  double tokens_;
  std::chrono::steady_clock::time_point tokens_at_;
};

}  // namespace encircle
