#include "server/http_session.h"

#include "server/websocket_session.h"

#include "replay/log_reader.h"

#include <boost/beast/websocket.hpp>

#include <fcntl.h>
#include <thread>
#include <unistd.h>

namespace encircle {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;

std::string_view content_type(const std::filesystem::path& file) {
  const std::string ext = file.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json") return "application/json";
  if (ext == ".png") return "image/png";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".txt" || ext == ".md") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

std::filesystem::path resolve_static(const std::filesystem::path& web_root, std::string_view target) {
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  if (path.empty() || path.front() != '/' || path.find('\0') != std::string_view::npos ||
      path.find('\\') != std::string_view::npos || path.find('%') != std::string_view::npos)
    return {};
  // Reject any ".." segment outright rather than trusting normalisation.
  for (std::size_t at = 0; at < path.size();) {
    const std::size_t end = std::min(path.find('/', at + 1), path.size());
    if (path.substr(at + 1, end - at - 1) == "..") return {};
    at = end;
  }
  std::filesystem::path file;
  constexpr std::string_view vendor = "/vendor/uplot/";
  if (path == "/") file = web_root / "index.html";
  else if (path.substr(0, vendor.size()) == vendor)
    file = web_root / "node_modules" / "uplot" / "dist" / std::string(path.substr(vendor.size()));
  else if (path.find("/node_modules/") == 0 || path.find("/tests/") == 0 || path.find("/package") == 0)
    return {};  // test tools and package files are not part of the dashboard
  else file = web_root / std::string(path.substr(1));
  std::error_code ec;
  const auto real = std::filesystem::canonical(file, ec);
  if (ec || !std::filesystem::is_regular_file(real, ec)) return {};
  const auto rel = real.lexically_relative(web_root);
  if (rel.empty() || *rel.begin() == "..") return {};  // a symlink that leads out of web/
  return real;
}

HttpSession::HttpSession(net::ip::tcp::socket&& socket, Server::Context& context)
    : stream_(std::move(socket)), context_(context) {
  context_.http_connections.fetch_add(1);
}

HttpSession::~HttpSession() { context_.http_connections.fetch_sub(1); }

void HttpSession::run() {
  net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
}

void HttpSession::do_read() {
  parser_.emplace();
  parser_->header_limit(kHeaderLimit);
  // Beast checks Content-Length against the body limit while it parses the header, before we know the route;
  // on_header sets the route's limit and checks the declared length itself. (Not boost::none: Boost 1.74
  // compares the length with the optional, and an empty optional is less than every length.)
  parser_->body_limit(std::numeric_limits<std::uint64_t>::max());
  stream_.expires_after(context_.options.request_timeout);  // also ends a slowloris that trickles headers
  http::async_read_header(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_header, shared_from_this()));
}

void HttpSession::on_header(beast::error_code ec, std::size_t bytes) {
  if (ec) return on_read(ec, bytes);
  const auto& req = parser_->get();
  const bool upload = req.method() == http::verb::post && req.target().starts_with("/api/logs");
  const std::uint64_t limit = upload ? context_.options.upload_limit_bytes : kBodyLimit;
  if (parser_->content_length() && *parser_->content_length() > limit) return on_read(http::error::body_limit, bytes);
  parser_->body_limit(limit);
  if (upload) stream_.expires_after(std::chrono::seconds(120));  // a large upload on a slow link
  http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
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

std::string origin_of_host(const std::string& host) { return "http://" + host; }

}  // namespace

