#include "app/stand_in_command.h"

#include "json/json_read.h"
#include "net/udp_address.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"
#include "app/cli_args.h"

#include <nlohmann/json.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <optional>

namespace encircle {

namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

void help(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle stand-in --scenario FILE --poses HOST:PORT --commands HOST:PORT [--steps N] [--timeout S]\n"
               "A simulated world standing in for motion capture and the flight stack of a pose-stream rig\n"
               "(docs/sources.md): it sends the true pose of agent1, agent2 and target1..M as UDP JSON lines to\n"
               "--poses at each step, listens for the loop's command lines on --commands, and flies the agents\n"
               "by them, one step per command. Poses are sent again every 0.2 s until a command arrives.\n"
               "  --steps N     stop after N steps (default: the scenario's)\n"
               "  --timeout S   give up when no command has come for S seconds (default 30)\n");
}

/// "host:port" (IPv4) as a socket address, read by the same rule as a rig's addresses.
std::optional<sockaddr_in> address(const std::string& text) {
  std::string why;
  const auto a = parse_udp_address(text, 1, why);
  if (!a) return std::nullopt;
  return a->sockaddr();
}

/// The step's command line, if it is one: {"k": K, "u1": [3], "u2": [3]} with finite numbers.
std::optional<std::pair<std::int64_t, std::array<Vec3, 2>>> parse_command_line(const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (!j.is_object() || !j.contains("k") || !j["k"].is_number_integer()) return std::nullopt;
  std::array<Vec3, 2> u;
  for (int i = 0; i < 2; ++i) {
    const char* key = i == 0 ? "u1" : "u2";
    if (!j.contains(key) || !j[key].is_array() || j[key].size() != 3) return std::nullopt;
    for (int c = 0; c < 3; ++c) {
      if (!j[key][c].is_number()) return std::nullopt;
      u[i][c] = j[key][c].get<double>();
    }
    if (!u[i].allFinite()) return std::nullopt;
  }
  return std::make_pair(j["k"].get<std::int64_t>(), u);
}

}  // namespace

int stand_in_command(const std::vector<std::string>& args) {
  std::string scenario_path, poses_text, commands_text;
  std::optional<std::int64_t> steps;
  double timeout = 30.0;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      help(stdout);
      return 0;
    }
    if (i + 1 >= args.size()) {
      std::fprintf(stderr, "encircle stand-in: %s needs a value (see encircle stand-in --help)\n", a.c_str());
      return 2;
    }
    const std::string v = args[++i];
    std::int64_t n = 0;
    if (a == "--scenario") scenario_path = v;
    else if (a == "--poses") poses_text = v;
    else if (a == "--commands") commands_text = v;
    else if (a == "--steps" && parse_integer(v, 1, kMaxSteps, n)) steps = n;
    else if (a == "--timeout" && parse_integer(v, 1, 3600, n)) timeout = static_cast<double>(n);
    else {
      std::fprintf(stderr, "encircle stand-in: %s '%s' is not understood (see encircle stand-in --help)\n", a.c_str(), v.c_str());
      return 2;
    }
  }
  const auto poses_to = address(poses_text), commands_at = address(commands_text);
  if (scenario_path.empty() || !poses_to || !commands_at) {
    std::fprintf(stderr, "encircle stand-in: give --scenario FILE, --poses HOST:PORT and --commands HOST:PORT (IPv4)\n");
    return 2;
  }
  Scenario scenario;
  try {
    scenario = load_scenario(scenario_path);
  } catch (const json_read::Error& e) {
    std::fprintf(stderr, "encircle stand-in: %s\n", e.what());
    return 1;
  }
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0 || ::bind(fd, reinterpret_cast<const sockaddr*>(&*commands_at), sizeof *commands_at) != 0) {
    std::fprintf(stderr, "encircle stand-in: cannot listen for commands on udp %s (%s)\n", commands_text.c_str(),
                 std::strerror(errno));
    if (fd >= 0) ::close(fd);
    return 1;
  }
  timeval tv{0, 20'000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);

  Simulator world(scenario);
  const std::int64_t last = steps.value_or(scenario.steps);
  auto send_poses = [&] {
    // The truth, as a motion-capture system would see it, at the sender time of this step.
    const Frame& f = world.frame();
    const double t = static_cast<double>(f.k) * scenario.dt;
    auto send = [&](const std::string& body, const Vec3& p) {
      const std::string line = json{{"body", body}, {"t", t}, {"p", {p.x(), p.y(), p.z()}}}.dump();
      ::sendto(fd, line.data(), line.size(), 0, reinterpret_cast<const sockaddr*>(&*poses_to), sizeof *poses_to);
    };
    send("agent1", f.agents_true[0]);
    send("agent2", f.agents_true[1]);
    for (std::size_t j = 0; j < f.targets_true.size(); ++j) send("target" + std::to_string(j + 1), f.targets_true[j]);
  };
  std::uint64_t resent = 0, ignored = 0;
  double clearance_min = std::numeric_limits<double>::infinity();
  send_poses();
  auto last_command = Clock::now(), last_send = Clock::now();
  char buf[2048];
  while (world.k() < last) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    const auto now = Clock::now();
    if (n > 0) {
      const auto command = parse_command_line(std::string(buf, static_cast<std::size_t>(n)));
      if (!command || command->first != world.k()) {
        ++ignored;  // not a command line, or one for another step (a repeat, or from before a restart)
        continue;
      }
      world.apply(command->second);
      const Frame& f = world.frame();
      for (int i = 0; i < 2; ++i)
        for (const Vec3& s : f.targets_true) clearance_min = std::min(clearance_min, (f.agents_true[i] - s).norm());
      last_command = last_send = now;
      send_poses();
    } else if (now - last_command > std::chrono::duration<double>(timeout)) {
      std::fprintf(stderr, "encircle stand-in: no command for step %lld in %.0f s; stopping\n",
                   static_cast<long long>(world.k()), timeout);
      ::close(fd);
      return 1;
    } else if (now - last_send > std::chrono::milliseconds(200)) {
      last_send = now;
      ++resent;
      send_poses();  // a pose or a command was lost, or the loop has not started yet
    }
  }
  ::close(fd);
  std::printf("%s\n", json{{"steps", world.k()}, {"clearance_min", clearance_min}, {"poses_resent", resent},
                           {"datagrams_ignored", ignored}}.dump(2).c_str());
  return 0;
}

}  // namespace encircle
