#include "server/websocket_session.h"

#include <cstdio>

namespace encircle {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using Clock = std::chrono::steady_clock;

WebSocketSession::WebSocketSession(net::ip::tcp::socket&& socket, Server::Context& context, ClientId id, bool can_control,
                                   std::string subprotocol)
    : context_(context), id_(id), can_control_(can_control), ws_(std::move(socket)), subprotocol_(std::move(subprotocol)),
      tokens_(context.options.command_burst), tokens_at_(Clock::now()) {}

WebSocketSession::~WebSocketSession() {
  std::lock_guard lock(context_.clients_mutex);
  context_.clients.erase(id_);
}

void WebSocketSession::run(http::request<http::string_body> request) {
  beast::get_lowest_layer(ws_).expires_never();  // the websocket's own timeouts take over
  websocket::stream_base::timeout timeouts{};
  timeouts.handshake_timeout = std::chrono::seconds(10);
  timeouts.idle_timeout = context_.options.idle_timeout;
  timeouts.keep_alive_pings = true;
  ws_.set_option(timeouts);
  ws_.set_option(websocket::stream_base::decorator([protocol = subprotocol_](websocket::response_type& res) {
    res.set(http::field::server, "encircle");
    if (!protocol.empty()) res.set(http::field::sec_websocket_protocol, protocol);
  }));
  ws_.read_message_max(protocol::kMaxMessageBytes);
  // Beast echoes any close code from 1000 up, but RFC 6455 (7.4) gives no meaning to 5000 and above: such a close
  // fails the connection (TCP closed, nothing echoed). The callback runs before Beast writes its answer.
  ws_.control_callback([this](websocket::frame_type kind, beast::string_view) {
    if (kind == websocket::frame_type::close && ws_.reason().code >= 5000) {
      beast::error_code ignored;
      beast::get_lowest_layer(ws_).socket().shutdown(net::ip::tcp::socket::shutdown_both, ignored);
    }
  });
  ws_.async_accept(request, beast::bind_front_handler(&WebSocketSession::on_accept, shared_from_this()));
}

void WebSocketSession::on_accept(beast::error_code ec) {
  if (ec) return report_failure(ec, "websocket accept");
  open_ = true;
  {
    std::lock_guard lock(context_.clients_mutex);
    context_.clients[id_] = weak_from_this();
  }
  on_open();
  write_next();
  do_read();
}

void WebSocketSession::on_open() {
  const bool needs_token = !context_.options.control_token.empty();
  enqueue(std::make_shared<const std::string>(context_.session->hello(can_control_, needs_token)));
  if (auto s = context_.session->latest_state()) {
    last_state_ = s;
    latest_ = {{std::move(s), false}};
  }
}

void WebSocketSession::on_message(const std::string& data, bool text) {
  if (!text) return enqueue(std::make_shared<const std::string>(protocol::error(nullptr, "binary frames are not accepted; send JSON text")));
  handle_text(data);
}

void WebSocketSession::do_read() {
  ws_.async_read(buffer_, beast::bind_front_handler(&WebSocketSession::on_read, shared_from_this()));
}

void WebSocketSession::on_read(beast::error_code ec, std::size_t) {
  if (ec) {
    open_ = false;
    gone_ = true;
    // message_too_big and invalid UTF-8 are answered by Beast with a close frame and its code (1009, 1007).
    return report_failure(ec, "websocket read");
  }
  on_message(beast::buffers_to_string(buffer_.data()), ws_.got_text());
  buffer_.consume(buffer_.size());
  do_read();
}

bool WebSocketSession::take_command_token(double cost) {
  const auto now = Clock::now();
  const double elapsed = std::chrono::duration<double>(now - tokens_at_).count();
  tokens_at_ = now;
  tokens_ = std::min(context_.options.command_burst, tokens_ + elapsed * context_.options.commands_per_second);
  if (tokens_ < cost) return false;
  tokens_ -= cost;
  return true;
}

void WebSocketSession::handle_text(const std::string& text) {
  auto reply = [&](std::string t) { enqueue(std::make_shared<const std::string>(std::move(t))); };
  protocol::Parsed parsed = protocol::parse_command(text);
  if (!take_command_token(protocol::command_cost(parsed))) {
    char reason[160];
    std::snprintf(reason, sizeof reason,
                  "rate limit: %.0f units a second (a control 1, a list 5, a source switch 10); this one was ignored",
                  context_.options.commands_per_second);
    return reply(protocol::error(parsed.id, reason));
  }
  if (!parsed.command) return reply(protocol::error(parsed.id, parsed.error));
  protocol::Command& c = *parsed.command;
  if (c.type == protocol::Command::Type::auth) {
    const std::string& expected = context_.options.control_token;
    if (expected.empty()) return reply(protocol::auth_ack(c.id));
    if (c.token != expected) return reply(protocol::error(c.id, "wrong control token"));
    can_control_ = true;
    return reply(protocol::auth_ack(c.id));
  }
  if (!can_control_ && c.type != protocol::Command::Type::list && c.type != protocol::Command::Type::history)
    return reply(protocol::error(c.id, "this connection may watch but not command: the server was started with "
                                       "--control-token; send {\"type\": \"auth\", \"id\": 1, \"token\": ...} first"));
  context_.session->submit(id_, std::move(c));
}

void WebSocketSession::send_state(SharedText state) {
  net::post(ws_.get_executor(), [self = shared_from_this(), state = std::move(state)]() mutable {
    self->deliver_state(std::move(state));
  });
}

void WebSocketSession::deliver_state(SharedText state) {
  if (!open_ || state == last_state_) return;
  last_state_ = state;
  set_latest({{std::move(state), false}});
}

void WebSocketSession::send_topics(std::shared_ptr<const TopicFrame> frame) {
  net::post(ws_.get_executor(), [self = shared_from_this(), frame = std::move(frame)]() mutable {
    self->deliver_topics(std::move(frame));
  });
}

bool WebSocketSession::write_stalled() const {
  return writing_ && Clock::now() - write_started_ > context_.options.write_stall_limit;
}

void WebSocketSession::set_latest(std::vector<Outgoing> messages) {
  if (!open_) return;
  if (write_stalled()) return drop("a write made no progress within the stall limit");
  latest_.assign(std::make_move_iterator(messages.begin()), std::make_move_iterator(messages.end()));
  write_next();
}

void WebSocketSession::send(SharedText message) {
  posted_bytes_ += message->size();
  net::post(ws_.get_executor(), [self = shared_from_this(), message = std::move(message)]() mutable {
    self->posted_bytes_ -= message->size();
    if (self->open_ && !self->closing_) self->on_session_message(std::move(message));
  });
}

void WebSocketSession::send_deflated(SharedText message) {
  posted_bytes_ += message->size();
  net::post(ws_.get_executor(), [self = shared_from_this(), message = std::move(message)]() mutable {
    self->posted_bytes_ -= message->size();
    if (!self->open_ || self->closing_) return;
    self->enqueue(std::make_shared<const std::string>(protocol::deflate_raw(*message)), true);
  });
}

std::size_t WebSocketSession::backlog() const {
  if (gone_.load()) return SIZE_MAX;
  return posted_bytes_.load() + queued_mirror_.load();
}

void WebSocketSession::enqueue(SharedText message, bool binary) {
  if (!open_ || closing_) return;
  queued_bytes_ += message->size();
  queued_mirror_ = queued_bytes_;
  queue_.push_back({std::move(message), binary});
  if (queue_.size() > context_.options.max_queued_messages || queued_bytes_ > context_.options.max_queued_bytes) {
    queue_.clear();
    queued_bytes_ = 0;
    queued_mirror_ = 0;
    return close_with(websocket::close_code::policy_error, "too far behind: replies and events piled up unread");
  }
  write_next();
}

void WebSocketSession::write_next() {
  if (writing_ || !open_) return;
  if (closing_) {
    writing_ = true;
    ws_.async_close(websocket::close_reason(close_code_, close_reason_),
                    [self = shared_from_this()](beast::error_code ec) {
                      self->writing_ = false;
                      self->open_ = false;
                      self->gone_ = true;
                      if (ec) report_failure(ec, "websocket close");
                    });
    return;
  }
  bool binary = false;
  if (!queue_.empty()) {
    in_flight_ = std::move(queue_.front().bytes);
    binary = queue_.front().binary;
    queue_.pop_front();
    queued_bytes_ -= in_flight_->size();
    queued_mirror_ = queued_bytes_;
  } else if (!latest_.empty()) {
    in_flight_ = std::move(latest_.front().bytes);
    binary = latest_.front().binary;
    latest_.pop_front();
  } else {
    return;
  }
  ws_.binary(binary);  // no write is in flight: the next message's opcode
  writing_ = true;
  write_started_ = Clock::now();
  ws_.async_write(net::buffer(*in_flight_), beast::bind_front_handler(&WebSocketSession::on_write, shared_from_this()));
}

void WebSocketSession::on_write(beast::error_code ec, std::size_t) {
  writing_ = false;
  in_flight_.reset();
  if (ec) {
    open_ = false;
    gone_ = true;
    return report_failure(ec, "websocket write");
  }
  write_next();
}

void WebSocketSession::close_with(websocket::close_code code, const std::string& reason) {
  if (closing_) return;
  closing_ = true;
  gone_ = true;
  close_code_ = code;
  close_reason_ = reason.substr(0, 120);  // a close reason must fit in a control frame
  latest_.clear();
  write_next();
}

void WebSocketSession::drop(const char* why) {
  std::fprintf(stderr, "encircle: closing client %llu: %s\n", static_cast<unsigned long long>(id_), why);
  open_ = false;
  gone_ = true;
  latest_.clear();
  queue_.clear();
  beast::get_lowest_layer(ws_).close();  // the client is not reading: a close frame would never be sent
}

}  // namespace encircle
