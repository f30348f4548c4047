#include "server/http_session.h"

#include "server/foxglove_session.h"
#include "server/websocket_session.h"

#include "json/json_read.h"
#include "replay/log_reader.h"
#include "replay/log_store.h"

#include <boost/beast/websocket.hpp>

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <thread>
#include <unistd.h>

namespace encircle {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using http_policy::Verdict;

HttpSession::HttpSession(net::ip::tcp::socket&& socket, Server::Context& context)
    : stream_(std::move(socket)), context_(context) {
  context_.http_connections.fetch_add(1);
}

HttpSession::~HttpSession() {
  if (!upload_file_.empty()) {
    std::error_code ec;
    std::filesystem::remove(upload_file_, ec);  // a connection that died mid-upload leaves nothing behind
  }
  release_upload_slot();
  context_.http_connections.fetch_sub(1);
}

void HttpSession::release_upload_slot() {
  if (holds_upload_slot_) context_.uploads_in_progress.fetch_sub(1);
  holds_upload_slot_ = false;
}

void HttpSession::run() {
  net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
}

void HttpSession::do_read() {
  parser_.emplace();
  parser_->header_limit(kHeaderLimit);
  // Beast checks Content-Length against the body limit while it parses the header, before we know the route;
  // on_header sets the route's limit. (Not boost::none: Boost 1.74 compares the length with the optional, and an
  // empty optional is less than every length.)
  parser_->body_limit(std::numeric_limits<std::uint64_t>::max());
  stream_.expires_after(context_.options.request_timeout);  // also ends a slowloris that trickles headers
  http::async_read_header(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_header, shared_from_this()));
}

namespace {

http::response<http::string_body> text_response(http::status status, unsigned version, bool keep_alive, std::string body) {
  http::response<http::string_body> res{status, version};
  res.set(http::field::server, "encircle");
  res.set(http::field::content_type, "text/plain; charset=utf-8");
  res.keep_alive(keep_alive);
  res.body() = std::move(body) + "\n";
  res.prepare_payload();
  return res;
}

bool is_parse_error(const beast::error_code& ec) {
  return ec.category() == http::make_error_code(http::error::bad_method).category() && ec != http::error::end_of_stream &&
         ec != http::error::partial_message;
}

}  // namespace

void HttpSession::on_header(beast::error_code ec, std::size_t bytes) {
  if (ec) return on_read(ec, bytes);
  const auto& req = parser_->get();
  version_ = req.version() == 10 ? 10 : 11;
  // The head decides: a name this server does not answer to (DNS rebinding) is refused for every request.
  if (const Verdict v = http_policy::check_host(context_.policy, req)) return refuse(v.status, v.reason);
  const bool upload = req.method() == http::verb::post && req.target().starts_with("/api/logs");
  if (upload) return start_upload();
  if (parser_->content_length() && *parser_->content_length() > kBodyLimit)
    return refuse(413, "request too large (up to 16 KiB of body and 8 KiB of headers; logs go to POST /api/logs)");
  parser_->body_limit(kBodyLimit);
  http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
}

void HttpSession::on_read(beast::error_code ec, std::size_t) {
  if (ec == http::error::end_of_stream) {
    stream_.socket().shutdown(net::ip::tcp::socket::shutdown_send, ec);
    return;
  }
  if (ec) {
    if (ec == http::error::header_limit || ec == http::error::body_limit)
      return refuse(413, "request too large (up to 16 KiB of body and 8 KiB of headers)");
    // A request Beast cannot parse (conflicting or repeated lengths, bare LF, NUL in a header, ...) gets its 400.
    if (is_parse_error(ec)) return refuse(400, "bad request: " + ec.message());
    return report_failure(ec, "http read");
  }
  auto& req = parser_->get();
  const std::string target(req.target());
  if (beast::websocket::is_upgrade(req)) return upgrade();
  if (req.method() != http::verb::get && req.method() != http::verb::head)
    return send(text_response(http::status::method_not_allowed, req.version(), req.keep_alive(), "only GET and HEAD"));
  const std::string route = target.substr(0, target.find('?'));
  if (route == "/api/camera/1.jpg" || route == "/api/camera/2.jpg") {
    // The newest image of a camera (docs/protocol.md, "Camera images"): held by the session, copied here.
    const auto image = context_.session->camera_image(route == "/api/camera/1.jpg" ? 0 : 1);
    if (!image) {
      // Not an error: the first images are encoded once someone asks (and a browser logs every 404 it gets).
      http::response<http::empty_body> none{http::status::no_content, req.version()};
      none.set(http::field::server, "encircle");
      none.set(http::field::cache_control, "no-store");
      none.keep_alive(req.keep_alive());
      return send(std::move(none));
    }
    http::response<http::string_body> res{http::status::ok, req.version()};
    res.set(http::field::server, "encircle");
    res.set(http::field::content_type, "image/jpeg");
    res.set(http::field::cache_control, "no-store");
    res.set("X-Content-Type-Options", "nosniff");
    res.set("X-Encircle-Time", json_read::format_number(image->t));
    res.keep_alive(req.keep_alive());
    if (req.method() != http::verb::head) res.body() = image->jpeg;
    res.prepare_payload();
    if (req.method() == http::verb::head) res.content_length(image->jpeg.size());
    return send(std::move(res));
  }
  std::filesystem::path file;
  const bool log_download = target.starts_with("/api/logs/");
  if (log_download) {
    if (const Verdict v = http_policy::check_log_download(context_.policy, req, context_.options.session.logs_dir, file))
      return send(text_response(static_cast<http::status>(v.status), req.version(), req.keep_alive(), v.reason));
  } else {
    file = http_policy::resolve_static(context_.web_root, target);
  }
  if (file.empty()) return send(text_response(http::status::not_found, req.version(), req.keep_alive(), "not found"));
  http::file_body::value_type body;
  body.open(file.c_str(), beast::file_mode::scan, ec);
  if (ec) return send(text_response(http::status::not_found, req.version(), req.keep_alive(), "not found"));
  const auto size = body.size();
  auto set_headers = [&](auto& res) {
    res.set(http::field::server, "encircle");
    res.set(http::field::content_type, std::string(http_policy::content_type(file)));
    res.set(http::field::cache_control, "no-cache");
    res.set("X-Content-Type-Options", "nosniff");
    if (log_download) res.set(http::field::content_disposition, "attachment; filename=\"" + file.filename().string() + "\"");
    res.content_length(size);
    res.keep_alive(req.keep_alive());
  };
  if (req.method() == http::verb::head) {
    http::response<http::empty_body> res{http::status::ok, req.version()};
    set_headers(res);
    return send(std::move(res));
  }
  http::response<http::file_body> res{std::piecewise_construct, std::make_tuple(std::move(body)),
                                      std::make_tuple(http::status::ok, req.version())};
  set_headers(res);
  send(std::move(res));
}

