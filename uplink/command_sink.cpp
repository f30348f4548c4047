#include "uplink/command_sink.h"

#include "json/json_read.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace encircle {

using json_read::Error;
using json_read::Object;

namespace {

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);  // round-trips: the flight stack gets the loop's numbers
  return buf;
}

}  // namespace

CommandOutputConfig parse_command_output(const nlohmann::json& j, const std::string& path) {
  const Object o(j, path, {"format", "to", "tellos", "rc_per_mps", "max_rc"});
  CommandOutputConfig c;
  const std::string format = o.string("format", "json");
  if (format == "json") {
    c.format = CommandOutputConfig::Format::json;
    c.to = read_udp_address(o.at("to"), o.path("to"), 1);
    if (o.has("tellos") || o.has("rc_per_mps") || o.has("max_rc"))
      throw Error(path, "tellos, rc_per_mps and max_rc belong to \"format\": \"tello\"");
  } else if (format == "tello") {
    c.format = CommandOutputConfig::Format::tello;
    if (o.has("to")) throw Error(o.path("to"), "a Tello output names its drones in \"tellos\"");
    const auto& list = json_read::array(o.at("tellos"), o.path("tellos"), 2, 2);
    for (std::size_t i = 0; i < 2; ++i) c.tellos[i] = read_udp_address(list[i], json_read::index(o.path("tellos"), i), 1);
    c.rc_per_mps = o.number_in("rc_per_mps", c.rc_per_mps, 1.0, 1000.0);
    c.max_rc = static_cast<int>(o.integer("max_rc", c.max_rc, 1, 100));
  } else {
    throw Error(o.path("format"), "\"" + format + "\" is not a command format (json, tello)");
  }
  return c;
}

std::string tello_rc(const Vec3& velocity, double rc_per_mps, int max_rc) {
  auto rc = [&](double v) {
    const double scaled = std::round(v * rc_per_mps);
    return static_cast<int>(std::clamp(std::isfinite(scaled) ? scaled : 0.0, double(-max_rc), double(max_rc)));
  };
  return "rc " + std::to_string(rc(-velocity.y())) + " " + std::to_string(rc(velocity.x())) + " " +
         std::to_string(rc(velocity.z())) + " 0";
}

std::string command_line(const CommandStep& s) {
  auto vec = [](const Vec3& v) { return "[" + number(v.x()) + "," + number(v.y()) + "," + number(v.z()) + "]"; };
  return "{\"k\":" + std::to_string(s.k) + ",\"t\":" + number(s.t) + ",\"dt\":" + number(s.dt) + ",\"u1\":" + vec(s.u[0]) +
         ",\"u2\":" + vec(s.u[1]) + "}\n";
}

CommandSink::CommandSink(CommandOutputConfig config) : config_(std::move(config)) {
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd_ < 0) throw std::runtime_error("cannot open a UDP socket for commands: " + std::string(std::strerror(errno)));
  const bool tello = config_.format == CommandOutputConfig::Format::tello;
  for (int i = 0; i < 2; ++i) {
    addresses_[i] = (tello ? config_.tellos[i] : config_.to).sockaddr();
  }
  if (tello)
    for (int i = 0; i < 2; ++i) send_to(i, "command");  // enter SDK mode; the drone answers "ok", which we ignore
}

CommandSink::~CommandSink() {
  if (fd_ >= 0) ::close(fd_);
}

bool CommandSink::send_to(int which, const std::string& text) {
  const ssize_t n = ::sendto(fd_, text.data(), text.size(), MSG_DONTWAIT,
                             reinterpret_cast<const sockaddr*>(&addresses_[which]), sizeof(sockaddr_in));
  if (n == static_cast<ssize_t>(text.size())) {
    ++counts_.sent;
    return true;
  }
  ++counts_.failed;
  return false;
}

void CommandSink::send(const CommandStep& step) {
  CommandStep s = step;
  if (!s.u[0].allFinite() || !s.u[1].allFinite()) {
    ++counts_.not_finite;
    s.u = {Vec3::Zero(), Vec3::Zero()};
  }
  if (config_.format == CommandOutputConfig::Format::json) {
    send_to(0, command_line(s));
  } else {
    for (int i = 0; i < 2; ++i) send_to(i, tello_rc(s.u[i] / s.dt, config_.rc_per_mps, config_.max_rc));
  }
}

std::string CommandSink::describe() const {
  if (config_.format == CommandOutputConfig::Format::json)
    return "commands as JSON lines to udp " + config_.to.host + ":" + std::to_string(config_.to.port);
  return "commands as Tello rc to " + config_.tellos[0].host + ":" + std::to_string(config_.tellos[0].port) + " and " +
         config_.tellos[1].host + ":" + std::to_string(config_.tellos[1].port);
}

}  // namespace encircle
