#include "app/serve_command.h"

#include "replay/log_reader.h"
#include "json/json_read.h"
#include "app/cli_args.h"
#include "server/http_policy.h"
#include "sensors/rig_source.h"
#include "server/server.h"

#include <boost/asio/ip/address.hpp>

#include <cctype>
#include <cmath>
#include <csignal>
#include <cstring>
#include <unistd.h>

namespace encircle {

namespace {

/// The folder that holds build/encircle's parent: the project, whatever the working directory.
std::filesystem::path project_dir() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return std::filesystem::current_path();
  return exe.parent_path().parent_path();
}

void help(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle serve [--host 127.0.0.1] [--port 8080] [--scenario FILE] [options]\n"
               "  --host ADDR           address to listen on (default loopback; anything else is your choice)\n"
               "  --port N              port, 0 for any free one (default 8080)\n"
               "  --scenario FILE       the first run (default scenarios/paper.json)\n"
               "  --scenarios DIR       scenarios the dashboard can pick (default scenarios/)\n"
               "  --log FILE            start by replaying FILE instead of running a scenario\n"
               "  --rig FILE            start on a rig (pose stream or cameras, docs/sources.md) instead\n"
               "  --rigs DIR            rigs the dashboard can pick (default rigs/)\n"
               "  --logs DIR            logs the dashboard can replay or use as recorded input, and where the\n"
               "                        record button writes (default logs/)\n"
               "  --web DIR             dashboard files (default web/)\n"
               "  --record DIR          record every live run from the start, into DIR (docs/log-format.md)\n"
               "  --record-format F     recordings as jsonl (JSON lines, the default) or mcap (MCAP: the same\n"
               "                        lines and the Foxglove topics, docs/foxglove.md)\n"
               "  --control-token T     only clients that present T may command; others watch\n"
               "  --allow-origin O      also accept WebSocket upgrades and uploads from origin O (repeatable)\n"
               "  --allow-host NAME     also answer requests addressed to NAME (Host header; repeatable); besides\n"
               "                        127.0.0.1, localhost, [::1] and --host every other name is refused\n"
               "  --allow-network-rigs  let clients start rigs that listen beyond loopback or send commands to\n"
               "                        other machines (--rig FILE always may)\n"
               "  --logs-max-bytes N    the logs and recording folders hold at most N bytes (K, M, G suffixes;\n"
               "                        default 4G); recordings stop and uploads are refused beyond it\n"
               "  --logs-max-files N    ... and at most N logs (default 2000)\n"
               "  --recordings-per-minute N  new recording files at most this often (default 12)\n"
               "  --speed X             times real time (default 1); 0 = as fast as possible\n"
               "  --paused              start paused\n"
               "  --repeat              start each run again when it ends\n"
               "  --display-rate HZ     states per second at most (default 30)\n"
               "  --threads N           network threads (default 1)\n");
}

}  // namespace

