#include "net/udp_address.h"

#include "json/json_read.h"

#include <arpa/inet.h>

#include <cstdlib>

namespace encircle {

sockaddr_in UdpAddress::sockaddr() const {
  sockaddr_in s{};
  s.sin_family = AF_INET;
  s.sin_port = htons(port);
  ::inet_pton(AF_INET, host.c_str(), &s.sin_addr);
  return s;
}

std::optional<UdpAddress> parse_udp_address(std::string_view text, int lowest_port, std::string& why) {
  const std::string s(text);
  const auto colon = s.rfind(':');
  if (colon == std::string::npos) {
    why = "\"" + s + "\" is not host:port";
    return std::nullopt;
  }
  const std::string host = s.substr(0, colon), port = s.substr(colon + 1);
  in_addr probe{};
  if (::inet_pton(AF_INET, host.c_str(), &probe) != 1) {
    why = "\"" + host + "\" is not an IPv4 address";
    return std::nullopt;
  }
  char* end = nullptr;
  const long p = std::strtol(port.c_str(), &end, 10);
  if (port.empty() || *end != '\0' || p < lowest_port || p > 65535) {
    why = "\"" + port + "\" is not a port " + std::to_string(lowest_port) + "..65535";
    return std::nullopt;
  }
  return UdpAddress{host, static_cast<unsigned short>(p)};
}

UdpAddress read_udp_address(const nlohmann::json& j, const std::string& path, int lowest_port) {
  if (!j.is_string()) throw json_read::Error(path, "expected \"host:port\", got " + json_read::type_name(j));
  std::string why;
  const auto a = parse_udp_address(j.get<std::string>(), lowest_port, why);
  if (!a) throw json_read::Error(path, why);
  return *a;
}

}  // namespace encircle
