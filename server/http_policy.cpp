#include "server/http_policy.h"

#include "server/foxglove_protocol.h"

#include <boost/asio/ip/address.hpp>

#include <algorithm>
#include <cctype>
#include <regex>

namespace encircle::http_policy {

namespace http = boost::beast::http;

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

bool is_ip_address(const std::string& name) {
  boost::system::error_code ec;
  boost::asio::ip::make_address(name, ec);
  return !ec;
}

bool is_unspecified(const std::string& address) {
  boost::system::error_code ec;
  const auto a = boost::asio::ip::make_address(address, ec);
  return !ec && a.is_unspecified();
}

/// The form a name is compared in: lower case, an address in its canonical spelling (so "::0001" is "::1").
std::string canonical_name(std::string_view name) {
  std::string n = lower(name);
  if (!n.empty() && n.back() == '.') n.pop_back();
  boost::system::error_code ec;
  const auto a = boost::asio::ip::make_address(n, ec);
  return ec ? n : a.to_string();
}

/// Beast (Boost 1.74) speaks boost::string_view.
std::string_view sv(boost::beast::string_view s) { return {s.data(), s.size()}; }

bool is_port(std::string_view s) {
  return !s.empty() && s.size() <= 5 && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); }) &&
         std::stoi(std::string(s)) <= 65535;
}

}  // namespace

std::string host_name(std::string_view h) {
  if (h.empty() || h.size() > 255) return "";
  std::string_view name;
  if (h.front() == '[') {
    const auto close = h.find(']');
    if (close == std::string_view::npos) return "";
    const std::string_view rest = h.substr(close + 1);
    if (!rest.empty() && !(rest.front() == ':' && is_port(rest.substr(1)))) return "";
    name = h.substr(1, close - 1);
    if (name.empty() || name.find_first_not_of("0123456789abcdefABCDEF:.") != std::string_view::npos) return "";
    return canonical_name(name);
  }
  const auto colon = h.find(':');
  if (colon != std::string_view::npos) {
    if (!is_port(h.substr(colon + 1))) return "";  // also refuses a second colon: IPv6 needs brackets
    name = h.substr(0, colon);
  } else {
    name = h;
  }
  static const std::regex ok("[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?\\.?");
  if (name.empty() || !std::regex_match(name.begin(), name.end(), ok)) return "";
  return canonical_name(name);
}

bool host_allowed(const Policy& p, std::string_view host_header) {
  const std::string name = host_name(host_header);
  if (name.empty()) return false;
  if (name == "localhost" || name == "127.0.0.1" || name == "::1") return true;
  if (name == canonical_name(p.listen_host)) return true;
  for (const auto& allowed : p.allowed_hosts)
    if (name == canonical_name(allowed)) return true;
  return is_unspecified(p.listen_host) && is_ip_address(name);
}

bool origin_allowed(const Policy& p, std::string_view origin, std::string_view host_header) {
  if (origin.empty()) return true;  // not a browser
  if (lower(origin) == "http://" + lower(host_header)) return true;
  return std::find(p.allowed_origins.begin(), p.allowed_origins.end(), origin) != p.allowed_origins.end();
}

std::optional<std::string> percent_decode(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  auto hex = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '%') {
      out += text[i];
      continue;
    }
    if (i + 2 >= text.size()) return std::nullopt;
    const int hi = hex(text[i + 1]), lo = hex(text[i + 2]);
    if (hi < 0 || lo < 0) return std::nullopt;
    const char c = static_cast<char>(hi * 16 + lo);
    if (c == '\0') return std::nullopt;
    out += c;
    i += 2;
  }
  return out;
}

std::optional<std::string> query_value(std::string_view target, std::string_view key) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return std::nullopt;
  const std::string_view query = target.substr(q + 1, target.find('#', q) - q - 1);
  for (std::size_t at = 0; at <= query.size();) {
    const std::size_t end = std::min(query.find('&', at), query.size());
    const std::string_view pair = query.substr(at, end - at);
    const auto eq = pair.find('=');
    if (eq != std::string_view::npos && pair.substr(0, eq) == key) return percent_decode(pair.substr(eq + 1));
    at = end + 1;
  }
  return std::nullopt;
}

bool token_in_query(const Policy& p, std::string_view target) {
  if (p.control_token.empty()) return true;
  const auto token = query_value(target, "token");
  return token && *token == p.control_token;
}

bool is_plain_file_name(std::string_view name) {
  static const std::regex ok("[A-Za-z0-9][A-Za-z0-9._-]{0,199}");
  return std::regex_match(name.begin(), name.end(), ok) && name.find("..") == std::string_view::npos;
}

Verdict check_host(const Policy& p, const RequestHead& head) {
  const std::string_view host = sv(head[http::field::host]);
  if (host.empty()) return {400, "a request needs a Host header"};
  if (host_allowed(p, host)) return {};
  const std::string name = host_name(host);
  return {403, "this server does not answer to the name \"" + std::string(host.substr(0, 100)) + "\"" +
                   (name.empty() ? "" : " (start it with --allow-host " + name + " to allow it)")};
}

bool is_log_file_name(std::string_view name) {
  return is_plain_file_name(name) && ((name.ends_with(".jsonl") && name.size() > 6) || (name.ends_with(".mcap") && name.size() > 5));
}