void HttpSession::start_upload() {
  const auto& req = parser_->get();
  if (const Verdict v = http_policy::check_upload(context_.policy, req)) return refuse(v.status, v.reason);
  const std::uint64_t length = *parser_->content_length();
  if (length > context_.options.upload_limit_bytes)
    return refuse(413, "a log upload is at most " + byte_text(context_.options.upload_limit_bytes) + "; this one is " +
                           byte_text(length));
  upload_name_ = *http_policy::query_value(std::string(req.target()), "name");
  const auto& dir = context_.options.session.logs_dir;
  std::error_code exists_ec;
  if (std::filesystem::exists(dir / upload_name_, exists_ec))
    return refuse(409, upload_name_ + " exists already; a log is never overwritten");
  if (context_.uploads_in_progress.fetch_add(1) >= kUploadsAtOnce) {
    context_.uploads_in_progress.fetch_sub(1);
    return refuse(503, std::to_string(kUploadsAtOnce) + " uploads are in progress; try again");
  }
  holds_upload_slot_ = true;
  const std::string full = refuse_new_file(measure_folder(dir), context_.options.session.log_quota, length, "the logs folder");
  if (!full.empty()) return refuse(507, "cannot store the upload: " + full);
  // The body streams into a temporary file of the logs folder (a dot file, so it is never listed), never into memory.
  std::error_code fs_ec;
  std::filesystem::create_directories(dir, fs_ec);
  static std::atomic<std::uint64_t> serial{0};
  upload_file_ = dir / ("." + upload_name_ + ".upload-" + std::to_string(::getpid()) + "-" + std::to_string(serial.fetch_add(1)));
  upload_parser_.emplace(std::move(*parser_));
  parser_.reset();
  upload_parser_->body_limit(length);
  beast::error_code ec;
  upload_parser_->get().body().open(upload_file_.c_str(), beast::file_mode::write_new, ec);
  if (ec) {
    upload_file_.clear();
    return refuse(500, "cannot store the upload (" + ec.message() + ")");
  }
  stream_.expires_after(std::chrono::seconds(120));  // a large upload on a slow link
  const auto& head = upload_parser_->get();
  if (beast::iequals(head[http::field::expect], "100-continue")) {
    // The client waits for this before it sends the body: everything that could refuse it has been decided.
    auto res = std::make_shared<http::response<http::empty_body>>(http::status::continue_, head.version());
    return http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      if (ec) return report_failure(ec, "http write");
      http::async_read(self->stream_, self->buffer_, *self->upload_parser_,
                       beast::bind_front_handler(&HttpSession::on_upload_read, self));
    });
  }
  http::async_read(stream_, buffer_, *upload_parser_, beast::bind_front_handler(&HttpSession::on_upload_read, shared_from_this()));
}

