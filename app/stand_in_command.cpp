#include "app/stand_in_command.h"

#include "json/json_read.h"
#include "net/udp_address.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"
#include "app/cli_args.h"

#include <nlohmann/json.hpp>
#include <opencv2/videoio.hpp>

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
#include <thread>

namespace encircle {

namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

void help(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle stand-in --scenario FILE --poses HOST:PORT --commands HOST:PORT [--cameras HOST:PORT]\n"
               "                        [--steps N] [--timeout S]\n"
               "A simulated world standing in for motion capture and the flight stack of a pose-stream rig\n"
               "(docs/sources.md): it sends the true pose of agent1, agent2 and target1..M as UDP JSON lines to\n"
               "--poses at each step, listens for the loop's command lines on --commands, and flies the agents\n"
               "by them, one step per command. Poses are sent again every 0.2 s until a command arrives.\n"
               "  --cameras HOST:PORT  also send each agent's camera view as H.264 over UDP, as a Tello does on port\n"
               "                11111: agent 1 to PORT, agent 2 to PORT+1. The scenario needs a camera sensor\n"
               "                (\"sensor\": {\"type\": \"camera\"}); rigs/camera-standin.json reads the two streams.\n"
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

/// Agent i's camera as an H.264 elementary stream in UDP datagrams, as a Tello sends it (tello_h264_pipeline).
class CameraStreams {
 public:
  bool open(const UdpAddress& first, const CameraSensorSpec& spec, double fps, std::string& why) {
    for (int i = 0; i < 2; ++i) {
      writers_[i].open(tello_h264_pipeline(first.host, first.port + i), cv::CAP_GSTREAMER, 0, fps,
                       cv::Size(spec.width, spec.height), false);
      if (!writers_[i].isOpened()) {
        why = "cannot start the H.264 stream to udp " + first.host + ":" + std::to_string(first.port + i) +
              " (GStreamer's x264enc, h264parse and udpsink: Debian's gstreamer1.0-plugins-ugly, -bad and -good)";
        return false;
      }
    }
    return true;
  }
  void send(const CameraSensor& camera) {
    for (int i = 0; i < 2; ++i)
      if (!camera.image(i).empty()) {
        writers_[i].write(camera.image(i));
        ++images_;
      }
  }
  std::uint64_t images() const { return images_; }

 private:
  std::array<cv::VideoWriter, 2> writers_;
  std::uint64_t images_ = 0;
};

}  // namespace

std::string tello_h264_pipeline(const std::string& host, int port) {
  return "appsrc ! videoconvert ! x264enc tune=zerolatency speed-preset=ultrafast bitrate=4000 key-int-max=10 ! "
         "video/x-h264,stream-format=byte-stream ! h264parse config-interval=-1 ! "
         "chopmydata min-size=1460 max-size=1460 step-size=1 ! udpsink host=" + host + " port=" + std::to_string(port) +
         " sync=false";
}

int stand_in_command(const std::vector<std::string>& args) {
  std::string scenario_path, poses_text, commands_text, cameras_text;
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
    else if (a == "--cameras") cameras_text = v;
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
  std::optional<UdpAddress> cameras_to;
  if (!cameras_text.empty()) {
    std::string why;
    cameras_to = parse_udp_address(cameras_text, 1, why);
    if (!cameras_to || cameras_to->port == 65535) {
      std::fprintf(stderr, "encircle stand-in: --cameras '%s': %s\n", cameras_text.c_str(),
                   cameras_to ? "agent 2's stream goes to PORT+1, so PORT is at most 65534" : why.c_str());
      return 2;
    }
  }
  Scenario scenario;
  try {
    scenario = load_scenario(scenario_path);
  } catch (const json_read::Error& e) {
    std::fprintf(stderr, "encircle stand-in: %s\n", e.what());
    return 1;
  }
  if (cameras_to && !scenario.camera) {
    std::fprintf(stderr, "encircle stand-in: --cameras needs a scenario with a camera sensor (\"sensor\": {\"type\": "
                         "\"camera\"}, docs/scenario-format.md); %s has none\n", scenario_path.c_str());
    return 2;
  }
  CameraStreams streams;
  if (cameras_to) {
    std::string why;
    if (!streams.open(*cameras_to, *scenario.camera, 1.0 / scenario.dt, why)) {
      std::fprintf(stderr, "encircle stand-in: %s\n", why.c_str());
      return 1;
    }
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
  // Cameras stream at 1/dt whatever the loop does (a reader that opens late still gets key frames, and a rig has
  // an image for its first step), and the world moves in real time with them: a command that comes early waits
  // for its step's time, as a drone flies it no faster.
  const auto frame_period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(scenario.dt));
  auto last_step = Clock::now(), next_frame = Clock::now();
  auto send_images = [&] {
    if (!cameras_to) return;
    streams.send(*world.camera());
    next_frame = Clock::now() + frame_period;
  };
  std::uint64_t resent = 0, ignored = 0;
  double clearance_min = std::numeric_limits<double>::infinity();
  send_poses();
  send_images();
  auto last_command = Clock::now(), last_send = Clock::now();
  char buf[2048];
  while (world.k() < last) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    const auto now = Clock::now();
    if (cameras_to && now >= next_frame) send_images();
    if (n > 0) {
      const auto command = parse_command_line(std::string(buf, static_cast<std::size_t>(n)));
      if (!command || command->first != world.k()) {
        ++ignored;  // not a command line, or one for another step (a repeat, or from before a restart)
        continue;
      }
      if (cameras_to) std::this_thread::sleep_until(last_step + frame_period);
      world.apply(command->second);
      last_step = Clock::now();
      send_images();
      const Frame& f = world.frame();
      for (int i = 0; i < 2; ++i)
        for (const Vec3& s : f.targets_true) clearance_min = std::min(clearance_min, (f.agents_true[i] - s).norm());
      last_command = last_send = Clock::now();
      send_poses();
      continue;
    }
    if (now - last_command > std::chrono::duration<double>(timeout)) {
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
  json summary = {{"steps", world.k()}, {"clearance_min", clearance_min}, {"poses_resent", resent},
                  {"datagrams_ignored", ignored}};
  if (cameras_to) summary["camera_images_sent"] = streams.images();
  std::printf("%s\n", summary.dump(2).c_str());
  return 0;
}

}  // namespace encircle
