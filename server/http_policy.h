#pragma once
// What an HTTP request may do, decided from its head alone, before any body is read: the names the server answers
// to (DNS rebinding), the origins that may open the WebSocket or upload, the control token, the files of the
// dashboard, the names of uploaded logs. Pure functions of the head and the options (the static file check reads
// the folder); fuzzed by tests/fuzz/fuzz_http.cpp.
#include <boost/beast/http/message.hpp>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace encircle::http_policy {

struct Policy {
  std::string listen_host = "127.0.0.1";      ///< --host: its address is one of the server's names
  std::vector<std::string> allowed_hosts;     ///< --allow-host: further names (a LAN name, a tunnel)
  std::vector<std::string> allowed_origins;   ///< --allow-origin: pages elsewhere that may connect
  std::string control_token;                  ///< empty: everybody may command
  std::uint64_t upload_limit_bytes = 64u << 20;
};

/// The name part of a Host header, lower case, without the port or a trailing dot; IPv6 without brackets.
/// Empty when the header is not of the form name[:port] or [v6][:port].
std::string host_name(std::string_view host_header);

/// Whether a request for `host_header` is meant for this server: 127.0.0.1, localhost, ::1, the --host address,
/// the --allow-host names, and, when the server listens on every address (0.0.0.0 or ::), any IP address
/// (a page can rebind a name, never an address).
bool host_allowed(const Policy& p, std::string_view host_header);

/// A browser's Origin must be the server's own (http://HOST as requested) or one of --allow-origin; no Origin
/// means a program, not a page.
bool origin_allowed(const Policy& p, std::string_view origin, std::string_view host_header);

/// RFC 3986 percent-decoding; empty optional for a bad escape or a decoded NUL.
std::optional<std::string> percent_decode(std::string_view text);
/// The decoded value of `key` in the target's query string.
std::optional<std::string> query_value(std::string_view target, std::string_view key);
/// True when no token is needed or the target's ?token= is the token.
bool token_in_query(const Policy& p, std::string_view target);

/// A file name a client may give a log: letters, digits, '.', '_', '-', at most 200 characters, no "..".
bool is_plain_file_name(std::string_view name);
/// A plain file name of a log: ending in .jsonl (JSON lines) or .mcap (MCAP), docs/log-format.md.
bool is_log_file_name(std::string_view name);

/// A refusal, or status 0 when the request may go on.
struct Verdict {
  int status = 0;
  std::string reason;
  explicit operator bool() const { return status != 0; }
};

using RequestHead = boost::beast::http::request_header<>;

/// Every request: a Host this server answers to.
[[nodiscard]] Verdict check_host(const Policy& p, const RequestHead& head);
/// POST /api/logs?name=N[&token=T]: origin, token, name, a declared Content-Length within the limit.
[[nodiscard]] Verdict check_upload(const Policy& p, const RequestHead& head);
/// The WebSocket upgrade: the endpoint and the origin. `subprotocol` is set to the Foxglove subprotocol chosen
/// from the client's offer (Sec-WebSocket-Protocol), empty for encircle's own protocol: Foxglove at / or /ws,
/// the own protocol at /ws.
[[nodiscard]] Verdict check_upgrade(const Policy& p, const RequestHead& head, std::string& subprotocol);

/// The file of the dashboard a GET target maps to, or empty: the path is split first (empty segments dropped,
/// "." and ".." refused), then only index.html's siblings of known types, /vendor/uplot/ (uPlot's
/// dist folder) and /vendor/three/ (three.js's build folder) are served; never node_modules, package files, tests or dot files, nor a link out of web_root.
std::filesystem::path resolve_static(const std::filesystem::path& web_root, std::string_view target);
std::string_view content_type(const std::filesystem::path& file);

/// GET /api/logs/NAME[?token=T]: a log of the logs folder to download (the dashboard's "log" export). The token
/// when the server has one (a log's header can name files of the server's machine); NAME plain and ending in
/// .jsonl, a regular file inside `logs_dir` (no link out of it). `file` is set when the verdict allows it.
[[nodiscard]] Verdict check_log_download(const Policy& p, const RequestHead& head, const std::filesystem::path& logs_dir,
                                         std::filesystem::path& file);

}  // namespace encircle::http_policy
