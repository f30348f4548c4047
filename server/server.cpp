#include "server/server.h"

#include "server/http_session.h"
#include "server/server_context.h"
#include "server/websocket_session.h"

#include <boost/beast/websocket.hpp>

#include <cstdio>
#include <mutex>

namespace encircle {

namespace net = boost::asio;
using tcp = net::ip::tcp;

void report_failure(boost::system::error_code ec, const char* what) {
  namespace websocket = boost::beast::websocket;
  if (ec == net::error::operation_aborted || ec == websocket::error::closed || ec == net::error::eof ||
      ec == net::error::connection_reset || ec == boost::beast::error::timeout || ec == net::error::broken_pipe ||
      ec == net::error::bad_descriptor)
    return;
  // At most kLinesPerSecond lines a second: a flood of bad requests must not also flood the terminal (or a log
  // collector). What was left out is counted in the next line that is written.
  constexpr int kLinesPerSecond = 10;
  static std::mutex mutex;
  static std::chrono::steady_clock::time_point window{};
  static int written = 0;
  static std::uint64_t suppressed = 0;
  std::lock_guard lock(mutex);
  const auto now = std::chrono::steady_clock::now();
  if (now - window >= std::chrono::seconds(1)) {
    window = now;
    written = 0;
  }
  if (written >= kLinesPerSecond) {
    ++suppressed;
    return;
  }
  ++written;
  if (suppressed > 0) {
    std::fprintf(stderr, "encircle: %s: %s (and %llu similar lines left out)\n", what, ec.message().c_str(),
                 static_cast<unsigned long long>(suppressed));
    suppressed = 0;
  } else {
    std::fprintf(stderr, "encircle: %s: %s\n", what, ec.message().c_str());
  }
}

std::vector<std::shared_ptr<WebSocketSession>> Server::Context::snapshot_clients() const {
  std::vector<std::shared_ptr<WebSocketSession>> out;
  std::lock_guard lock(clients_mutex);
  out.reserve(clients.size());
  for (const auto& [id, weak] : clients)
    if (auto s = weak.lock()) out.push_back(std::move(s));
  return out;
}

namespace {

/// The connection `id`, if it is still open. The last reference may go in the caller; the connection's destructor
/// takes the clients' lock, so the reference must outlive the lock, as it does here.
std::shared_ptr<WebSocketSession> client_by_id(const std::weak_ptr<Server::Context>& weak, ClientId id) {
  auto c = weak.lock();
  if (!c) return nullptr;
  std::lock_guard lock(c->clients_mutex);
  if (auto it = c->clients.find(id); it != c->clients.end()) return it->second.lock();
  return nullptr;
}

/// The newest of a stream (a state, a step's topics) to every client. One network thread runs every connection,
/// so one handler can deliver to all of them: a post per client per state (a thousand allocations and queue
/// operations at 30 Hz) is the cost this saves. With more threads, each client's strand gets its own post.
template <class Item>
void to_every_client(const std::weak_ptr<Server::Context>& weak, Item item, void (WebSocketSession::*deliver)(Item),
                     void (WebSocketSession::*post_to)(Item)) {
  auto c = weak.lock();
  if (!c) return;
  if (c->options.threads == 1) {
    net::post(c->ioc, [clients = c->snapshot_clients(), item = std::move(item), deliver] {
      for (const auto& client : clients) ((*client).*deliver)(item);
    });
    return;
  }
  for (auto& client : c->snapshot_clients()) ((*client).*post_to)(item);
}

class Listener : public std::enable_shared_from_this<Listener> {
 public:
  Listener(Server::Context& context, tcp::endpoint endpoint) : context_(context), acceptor_(context.ioc) {
    acceptor_.open(endpoint.protocol());
    acceptor_.set_option(net::socket_base::reuse_address(true));
    acceptor_.bind(endpoint);
    acceptor_.listen(net::socket_base::max_listen_connections);
  }
  unsigned short port() const { return acceptor_.local_endpoint().port(); }
  void run() { accept(); }
  void close() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] {
      boost::system::error_code ec;
      self->acceptor_.close(ec);
    });
  }

 private:
  void accept() {
    // A strand per connection when several threads run the io_context; with one thread the io_context itself
    // already serialises everything, and the state broadcast relies on that (see handlers.state).
    auto executor = context_.options.threads == 1 ? net::any_io_executor(context_.ioc.get_executor())
                                                  : net::any_io_executor(net::make_strand(context_.ioc));
    acceptor_.async_accept(executor, [self = shared_from_this()](boost::system::error_code ec, tcp::socket socket) {
      if (ec) {
        if (ec == net::error::operation_aborted) return;
        report_failure(ec, "accept");
        // Out of descriptors: back off a little instead of spinning.
        auto timer = std::make_shared<net::steady_timer>(self->context_.ioc, std::chrono::milliseconds(50));
        return timer->async_wait([self, timer](boost::system::error_code) { self->accept(); });
      }
      if (self->context_.http_connections.load() >= self->context_.options.max_http_connections) {
        self->refuse(socket);
        return self->accept();
      }
      if (self->context_.options.send_buffer_bytes > 0) {
        boost::system::error_code ignored;
        socket.set_option(net::socket_base::send_buffer_size(self->context_.options.send_buffer_bytes), ignored);
      }
      std::make_shared<HttpSession>(std::move(socket), self->context_)->run();
      self->accept();
    });
  }

  void refuse(tcp::socket& socket) {
    boost::system::error_code ignored;
    socket.close(ignored);
    ++refused_;
    // Said at most once a second: a flood must not also flood the terminal.
    const auto now = std::chrono::steady_clock::now();
    if (now - last_refusal_report_ < std::chrono::seconds(1)) return;
    last_refusal_report_ = now;
    std::fprintf(stderr, "encircle: %zu HTTP connections are open (the limit); %llu new ones refused so far\n",
                 context_.options.max_http_connections, static_cast<unsigned long long>(refused_));
  }

  Server::Context& context_;
  tcp::acceptor acceptor_;
  std::uint64_t refused_ = 0;  // touched by the accept handler only, which never runs twice at once
  std::chrono::steady_clock::time_point last_refusal_report_{};
};

}  // namespace

