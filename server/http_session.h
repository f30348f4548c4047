#pragma once
// One HTTP connection: static files from web/ (GET and HEAD only, no listings, nothing outside web/), and the
// upgrade to WebSocket on /ws after the Origin check.
#include "server/server_context.h"

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <optional>

namespace encircle {

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(boost::asio::ip::tcp::socket&& socket, Server::Context& context);
  ~HttpSession();
  HttpSession(const HttpSession&) = delete;
  HttpSession& operator=(const HttpSession&) = delete;
  void run();

  static constexpr std::size_t kHeaderLimit = 8 * 1024;
  static constexpr std::size_t kBodyLimit = 16 * 1024;

 private:
  void do_read();
  void on_header(boost::beast::error_code ec, std::size_t bytes);
  void on_read(boost::beast::error_code ec, std::size_t bytes);
  void upgrade();
  void upload();
  bool origin_allowed(const std::string& origin, const std::string& host) const;
  bool token_in_query(const std::string& target) const;
  template <class Response>
  void send(Response&& response);
  void on_write(bool keep_alive, boost::beast::error_code ec, std::size_t bytes);

  boost::beast::tcp_stream stream_;
  boost::beast::flat_buffer buffer_;
  Server::Context& context_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::string_body>> parser_;
  std::shared_ptr<void> response_;  ///< keeps the response alive while it is written
};

/// Saves an uploaded log as `dir/name` if it is a readable log and no file has that name. Returns the HTTP
/// status and a JSON body. Blocking (writes and validates the whole file): run it off the network thread.
std::pair<int, std::string> store_uploaded_log(const std::filesystem::path& dir, const std::string& name,
                                               const std::string& body);

/// The file a request target maps to inside web_root, or empty when there is none to serve (not found,
/// a directory, a path that would leave web_root). Exposed for tests.
std::filesystem::path resolve_static(const std::filesystem::path& web_root, std::string_view target);
std::string_view content_type(const std::filesystem::path& file);

}  // namespace encircle
