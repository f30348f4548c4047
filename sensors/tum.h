#pragma once
// TUM trajectory files (`timestamp tx ty tz qx qy qz qw`, seconds and metres, '#' comments): one pose stream
// per body. Shared by everything that turns recorded trajectories into ranges.
#include "core/types.h"

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace encircle {

/// what() is "FILE:LINE: problem".
class TrajectoryError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Trajectory {
  std::vector<double> t;  ///< seconds since the file's first pose, strictly increasing
  std::vector<Vec3> p;
  std::size_t duplicates = 0;    ///< poses with a timestamp already seen (the first one is kept)
  std::size_t out_of_order = 0;  ///< poses older than the one before them (dropped)

  double duration() const { return t.empty() ? 0.0 : t.back(); }
  /// Linear interpolation at time `at`; nothing outside [0, duration] (never extrapolates) or across a gap
  /// between poses longer than `max_gap` seconds.
  std::optional<Vec3> at(double time, double max_gap) const;
};

/// Reads a TUM file; throws TrajectoryError naming the line of the first malformed one. Limit: 64 MiB.
Trajectory load_tum(const std::filesystem::path& file);

}  // namespace encircle
