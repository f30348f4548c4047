// Load tool: N WebSocket clients on one thread read a state stream for S seconds and report the delivered
// frame rate per client (worst, median), delivery latency (the state's server_time_us to receipt; same
// machine, same clock) median and p99, and the server's CPU seconds per delivered state (from /proc/PID/stat).
// Works against any server that sends JSON text with "server_time_us" (encircle, bench/node_broadcaster.js).
#include <utility>  // boost 1.74 asio uses std::exchange without including it
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <sstream>
#include <memory>
#include <string>
#include <unistd.h>
#include <vector>

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

namespace {

std::int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

struct Cpu { double user = 0, sys = 0; double total() const { return user + sys; } };

Cpu process_cpu(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), {});
  const auto close = text.rfind(')');
  if (close == std::string::npos) return {};
  std::istringstream rest(text.substr(close + 2));
  std::string field;
  unsigned long utime = 0, stime = 0;
  for (int i = 3; rest >> field; ++i) {  // fields 14 and 15 (1-based) are utime and stime in clock ticks
    if (i == 14) utime = std::stoul(field);
    if (i == 15) { stime = std::stoul(field); break; }
  }
  return {double(utime) / sysconf(_SC_CLK_TCK), double(stime) / sysconf(_SC_CLK_TCK)};
}

struct Stats {
  std::int64_t states = 0;
  std::int64_t first_k = -1, last_k = -1;
  std::int64_t first_us = 0, last_us = 0;
};

class LoadClient : public std::enable_shared_from_this<LoadClient> {
 public:
  /// `foxglove`: speak the Foxglove protocol instead (offer foxglove.websocket.v1 at /, subscribe to /state and
  /// /scene, count /state's message frames; no latency, as its payload carries no send time).
  LoadClient(net::io_context& ioc, std::vector<std::int64_t>& latencies, const bool& measuring, bool foxglove)
      : ws_(ioc), latencies_(latencies), measuring_(measuring), foxglove_(foxglove) {}
  void start(const tcp::endpoint& ep, std::function<void(bool)> connected) {
    if (foxglove_)
      ws_.set_option(websocket::stream_base::decorator(
          [](websocket::request_type& req) { req.set(beast::http::field::sec_websocket_protocol, "foxglove.websocket.v1"); }));
    ws_.next_layer().async_connect(ep, [self = shared_from_this(), ep, connected](beast::error_code ec) {
      if (ec) return connected(false);
      self->ws_.async_handshake("127.0.0.1:" + std::to_string(ep.port()), self->foxglove_ ? "/" : "/ws",
                                [self, connected](beast::error_code ec2) {
        connected(!ec2);
        if (ec2) return;
        if (self->foxglove_) {
          beast::error_code ignored;
          self->ws_.write(net::buffer(std::string(
              R"({"op":"subscribe","subscriptions":[{"id":1,"channelId":1},{"id":2,"channelId":2}]})")), ignored);
        }
        self->read();
      });
    });
  }
  Stats stats;
  void close() { beast::error_code ec; ws_.next_layer().close(ec); }

