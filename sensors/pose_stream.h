#pragma once
// Pose streams from an external SLAM or motion-capture process (issue 4, docs/sources.md): one JSON line per
// pose, `{"body": "agent1", "t": 12.31, "p": [x, y, z]}`, and per body a time-ordered buffer that is resampled
// onto the loop's clock by interpolation only. Late, duplicated and out-of-order poses are counted, not used.
#include "core/types.h"

#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <string_view>

namespace encircle {

constexpr std::size_t kMaxPoseLineBytes = 1024;  ///< a longer datagram or line is refused unread
constexpr std::size_t kMaxBodyNameBytes = 64;

struct PosePacket {
  std::string body;  ///< [A-Za-z0-9_.-]{1,64}
  double t = 0.0;    ///< seconds on the sender's clock, finite, 0 <= t < 1e10
  Vec3 p = Vec3::Zero();  ///< metres, each |coordinate| <= kMaxMetres
};

/// Parses one line; on failure returns nullopt and says why in `error` (never throws).
std::optional<PosePacket> parse_pose_packet(std::string_view line, std::string& error);

/// One body's recent poses in time order.
class PoseTrack {
 public:
  enum class Added { used, duplicate, out_of_order };
  /// `horizon`: poses older than the newest by more than this are forgotten (bounded memory).
  explicit PoseTrack(double horizon = 10.0, std::size_t max_poses = 100'000) : horizon_(horizon), max_poses_(max_poses) {}

  Added add(double t, const Vec3& p);
  /// Position at `t` by linear interpolation between the poses around it; none outside the poses held, or
  /// across a gap longer than `max_gap` (never extrapolates).
  std::optional<Vec3> at(double t, double max_gap) const;
  std::optional<double> newest() const { return poses_.empty() ? std::nullopt : std::optional(poses_.back().t); }
  std::size_t size() const { return poses_.size(); }

 private:
  struct Pose { double t; Vec3 p; };
  double horizon_;
  std::size_t max_poses_;
  std::deque<Pose> poses_;
};

}  // namespace encircle