void HttpSession::on_read(beast::error_code ec, std::size_t) {
  if (ec == http::error::end_of_stream) {
    stream_.socket().shutdown(net::ip::tcp::socket::shutdown_send, ec);
    return;
  }
  if (ec) {
    if (ec == http::error::header_limit || ec == http::error::body_limit)
      return send(text_response(http::status::payload_too_large, 11, false,
                                "request too large (logs up to " + std::to_string(context_.options.upload_limit_bytes) +
                                    " bytes, other requests up to 16 KiB of body and 8 KiB of headers)"));
    return report_failure(ec, "http read");
  }
  auto& req = parser_->get();
  const std::string target(req.target());
  if (req.method() == http::verb::post && target.starts_with("/api/logs")) return upload();
  if (boost::beast::websocket::is_upgrade(req)) {
    if (target != "/ws" && target.rfind("/ws?", 0) != 0)
      return send(text_response(http::status::not_found, req.version(), false, "the WebSocket endpoint is /ws"));
    return upgrade();
  }
  if (req.method() != http::verb::get && req.method() != http::verb::head)
    return send(text_response(http::status::method_not_allowed, req.version(), req.keep_alive(), "only GET and HEAD"));
  const auto file = resolve_static(context_.web_root, target);
  if (file.empty()) return send(text_response(http::status::not_found, req.version(), req.keep_alive(), "not found"));
  http::file_body::value_type body;
  body.open(file.c_str(), beast::file_mode::scan, ec);
  if (ec) return send(text_response(http::status::not_found, req.version(), req.keep_alive(), "not found"));
  const auto size = body.size();
  auto set_headers = [&](auto& res) {
    res.set(http::field::server, "encircle");
    res.set(http::field::content_type, std::string(content_type(file)));
    res.set(http::field::cache_control, "no-cache");
    res.set("X-Content-Type-Options", "nosniff");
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

bool HttpSession::origin_allowed(const std::string& origin, const std::string& host) const {
  if (origin.empty()) return true;  // not a browser
  bool allowed = origin == origin_of_host(host);
  for (const auto& o : context_.options.allowed_origins) allowed = allowed || origin == o;
  return allowed;
}

namespace {

/// The value of `key` in the target's query string, if present.
std::optional<std::string> query_value(const std::string& target, const std::string& key) {
  const auto q = target.find('?');
  if (q == std::string::npos) return std::nullopt;
  for (std::size_t at = q + 1; at < target.size();) {
    const std::size_t end = std::min(target.find('&', at), target.size());
    const std::string pair = target.substr(at, end - at);
    if (pair.rfind(key + "=", 0) == 0) return pair.substr(key.size() + 1);
    at = end + 1;
  }
  return std::nullopt;
}

}  // namespace

bool HttpSession::token_in_query(const std::string& target) const {
  if (context_.options.control_token.empty()) return true;
  const auto token = query_value(target, "token");
  return token && *token == context_.options.control_token;
}

std::pair<int, std::string> store_uploaded_log(const std::filesystem::path& dir, const std::string& name,
                                               const std::string& body) {
  auto fail = [](int status, const std::string& reason) { return std::pair{status, nlohmann::json{{"error", reason}}.dump()}; };
  // The rule select_source applies, so that every log that can be uploaded can also be picked.
  if (!is_plain_file_name(name) || !name.ends_with(".jsonl"))
    return fail(400, "name must be a plain file name ending in .jsonl (letters, digits, . _ -; at most 200 characters)");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const auto final_path = dir / name;
  if (std::filesystem::exists(final_path)) return fail(409, name + " exists already; a log is never overwritten");
  const auto temp = dir / ("." + name + ".upload-" + std::to_string(::getpid()) + "-" +
                           std::to_string(std::hash<std::thread::id>{}(std::this_thread::get_id())));
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return fail(500, "cannot store the upload (" + std::string(std::strerror(errno)) + ")");
  const bool written = ::write(fd, body.data(), body.size()) == static_cast<ssize_t>(body.size());
  const bool closed = ::close(fd) == 0;
  if (!written || !closed) {
    std::filesystem::remove(temp, ec);
    return fail(507, "cannot store the upload (disk full?)");
  }
  try {
    const LogReader reader(temp);
    reader.validate_all();
    // link() refuses an existing name, so two uploads of one name cannot overwrite each other.
    if (::link(temp.c_str(), final_path.c_str()) != 0) {
      std::filesystem::remove(temp, ec);
      return fail(409, name + " exists already; a log is never overwritten");
    }
    std::filesystem::remove(temp, ec);
    nlohmann::json ok = {{"name", name}, {"frames", reader.frame_count()}};
    if (!reader.warning().empty()) ok["warning"] = reader.warning();
    return {201, ok.dump()};
  } catch (const LogError& e) {
    std::filesystem::remove(temp, ec);
    std::string reason = e.what();
    const std::string prefix = temp.string();
    if (reason.rfind(prefix, 0) == 0) reason = name + reason.substr(prefix.size());  // name the file as uploaded
    return fail(400, reason);
  }
}

void HttpSession::upload() {
  auto req = parser_->release();
  const std::string target(req.target());
  if (!origin_allowed(std::string(req[http::field::origin]), std::string(req[http::field::host])))
    return send(text_response(http::status::forbidden, req.version(), false, "uploads are accepted from the dashboard's own origin only"));
  if (!token_in_query(target))
    return send(text_response(http::status::forbidden, req.version(), false, "this server needs the control token (?token=...) to upload"));
  if (context_.uploads_in_progress.fetch_add(1) >= 2) {
    context_.uploads_in_progress.fetch_sub(1);
    return send(text_response(http::status::service_unavailable, req.version(), false, "two uploads are in progress; try again"));
  }
  const std::string name = query_value(target, "name").value_or("");
  // Writing and validating a large log takes a while: do it off the network thread, answer on it.
  std::thread([self = shared_from_this(), name, body = std::move(req.body()), version = req.version()]() mutable {
    auto [status, text] = store_uploaded_log(self->context_.options.session.logs_dir, name, body);
    auto& context = self->context_;
    // Post the answer before saying the upload is done: Server::stop waits for that count, so the context
    // (and the io_context the post goes to) outlives this thread's last use of it.
    net::post(self->stream_.get_executor(), [self, status = status, text = std::move(text), version] {
      http::response<http::string_body> res{static_cast<http::status>(status), version};
      res.set(http::field::server, "encircle");
      res.set(http::field::content_type, "application/json");
      res.keep_alive(false);
      res.body() = text;
      res.prepare_payload();
      self->send(std::move(res));
    });
    self.reset();
    context.uploads_in_progress.fetch_sub(1);
  }).detach();
}

void HttpSession::upgrade() {
  auto req = parser_->release();
  const std::string origin(req[http::field::origin]);
  if (!origin_allowed(origin, std::string(req[http::field::host])))
    return send(text_response(http::status::forbidden, req.version(), false,
                              "origin " + origin + " may not open the WebSocket (start the server with --allow-origin " +
                                  origin + " to allow it)"));
  const std::string target(req.target());
  const bool can_control = token_in_query(target);
  std::size_t count;
  {
    std::lock_guard lock(context_.clients_mutex);
    count = context_.clients.size();
  }
  if (count >= context_.options.max_clients)
    return send(text_response(http::status::service_unavailable, req.version(), false, "too many clients"));
  const ClientId id = context_.next_client.fetch_add(1);
  std::make_shared<WebSocketSession>(stream_.release_socket(), context_, id, can_control)->run(std::move(req));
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
    return;
  }
  do_read();
}

}  // namespace encircle

