#include "server/http_session.h"

#include "server/websocket_session.h"

#include <boost/beast/websocket.hpp>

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
    : stream_(std::move(socket)), context_(context) {}

void HttpSession::run() {
  net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
}

void HttpSession::do_read() {
  parser_.emplace();
  parser_->header_limit(kHeaderLimit);
  parser_->body_limit(kBodyLimit);
  stream_.expires_after(kRequestTimeout);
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
      return send(text_response(http::status::payload_too_large, 11, false, "request too large"));
    return report_failure(ec, "http read");
  }
  auto& req = parser_->get();
  const std::string target(req.target());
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

void HttpSession::upgrade() {
  auto req = parser_->release();
  const std::string origin(req[http::field::origin]);
  if (!origin.empty()) {
    bool allowed = origin == origin_of_host(std::string(req[http::field::host]));
    for (const auto& o : context_.options.allowed_origins) allowed = allowed || origin == o;
    if (!allowed)
      return send(text_response(http::status::forbidden, req.version(), false,
                                "origin " + origin + " may not open the WebSocket (start the server with --allow-origin " +
                                    origin + " to allow it)"));
  }
  bool can_control = context_.options.control_token.empty();
  const std::string target(req.target());
  const std::string token_key = "token=";
  if (const auto q = target.find('?'); q != std::string::npos && !context_.options.control_token.empty()) {
    for (std::size_t at = q + 1; at < target.size();) {
      const std::size_t end = std::min(target.find('&', at), target.size());
      const std::string pair = target.substr(at, end - at);
      if (pair.rfind(token_key, 0) == 0 && pair.substr(token_key.size()) == context_.options.control_token)
        can_control = true;
      at = end + 1;
    }
  }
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
