#pragma once
// Commands out to whatever flies the agents (issue 4, docs/sources.md "Command output"): after each step the
// loop's u_1, u_2 go out over UDP, either as one JSON line per step for an external flight stack or as DJI Tello
// SDK `rc` velocity commands. Sending never blocks the loop: a datagram that cannot go is counted, not retried.
#include "core/types.h"
#include "net/udp_address.h"

#include <nlohmann/json.hpp>
#include <netinet/in.h>

#include <array>
#include <cstdint>
#include <memory>
#include <string>

namespace encircle {

struct CommandOutputConfig {
  enum class Format { json, tello };
  Format format = Format::json;
  UdpAddress to;                       ///< json: where the lines go
  std::array<UdpAddress, 2> tellos{};  ///< tello: one drone per agent (the SDK listens on port 8889)
  double rc_per_mps = 100.0;           ///< tello: rc units per m/s of commanded velocity
  int max_rc = 50;                     ///< tello: |rc| is clamped to this (the SDK takes -100..100)
};

/// The "commands" block of a rig file (docs/sources.md); throws json_read::Error naming the key.
CommandOutputConfig parse_command_output(const nlohmann::json& j, const std::string& path);

struct CommandStep {
  std::int64_t k = 0;
  double t = 0.0;   ///< seconds since step 0
  double dt = 0.1;  ///< seconds per step: u_i / dt is the velocity asked for
  std::array<Vec3, 2> u{Vec3::Zero(), Vec3::Zero()};  ///< metres this step, world frame
};

struct CommandSinkCounts {
  std::uint64_t sent = 0;      ///< datagrams handed to the network
  std::uint64_t failed = 0;    ///< datagrams the socket refused (full buffer, no route)
  std::uint64_t not_finite = 0;  ///< steps whose commands were not finite: sent as zero (hover)
};

/// Tello `rc a b c d` for a world-frame velocity: the drone took off facing +x with +y to its left and z up;
/// a is right (+) / left, b forward, c up, d yaw (always 0: the method commands positions, not heading).
std::string tello_rc(const Vec3& velocity, double rc_per_mps, int max_rc);
/// The JSON line for one step: {"k":..,"t":..,"dt":..,"u1":[x,y,z],"u2":[x,y,z]}.
std::string command_line(const CommandStep& step);

class CommandSink {
 public:
  /// Opens the socket; throws std::runtime_error naming the address when it cannot. Tello: sends "command"
  /// to each drone at once, which puts it into SDK mode.
  explicit CommandSink(CommandOutputConfig config);
  ~CommandSink();
  CommandSink(const CommandSink&) = delete;
  CommandSink& operator=(const CommandSink&) = delete;

  void send(const CommandStep& step);
  CommandSinkCounts counts() const { return counts_; }
  std::string describe() const;

 private:
  bool send_to(int which, const std::string& text);
  CommandOutputConfig config_;
  int fd_ = -1;
  std::array<sockaddr_in, 2> addresses_{};  ///< agent 1, agent 2 (json: both the same)
  CommandSinkCounts counts_;
};

}  // namespace encircle