void HttpSession::on_upload_read(beast::error_code ec, std::size_t) {
  if (ec) {
    if (is_parse_error(ec) || ec == http::error::body_limit) return refuse(400, "bad upload: " + ec.message());
    return report_failure(ec, "http upload");  // the destructor removes the partial file
  }
  upload_parser_->get().body().close();
  const unsigned version = upload_parser_->get().version();
  // Checking a large log takes a while: do it off the network thread, answer on it.
  context_.upload_threads.fetch_add(1);
  std::thread([self = shared_from_this(), name = upload_name_, file = std::exchange(upload_file_, {}), version]() mutable {
    std::pair<int, std::string> answer;
    try {
      answer = store_uploaded_log(self->context_.options.session.logs_dir, name, file);
      if (answer.first == 201) self->context_.session->sources_changed();
    } catch (const std::exception& e) {
      answer = {500, nlohmann::json{{"error", std::string("cannot store the upload: ") + e.what()}}.dump()};
    }
    auto& context = self->context_;
    // Post the answer before saying the thread is done: Server::stop waits for that count, so the context (and the
    // io_context the post goes to) outlives this thread's last use of it.
    net::post(self->stream_.get_executor(), [self, answer = std::move(answer), version] {
      self->release_upload_slot();
      http::response<http::string_body> res{static_cast<http::status>(answer.first), version};
      res.set(http::field::server, "encircle");
      res.set(http::field::content_type, "application/json");
      res.keep_alive(false);
      res.body() = answer.second;
      res.prepare_payload();
      self->send(std::move(res));
    });
    self.reset();
    context.upload_threads.fetch_sub(1);
  }).detach();
}

std::pair<int, std::string> store_uploaded_log(const std::filesystem::path& dir, const std::string& name,
                                               const std::filesystem::path& received) {
  auto fail = [](int status, const std::string& reason) { return std::pair{status, nlohmann::json{{"error", reason}}.dump()}; };
  std::error_code ec;
  const auto final_path = dir / name;
  try {
    const LogReader reader(received);
    reader.validate_all();
    // link() refuses an existing name, so two uploads of one name cannot overwrite each other.
    if (::link(received.c_str(), final_path.c_str()) != 0) {
      const int err = errno;
      std::filesystem::remove(received, ec);
      if (err == EEXIST) return fail(409, name + " exists already; a log is never overwritten");
      return fail(500, "cannot store the upload (" + std::string(std::strerror(err)) + ")");
    }
    std::filesystem::remove(received, ec);
    nlohmann::json ok = {{"name", name}, {"frames", reader.frame_count()}};
    if (!reader.warning().empty()) {
      std::string warning = reader.warning();
      if (warning.rfind(received.string(), 0) == 0) warning = name + warning.substr(received.string().size());
      ok["warning"] = warning;
    }
    return {201, ok.dump()};
  } catch (const LogError& e) {
    std::filesystem::remove(received, ec);
    std::string reason = e.what();
    const std::string prefix = received.string();
    if (reason.rfind(prefix, 0) == 0) reason = name + reason.substr(prefix.size());  // name the file as uploaded
    return fail(400, reason);
  }
}

void HttpSession::upgrade() {
  auto req = parser_->release();
  std::string subprotocol;
  if (const Verdict v = http_policy::check_upgrade(context_.policy, req, subprotocol)) return refuse(v.status, v.reason);
  const bool can_control = http_policy::token_in_query(context_.policy, std::string(req.target()));
  std::size_t count;
  {
    std::lock_guard lock(context_.clients_mutex);
    count = context_.clients.size();
  }
  if (count >= context_.options.max_clients) return refuse(503, "too many clients");
  const ClientId id = context_.next_client.fetch_add(1);
  if (!subprotocol.empty())
    std::make_shared<FoxgloveSession>(stream_.release_socket(), context_, id, can_control, subprotocol)->run(std::move(req));
  else
    std::make_shared<WebSocketSession>(stream_.release_socket(), context_, id, can_control)->run(std::move(req));
}

void HttpSession::refuse(int status, const std::string& reason) {
  linger_after_write_ = true;
  send(text_response(static_cast<http::status>(status), version_, false, reason));
}

void HttpSession::linger() {
  // Bounded in time and bytes: a client that keeps sending is cut off when either runs out.
  if (!drain_) drain_ = std::make_unique<char[]>(16 * 1024);
  stream_.async_read_some(net::buffer(drain_.get(), 16 * 1024), [self = shared_from_this()](beast::error_code ec, std::size_t n) {
    self->drained_ += n;
    if (ec || self->drained_ > self->context_.options.upload_limit_bytes + (1u << 20)) return;
    self->linger();
  });
}

template <class Response>
void HttpSession::send(Response&& response) {
  auto res = std::make_shared<std::decay_t<Response>>(std::forward<Response>(response));
  response_ = res;
  const bool keep_alive = res->keep_alive();
  http::async_write(stream_, *res, beast::bind_front_handler(&HttpSession::on_write, shared_from_this(), keep_alive));
}

void HttpSession::on_write(bool keep_alive, beast::error_code ec, std::size_t) {
  response_.reset();
  if (ec) return report_failure(ec, "http write");
  if (!keep_alive) {
    stream_.socket().shutdown(net::ip::tcp::socket::shutdown_send, ec);
    if (linger_after_write_) {
      stream_.expires_after(kLingerTime);
      linger();
    }
    return;
  }
  do_read();
}

}  // namespace encircle
