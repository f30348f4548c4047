// Abuse benchmarks (docs/reliability.md, "Hostile clients"): what hostile clients cost a running `encircle serve`,
// against the same server undisturbed in the same run.
//   flood   --port P [--watchers 40] [--seconds 5]: one client's state rate alone, while WATCHERS send `list` as
//           fast as their answers come, and in the seconds after they stop.
//   uploads --port P --pid PID [--count 8] [--mib 63]: COUNT concurrent uploads of MIB MiB that the server must
//           refuse (it needs a token they lack); the server's peak resident memory growth over its idle level.
// One JSON line per measurement.
#include <utility>  // boost 1.74 asio uses std::exchange without including it
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

namespace {

struct Args {
  std::string mode;
  unsigned short port = 0;
  int pid = 0, watchers = 40, count = 8;
  double seconds = 5, mib = 63;
};

websocket::stream<tcp::socket> connect_ws(net::io_context& ioc, unsigned short port) {
  websocket::stream<tcp::socket> ws(ioc);
  ws.next_layer().connect({net::ip::make_address("127.0.0.1"), port});
  ws.read_message_max(64u << 20);
  ws.handshake("127.0.0.1:" + std::to_string(port), "/ws");
  return ws;
}

/// States the client receives per second over `span`.
double state_rate(websocket::stream<tcp::socket>& ws, std::chrono::duration<double> span) {
  const auto end = Clock::now() + span;
  int states = 0;
  beast::flat_buffer b;
  while (Clock::now() < end) {
    b.clear();
    ws.read(b);
    const auto text = beast::buffers_to_string(b.data());
    states += text.find("\"type\":\"state\"") != std::string::npos;
  }
  return states / span.count();
}

int flood(const Args& a) {
  net::io_context ioc;
  auto normal = connect_ws(ioc, a.port);
  const double alone = state_rate(normal, std::chrono::duration<double>(a.seconds));
  std::atomic<bool> stop{false};
  std::atomic<long> lists{0};
  std::vector<std::thread> watchers;
  for (int i = 0; i < a.watchers; ++i)
    watchers.emplace_back([&] {
      net::io_context own;
      auto ws = connect_ws(own, a.port);
      beast::flat_buffer b;
      const std::string list = R"({"type":"list","id":1})";
      beast::error_code ec;
      while (!stop.load() && !ec) {
        ws.write(net::buffer(list), ec);
        // Until this list's answer (an ack or a refusal), reading the states in between as a watcher would.
        for (;;) {
          b.clear();
          ws.read(b, ec);
          if (ec) break;
          const auto text = beast::buffers_to_string(b.data());
          if (text.find("\"id\":1") != std::string::npos) break;
        }
        ++lists;
      }
    });
  const double during = state_rate(normal, std::chrono::duration<double>(a.seconds));
  stop = true;
  for (auto& w : watchers) w.join();
  const double after = state_rate(normal, std::chrono::duration<double>(a.seconds));
  std::printf("{\"bench\": \"watchers flood\", \"watchers\": %d, \"seconds\": %g, \"lists_answered_per_s\": %.0f, "
              "\"states_per_s_alone\": %.1f, \"states_per_s_during\": %.1f, \"states_per_s_after\": %.1f, "
              "\"during_over_alone\": %.2f}\n",
              a.watchers, a.seconds, lists.load() / a.seconds, alone, during, after, during / alone);
  return 0;
}

long rss_kib(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

int uploads(const Args& a) {
  const long idle = rss_kib(a.pid);
  std::atomic<long> peak{idle};
  std::atomic<bool> done{false};
  std::thread sampler([&] {
    while (!done.load()) {
      peak = std::max(peak.load(), rss_kib(a.pid));
      std::this_thread::sleep_for(5ms);
    }
  });
  const std::size_t bytes = static_cast<std::size_t>(a.mib * (1 << 20));
  std::vector<std::thread> senders;
  std::vector<int> statuses(a.count, 0);
  const auto t0 = Clock::now();
  for (int i = 0; i < a.count; ++i)
    senders.emplace_back([&, i] {
      // As a browser's fetch does: the head, then the body without waiting for an answer.
      net::io_context ioc;
      tcp::socket s(ioc);
      s.connect({net::ip::make_address("127.0.0.1"), a.port});
      const std::string head = "POST /api/logs?name=flood-" + std::to_string(i) + ".jsonl HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                               "Content-Length: " + std::to_string(bytes) + "\r\n\r\n";
      beast::error_code ec;
      net::write(s, net::buffer(head), ec);
      std::vector<char> chunk(1 << 20, '{');
      for (std::size_t sent = 0; sent < bytes && !ec; sent += chunk.size())
        net::write(s, net::buffer(chunk.data(), std::min(chunk.size(), bytes - sent)), ec);
      beast::flat_buffer b;
      beast::http::response<beast::http::string_body> res;
      beast::http::read(s, b, res, ec);
      statuses[i] = ec ? -1 : static_cast<int>(res.result_int());
    });
  for (auto& t : senders) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  done = true;
  sampler.join();
  int refused = 0;
  for (int s : statuses) refused += s == 403;
  std::printf("{\"bench\": \"refused uploads\", \"uploads\": %d, \"mib_each\": %g, \"answered_403\": %d, "
              "\"cut_off\": %d, \"seconds\": %.2f, \"rss_idle_mib\": %.1f, \"rss_peak_growth_mib\": %.1f}\n",
              a.count, a.mib, refused, a.count - refused, seconds, idle / 1024.0, (peak.load() - idle) / 1024.0);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (argc > 1) a.mode = argv[1];
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--port") a.port = static_cast<unsigned short>(std::stoi(v));
    else if (k == "--pid") a.pid = std::stoi(v);
    else if (k == "--watchers") a.watchers = std::stoi(v);
    else if (k == "--count") a.count = std::stoi(v);
    else if (k == "--seconds") a.seconds = std::stod(v);
    else if (k == "--mib") a.mib = std::stod(v);
  }
  try {
    if (a.mode == "flood" && a.port) return flood(a);
    if (a.mode == "uploads" && a.port && a.pid) return uploads(a);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "abuse: %s\n", e.what());
    return 1;
  }
  std::fprintf(stderr, "usage: abuse flood --port P [--watchers 40] [--seconds 5]\n"
                       "       abuse uploads --port P --pid PID [--count 8] [--mib 63]\n");
  return 2;
}