Verdict check_upload(const Policy& p, const RequestHead& head) {
  const std::string_view target = sv(head.target());
  if (!origin_allowed(p, sv(head[http::field::origin]), sv(head[http::field::host])))
    return {403, "uploads are accepted from the dashboard's own origin only"};
  if (!token_in_query(p, target)) return {403, "this server needs the control token (?token=...) to upload"};
  const auto name = query_value(target, "name");
  if (!name || !is_log_file_name(*name))
    return {400, "name must be a plain file name ending in .jsonl or .mcap (letters, digits, . _ -; at most 200 characters)"};
  if (head.count(http::field::transfer_encoding) || !head.count(http::field::content_length))
    return {411, "an upload declares its Content-Length (no chunked uploads)"};
  return {};
}

Verdict check_upgrade(const Policy& p, const RequestHead& head, std::string& subprotocol) {
  const std::string_view target = sv(head.target());
  subprotocol = foxglove_protocol::choose_subprotocol(sv(head[http::field::sec_websocket_protocol]));
  const bool at_ws = target == "/ws" || target.starts_with("/ws?");
  const bool at_root = target == "/" || target.starts_with("/?");
  if (!at_ws && !(at_root && !subprotocol.empty()))
    return {404, "the WebSocket endpoint is /ws (and / for the Foxglove protocol: offer foxglove.websocket.v1 or foxglove.sdk.v1)"};
  const std::string_view origin = sv(head[http::field::origin]);
  if (!origin_allowed(p, origin, sv(head[http::field::host])))
    return {403, "origin " + std::string(origin.substr(0, 100)) + " may not open the WebSocket (start the server with "
                 "--allow-origin " + std::string(origin.substr(0, 100)) + " to allow it)"};
  return {};
}

Verdict check_log_download(const Policy& p, const RequestHead& head, const std::filesystem::path& logs_dir,
                           std::filesystem::path& file) {
  const std::string_view target = sv(head.target());
  if (!token_in_query(p, target)) return {403, "this server needs the control token (?token=...) to download a log"};
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  constexpr std::string_view prefix = "/api/logs/";
  const auto name = percent_decode(path.substr(std::min(path.size(), prefix.size())));
  if (!path.starts_with(prefix) || !name || !is_log_file_name(*name))
    return {404, "a log is /api/logs/NAME.jsonl or NAME.mcap, NAME a plain file name of the logs folder"};
  std::error_code ec;
  const auto root = std::filesystem::canonical(logs_dir, ec);
  if (ec) return {404, "no logs folder"};
  const auto real = std::filesystem::canonical(root / *name, ec);
  if (ec || !std::filesystem::is_regular_file(real, ec)) return {404, *name + ": no such log"};
  const auto rel = real.lexically_relative(root);
  if (rel.empty() || *rel.begin() == "..") return {404, *name + ": no such log"};  // a link out of the folder
  file = real;
  return {};
}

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
  if (ext == ".jsonl") return "application/x-ndjson";
  if (ext == ".mcap") return "application/x-mcap";
  return "application/octet-stream";
}

std::filesystem::path resolve_static(const std::filesystem::path& web_root, std::string_view target) {
  const std::string_view path = target.substr(0, target.find_first_of("?#"));
  if (path.empty() || path.front() != '/' || path.find_first_of(std::string_view("\0\\%", 3)) != std::string_view::npos)
    return {};
  // Segments, with empty ones dropped; "." and ".." are refused outright rather than resolved (a browser resolves
  // them before it sends a request, so only a hand-made one has them).
  std::vector<std::string_view> segments;
  for (std::size_t at = 1; at <= path.size();) {
    const std::size_t end = std::min(path.find('/', at), path.size());
    const std::string_view s = path.substr(at, end - at);
    if (s == ".." || s == ".") return {};
    if (!s.empty()) segments.push_back(s);
    at = end + 1;
  }
  for (const auto s : segments)
    if (s.front() == '.') return {};  // no dot files or folders
  std::filesystem::path file;
  if (segments.empty()) {
    file = web_root / "index.html";
  } else if (segments.size() >= 3 && segments[0] == "vendor" && (segments[1] == "uplot" || segments[1] == "three")) {
    // The two vendored packages' built files only: uPlot's dist/ and three.js's build/.
    file = web_root / "node_modules" / std::string(segments[1]) / (segments[1] == "uplot" ? "dist" : "build");
    for (std::size_t i = 2; i < segments.size(); ++i) file /= std::string(segments[i]);
  } else if (segments.size() == 1) {
    // The dashboard is index.html and the files beside it; package files and test tools are not part of it.
    const std::string name(segments[0]);
    if (name.starts_with("package")) return {};
    file = web_root / name;
  } else {
    return {};
  }
  const std::string ext = file.extension().string();
  static const char* kServed[] = {".html", ".js", ".mjs", ".css", ".png", ".svg", ".ico", ".map"};
  if (std::none_of(std::begin(kServed), std::end(kServed), [&](const char* e) { return ext == e; })) return {};
  std::error_code ec;
  const auto real = std::filesystem::canonical(file, ec);
  if (ec || !std::filesystem::is_regular_file(real, ec)) return {};
  const auto rel = real.lexically_relative(web_root);
  if (rel.empty() || *rel.begin() == "..") return {};  // a symlink that leads out of web/
  return real;
}

}  // namespace encircle::http_policy
