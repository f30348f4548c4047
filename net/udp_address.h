#pragma once
// UDP addresses as people write them, "host:port" with an IPv4 host, for the pose streams that come in
// (sensors/pose_stream.h) and the commands that go out (uplink/command_sink.h), and whether one stays on this
// machine (the server lets no client start a rig that reaches beyond it).
#include <netinet/in.h>
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>

namespace encircle {

struct UdpAddress {
  std::string host = "127.0.0.1";  ///< IPv4, dotted
  unsigned short port = 0;

  std::string text() const { return host + ":" + std::to_string(port); }
  /// 127.0.0.0/8: the datagrams never leave this machine.
  bool loopback() const { return host.rfind("127.", 0) == 0; }
  sockaddr_in sockaddr() const;
};

/// "host:port" with an IPv4 host and a port from `lowest_port` (0: any free one may be asked for) to 65535.
/// Empty, with the reason in `why`, when it is not.
[[nodiscard]] std::optional<UdpAddress> parse_udp_address(std::string_view text, int lowest_port, std::string& why);
/// The same from a file's JSON value (a rig's "listen", a command block's "to"); throws json_read::Error naming
/// `path`.
UdpAddress read_udp_address(const nlohmann::json& j, const std::string& path, int lowest_port);

}  // namespace encircle
