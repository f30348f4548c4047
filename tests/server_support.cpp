// The server tests' client and HTTP helpers (server_support.h), compiled once for every server test.
#include "server_support.h"

#include <boost/beast/zlib/inflate_stream.hpp>

namespace encircle::test::server {

void set_timeouts(tcp::socket& s, std::chrono::milliseconds t) {
  timeval tv{static_cast<time_t>(t.count() / 1000), static_cast<suseconds_t>((t.count() % 1000) * 1000)};
  ::setsockopt(s.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  ::setsockopt(s.native_handle(), SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
}

namespace {

std::string inflate_raw(const std::string& in) {
  namespace zlib = beast::zlib;
  zlib::inflate_stream stream;
  stream.reset(15);
  std::string out(64u << 20, '\0');  // the largest answer inflated: the client's read limit is 8 MiB
  zlib::z_params z;
  z.next_in = in.data();
  z.avail_in = in.size();
  z.next_out = out.data();
  z.avail_out = out.size();
  beast::error_code ec;
  stream.write(z, zlib::Flush::finish, ec);
  if (ec && ec != zlib::error::end_of_stream) throw std::runtime_error("binary message does not inflate: " + ec.message());
  out.resize(z.total_out);
  return out;
}

}  // namespace

Client::Client(unsigned short port, const std::string& target, const std::string& origin, bool read_timeouts,
               const std::string& host, const std::string& subprotocols) {
  tcp::socket& s = ws_.next_layer();
  s.connect({net::ip::make_address("127.0.0.1"), port});
  if (read_timeouts) set_timeouts(s, 5s);
  ws_.set_option(websocket::stream_base::decorator([origin, subprotocols](websocket::request_type& req) {
    if (!origin.empty()) req.set(http::field::origin, origin);
    if (!subprotocols.empty()) req.set(http::field::sec_websocket_protocol, subprotocols);
  }));
  ws_.read_message_max(8u << 20);
  ws_.handshake(response_, host.empty() ? "127.0.0.1:" + std::to_string(port) : host, target);
}

void Client::close_with(std::uint16_t code) {
  websocket::close_reason reason;
  reason.code = code;
  ws_.close(reason, ec_);
}

json Client::read() {
  beast::flat_buffer b;
  ws_.read(b, ec_);
  if (ec_) return nullptr;
  last_binary_ = !ws_.got_text();
  if (last_binary_) return json::parse(inflate_raw(beast::buffers_to_string(b.data())));
  return json::parse(beast::buffers_to_string(b.data()));
}

bool Client::read_raw(std::string& data, bool& text) {
  beast::flat_buffer b;
  ws_.read(b, ec_);
  if (ec_) return false;
  text = ws_.got_text();
  data = beast::buffers_to_string(b.data());
  return true;
}

std::string Client::subprotocol() const { return std::string(response_[http::field::sec_websocket_protocol]); }

json Client::read_until(const std::function<bool(const json&)>& pred, int limit) {
  for (int i = 0; i < limit; ++i) {
    json m = read();
    if (m.is_null() || pred(m)) return m;
  }
  return nullptr;
}

json Client::reply_to(int id) { return read_until([id](const json& m) { return m.value("id", json()) == id; }); }
json Client::next_state() { return read_until([](const json& m) { return m["type"] == "state"; }); }

void Client::send(const json& j) { ws_.write(net::buffer(j.dump())); }
void Client::send_text(const std::string& t) {
  ws_.text(true);
  ws_.write(net::buffer(t), ec_);
}
void Client::send_binary(const std::string& t) {
  ws_.binary(true);
  ws_.write(net::buffer(t), ec_);
  ws_.text(true);
}

websocket::close_reason Client::close_reason() const { return ws_.reason(); }

json select_log(Client& c, int id, const std::string& name, const std::string& mode) {
  c.send({{"type", "select_source"}, {"id", id}, {"source", {{"kind", "log"}, {"name", name}, {"mode", mode}}}});
  return c.reply_to(id);
}

HttpResult http_get(unsigned short port, const std::string& target, http::verb verb) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect({net::ip::make_address("127.0.0.1"), port});
  set_timeouts(s, 5s);
  http::request<http::empty_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  http::write(s, req);
  beast::flat_buffer b;
  http::response_parser<http::string_body> parser;
  parser.skip(verb == http::verb::head);  // a HEAD response announces a length but has no body
  beast::error_code ec;
  http::read(s, b, parser, ec);
  if (ec) return {0, "", ec.message()};
  const auto& res = parser.get();
  return {static_cast<int>(res.result_int()), std::string(res[http::field::content_type]), res.body()};
}

HttpResult http_post(unsigned short port, const std::string& target, const std::string& body) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect({net::ip::make_address("127.0.0.1"), port});
  set_timeouts(s, 10s);
  http::request<http::string_body> req{http::verb::post, target, 11};
  req.set(http::field::host, "127.0.0.1");
  req.body() = body;
  req.prepare_payload();
  beast::error_code ec;
  http::write(s, req, ec);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res, ec);
  if (ec) return {0, "", ec.message()};
  return {static_cast<int>(res.result_int()), std::string(res[http::field::content_type]), res.body()};
}

HttpResult read_raw_response(tcp::socket& s) {
  std::string got;
  char buf[4096];
  beast::error_code ec;
  for (;;) {
    const auto head_end = got.find("\r\n\r\n");
    if (head_end != std::string::npos) {
      std::size_t length = 0;
      const auto cl = got.find("Content-Length: ");
      if (cl != std::string::npos && cl < head_end) length = std::strtoul(got.c_str() + cl + 16, nullptr, 10);
      if (got.size() >= head_end + 4 + length) {
        const int status = got.rfind("HTTP/1.", 0) == 0 ? std::atoi(got.c_str() + 9) : 0;
        return {status, "", got.substr(head_end + 4, length)};
      }
    }
    const std::size_t n = s.read_some(net::buffer(buf), ec);
    if (ec) return {0, "", got};
    got.append(buf, n);
  }
}

HttpResult raw_http(unsigned short port, const std::string& bytes, std::chrono::milliseconds wait) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect({net::ip::make_address("127.0.0.1"), port});
  set_timeouts(s, wait);
  beast::error_code ec;
  net::write(s, net::buffer(bytes), ec);
  return read_raw_response(s);
}

std::filesystem::path make_logs(const std::string& tag) {
  const auto dir = std::filesystem::temp_directory_path() / ("encircle_logs_" + tag + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string cmd = std::string(ENCIRCLE_BINARY) + " run --scenario " + test::source_dir() +
                          "/scenarios/paper.json --steps 400 --out " + (dir / "good.jsonl").string();
  EXPECT_EQ(std::system(cmd.c_str()), 0);
  std::ofstream(dir / "notalog.jsonl") << "this is not a log\n";
  return dir;
}

}  // namespace encircle::test::server