int serve_command(const std::vector<std::string>& args) {
  const auto root = project_dir();
  ServerOptions o;
  o.web_root = root / "web";
  o.session.scenarios_dir = root / "scenarios";
  o.session.scenario = root / "scenarios" / "paper.json";
  o.session.logs_dir = root / "logs";
  o.session.rigs_dir = root / "rigs";
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      help(stdout);
      return 0;
    }
    const bool takes_value = a != "--paused" && a != "--repeat" && a != "--allow-network-rigs";
    if (takes_value && i + 1 >= args.size()) {
      std::fprintf(stderr, "encircle serve: %s needs a value (see encircle serve --help)\n", a.c_str());
      return 2;
    }
    const std::string v = takes_value ? args[++i] : "";
    double n = 0;
    std::int64_t count = 0;
    std::uint64_t bytes = 0;
    auto bad = [&](const char* what) {
      std::fprintf(stderr, "encircle serve: %s '%s' is not %s\n", a.c_str(), v.c_str(), what);
      return 2;
    };
    if (a == "--host") {
      boost::system::error_code ec;
      boost::asio::ip::make_address(v, ec);
      if (ec) return bad("an IP address");
      o.host = v;
    } else if (a == "--port") {
      if (!parse_integer(v, 0, 65535, count)) return bad("a port number 0..65535");
      o.port = static_cast<unsigned short>(count);
    } else if (a == "--scenario") {
      o.session.scenario = v;
    } else if (a == "--scenarios") {
      o.session.scenarios_dir = v;
    } else if (a == "--log") {
      o.session.log = v;
    } else if (a == "--rig") {
      o.session.rig = v;
    } else if (a == "--rigs") {
      o.session.rigs_dir = v;
    } else if (a == "--logs") {
      o.session.logs_dir = v;
    } else if (a == "--web") {
      o.web_root = v;
    } else if (a == "--record") {
      o.session.record_dir = v;
    } else if (a == "--record-format") {
      if (v != "jsonl" && v != "mcap") return bad("jsonl or mcap");
      o.session.record_format = v == "mcap" ? RunLog::Format::mcap : RunLog::Format::jsonl;
    } else if (a == "--control-token") {
      if (v.empty()) return bad("a non-empty token");
      o.control_token = v;
    } else if (a == "--allow-origin") {
      o.allowed_origins.push_back(v);
    } else if (a == "--allow-host") {
      if (http_policy::host_name(v).empty() || v.find(':') != std::string::npos) return bad("a host name or IPv4 address (no port)");
      o.allowed_hosts.push_back(v);
    } else if (a == "--allow-network-rigs") {
      o.session.allow_network_rigs = true;
    } else if (a == "--logs-max-bytes") {
      if (!parse_bytes(v, bytes)) return bad("a size in bytes (K, M, G suffixes allowed) from 1M to 1024G");
      o.session.log_quota.max_bytes = bytes;
    } else if (a == "--logs-max-files") {
      if (!parse_integer(v, 1, 1'000'000, count)) return bad("a count 1..1000000");
      o.session.log_quota.max_files = static_cast<std::size_t>(count);
    } else if (a == "--recordings-per-minute") {
      if (!parse_number(v, 0.1, 600, n)) return bad("a rate from 0.1 to 600");
      o.session.recordings_per_minute = n;
    } else if (a == "--speed") {
      if (!parse_number(v, 0, 1000, n) || (n > 0 && n < 0.05)) return bad("0 or a factor from 0.05 to 1000");
      o.session.speed = n;
    } else if (a == "--display-rate") {
      if (!parse_number(v, 0.1, 240, n)) return bad("a rate from 0.1 to 240 Hz");
      o.session.display_rate_hz = n;
    } else if (a == "--threads") {
      if (!parse_integer(v, 1, 64, count)) return bad("a thread count 1..64");
      o.threads = static_cast<int>(count);
    } else if (a == "--paused") {
      o.session.start_playing = false;
    } else if (a == "--repeat") {
      o.session.repeat = true;
    } else {
      std::fprintf(stderr, "encircle serve: unknown option '%s' (see encircle serve --help)\n", a.c_str());
      return 2;
    }
  }
  if (!std::filesystem::is_regular_file(o.web_root / "index.html"))
    std::fprintf(stderr, "encircle serve: warning: %s has no index.html; the dashboard will not load\n",
                 o.web_root.c_str());

  // Block the signals before any thread starts, so that only sigwait below receives them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::unique_ptr<Server> server;
  unsigned short port = 0;
  try {
    server = std::make_unique<Server>(o);
    port = server->start();
  } catch (const json_read::Error& e) {
    std::fprintf(stderr, "encircle serve: %s\n", e.what());
    return 1;
  } catch (const LogError& e) {
    std::fprintf(stderr, "encircle serve: %s\n", e.what());
    return 1;
  } catch (const RigError& e) {
    std::fprintf(stderr, "encircle serve: %s: %s\n", o.session.rig.c_str(), e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "encircle serve: cannot listen on %s:%u (%s)\n", o.host.c_str(), unsigned(o.port), e.what());
    return 1;
  }
  const bool loopback = boost::asio::ip::make_address(o.host).is_loopback();
  if (!loopback)
    std::fprintf(stderr, "encircle serve: listening on %s, reachable from other machines%s\n", o.host.c_str(),
                 o.control_token.empty() ? "; anyone who reaches it may command (see --control-token)" : "");
  std::printf("encircle: serving http://%s:%u/\n", o.host.c_str(), unsigned(port));
  std::fflush(stdout);
  int received = 0;
  sigwait(&signals, &received);
  std::fprintf(stderr, "encircle serve: %s, stopping\n", strsignal(received));
  server->stop();
  return 0;
}

}  // namespace encircle