 private:
  void read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return;
      const auto received = now_us();
      self->on_message(received);
      self->buffer_.consume(self->buffer_.size());
      self->read();
    });
  }
  void on_message(std::int64_t received) {
    if (!measuring_) return;
    const std::string_view text(static_cast<const char*>(buffer_.data().data()), buffer_.size());
    if (foxglove_) {  // a /state message frame: op 1, subscription 1
      if (ws_.got_text() || text.size() < 13 || text[0] != '\x01' || text[1] != '\x01') return;
    } else {
      const auto at = text.find("\"server_time_us\":");
      if (at == std::string_view::npos) return;  // hello, events
      const std::int64_t sent = std::strtoll(text.data() + at + 17, nullptr, 10);
      latencies_.push_back(received - sent);
    }
    const auto kat = text.find("\"k\":");
    const std::int64_t k = kat == std::string_view::npos ? -1 : std::strtoll(text.data() + kat + 4, nullptr, 10);
    if (stats.states == 0) { stats.first_k = k; stats.first_us = received; }
    stats.last_k = k;
    stats.last_us = received;
    ++stats.states;
  }

  websocket::stream<tcp::socket> ws_;
  beast::flat_buffer buffer_;
  std::vector<std::int64_t>& latencies_;
  const bool& measuring_;
  bool foxglove_;
};

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
  int port = 0, clients = 100, pid = 0;
  double seconds = 10;
  std::string label = "server";
  bool foxglove = false;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--port") port = std::atoi(argv[i + 1]);
    else if (a == "--clients") clients = std::atoi(argv[i + 1]);
    else if (a == "--seconds") seconds = std::atof(argv[i + 1]);
    else if (a == "--pid") pid = std::atoi(argv[i + 1]);
    else if (a == "--label") label = argv[i + 1];
    else if (a == "--foxglove") foxglove = std::atoi(argv[i + 1]) != 0;
  }
  if (port <= 0 || clients <= 0) {
    std::fprintf(stderr, "usage: ws_load --port P --clients N [--seconds S] [--pid SERVER_PID] [--label NAME] [--foxglove 1]\n");
    return 2;
  }
  net::io_context ioc;
  std::vector<std::int64_t> latencies;
  latencies.reserve(static_cast<std::size_t>(clients * seconds * 40));
  bool measuring = false;
  std::vector<std::shared_ptr<LoadClient>> all;
  int connected = 0, failed = 0;
  const tcp::endpoint ep{net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)};
  // Clients arrive at most 256 at a time, as people's pages do: the server takes at most 512 connections in their
  // HTTP phase at once (ServerOptions::max_http_connections) and closes the rest at once.
  int started = 0;
  while (connected + failed < clients) {
    while (started < clients && started - (connected + failed) < 256) {
      auto c = std::make_shared<LoadClient>(ioc, latencies, measuring, foxglove);
      c->start(ep, [&](bool ok) { ok ? ++connected : ++failed; });
      all.push_back(c);
      ++started;
    }
    ioc.run_one_for(std::chrono::seconds(5));
  }
  ioc.run_for(std::chrono::seconds(1));  // settle: hellos and first states
  measuring = true;
  const Cpu cpu0 = pid ? process_cpu(pid) : Cpu{};
  const auto t0 = std::chrono::steady_clock::now();
  ioc.run_for(std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(seconds)));
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  measuring = false;
  const Cpu cpu1 = pid ? process_cpu(pid) : Cpu{};
  const double cpu = cpu1.total() - cpu0.total(), cpu_user = cpu1.user - cpu0.user;
  std::vector<double> rates, lat_ms, step_rates;
  std::int64_t delivered = 0;
  for (auto& c : all) {
    rates.push_back(c->stats.states / elapsed);
    delivered += c->stats.states;
    if (c->stats.states > 1 && c->stats.last_k > c->stats.first_k)
      step_rates.push_back((c->stats.last_k - c->stats.first_k) / ((c->stats.last_us - c->stats.first_us) * 1e-6));
    c->close();
  }
  for (auto l : latencies) lat_ms.push_back(l / 1000.0);
  std::printf("{\"label\": \"%s\", \"clients\": %d, \"connected\": %d, \"seconds\": %.1f, \"rate_worst_hz\": %.2f, "
              "\"rate_median_hz\": %.2f, \"latency_median_ms\": %.2f, \"latency_p99_ms\": %.2f, "
              "\"server_cpu_us_per_state\": %.2f, \"of_which_user_us\": %.2f, \"delivered\": %lld, \"loop_steps_per_s\": %.1f}\n",
              label.c_str(), clients, connected, elapsed, rates.empty() ? 0 : *std::min_element(rates.begin(), rates.end()),
              percentile(rates, 0.5), percentile(lat_ms, 0.5), percentile(lat_ms, 0.99),
              delivered ? cpu / delivered * 1e6 : 0.0, delivered ? cpu_user / delivered * 1e6 : 0.0,
              static_cast<long long>(delivered), percentile(step_rates, 0.5));
  return 0;
}
