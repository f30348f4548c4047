#pragma once
// One HTTP connection: static files of the dashboard (GET and HEAD), log uploads (POST /api/logs) and the upgrade
// to WebSocket on /ws. Everything a request may do is decided from its head (http_policy.h) before its body is
// read: a refused upload is answered at once and its body is never held; an accepted one streams to a file.
#include "server/http_policy.h"
#include "server/server_context.h"

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <memory>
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
  static constexpr int kUploadsAtOnce = 2;
  /// After refusing a request whose body is on its way, read and drop it for at most this long, so that the
  /// client reads the answer instead of a reset connection.
  static constexpr std::chrono::seconds kLingerTime{2};

 private:
  void do_read();
  void on_header(boost::beast::error_code ec, std::size_t bytes);
  void on_read(boost::beast::error_code ec, std::size_t bytes);
  void start_upload();
  void on_upload_read(boost::beast::error_code ec, std::size_t bytes);
  void upgrade();
  /// Answers with `status` and `reason`, closes after the answer, and drops what the client still sends.
  void refuse(int status, const std::string& reason);
  void linger();
  template <class Response>
  void send(Response&& response);
  void on_write(bool keep_alive, boost::beast::error_code ec, std::size_t bytes);
  void release_upload_slot();

  boost::beast::tcp_stream stream_;
  boost::beast::flat_buffer buffer_;
  Server::Context& context_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::string_body>> parser_;
  std::optional<boost::beast::http::request_parser<boost::beast::http::file_body>> upload_parser_;
  std::filesystem::path upload_file_;  ///< the upload's temporary file in the logs folder, while it is received
  std::string upload_name_;
  unsigned version_ = 11;              ///< the request's HTTP version, for answers
  bool holds_upload_slot_ = false;
  bool linger_after_write_ = false;
  std::unique_ptr<char[]> drain_;      ///< lingering: what the client still sends is read into this and dropped
  std::uint64_t drained_ = 0;
  std::shared_ptr<void> response_;     ///< keeps the response alive while it is written
};

/// Checks the uploaded log in `received` (a temporary file in `dir`) and, when it is a readable log and no file has
/// that name, links it as `dir/name`; `received` is removed either way. Returns the HTTP status and a JSON body.
/// Blocking (reads the whole file): run it off the network thread.
std::pair<int, std::string> store_uploaded_log(const std::filesystem::path& dir, const std::string& name,
                                               const std::filesystem::path& received);

}  // namespace encircle