struct Server::Runtime {
  std::shared_ptr<Listener> listener;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> work;
  std::vector<std::thread> threads;
};

Server::Server(ServerOptions options) : context_(std::make_shared<Context>(std::move(options))) {
  std::error_code ec;
  context_->web_root = std::filesystem::canonical(context_->options.web_root, ec);
  if (ec) context_->web_root = std::filesystem::absolute(context_->options.web_root);
  std::weak_ptr<Context> weak = context_;
  SessionHandlers handlers;
  handlers.state = [weak](SharedText text) {
    to_every_client(weak, std::move(text), &WebSocketSession::deliver_state, &WebSocketSession::send_state);
  };
  handlers.broadcast = [weak](SharedText text) {
    if (auto c = weak.lock())
      for (auto& client : c->snapshot_clients()) client->send(text);
  };
  handlers.reply = [weak](ClientId to, SharedText text) {
    if (auto client = client_by_id(weak, to)) client->send(std::move(text));
  };
  handlers.reply_deflated = [weak](ClientId to, SharedText text) {
    if (auto client = client_by_id(weak, to)) client->send_deflated(std::move(text));
  };
  handlers.topics = [weak](std::shared_ptr<const TopicFrame> frame) {
    to_every_client(weak, std::move(frame), &WebSocketSession::deliver_topics, &WebSocketSession::send_topics);
  };
  handlers.topic_listeners = [weak] {
    auto c = weak.lock();
    return c && c->foxglove_clients.load() > 0;
  };
  handlers.image_listeners = [weak] {
    auto c = weak.lock();
    return c && c->image_subscriptions.load() > 0;
  };
  handlers.backlog = [weak](ClientId of) -> std::size_t {
    auto client = client_by_id(weak, of);
    return client ? client->backlog() : SIZE_MAX;
  };
  context_->session = std::make_unique<Session>(context_->options.session, std::move(handlers));
}

Server::~Server() { stop(); }

unsigned short Server::start() {
  if (runtime_) return runtime_->listener->port();
  auto rt = std::make_unique<Runtime>();
  const auto address = net::ip::make_address(context_->options.host);
  rt->listener = std::make_shared<Listener>(*context_, tcp::endpoint{address, context_->options.port});
  const unsigned short port = rt->listener->port();
  rt->listener->run();
  rt->work.emplace(context_->ioc.get_executor());
  for (int i = 0; i < std::max(1, context_->options.threads); ++i)
    rt->threads.emplace_back([c = context_] {
      // A handler that throws must not end the process: report it and go on serving (Asio's own pattern; the
      // connection whose handler threw is dropped with its shared state).
      for (;;) {
        try {
          c->ioc.run();
          return;
        } catch (const std::exception& e) {
          std::fprintf(stderr, "encircle: a network handler failed unexpectedly: %s\n", e.what());
        }
      }
    });
  context_->session->start();
  runtime_ = std::move(rt);
  return port;
}

void Server::stop() {
  if (!runtime_) return;
  auto rt = std::move(runtime_);
  // Uploads are validated on threads of their own; let them finish (bounded) before the context goes.
  for (int i = 0; i < 300 && context_->upload_threads.load() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  context_->session->stop();
  rt->listener->close();
  rt->work.reset();
  context_->ioc.stop();
  for (auto& t : rt->threads) t.join();
}

Session& Server::session() { return *context_->session; }

std::size_t Server::client_count() const {
  std::lock_guard lock(context_->clients_mutex);
  return context_->clients.size();
}

}  // namespace encircle
