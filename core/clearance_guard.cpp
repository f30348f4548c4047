#include "core/clearance_guard.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace encircle {

double next_clearance(const Vec3& next, const std::vector<TargetPlace>& places, double target_step) {
  double least = std::numeric_limits<double>::infinity();
  const Eigen::Vector2d at(next.x(), next.y());
  for (const TargetPlace& p : places) {
    // A target placed nowhere (the agents coincide in the plane: its ranges give a circle, not two points) can
    // not be kept clear of.
    if (p.count == 0) return -std::numeric_limits<double>::infinity();
    for (int i = 0; i < p.count; ++i) least = std::min(least, (at - p.at[static_cast<std::size_t>(i)]).norm() - p.margin);
  }
  return least - target_step;
}

SteeredCommand steer_clear(const Vec3& x, const Vec3& commanded, const Vec3& wanted, double max_step, double b,
                           const std::vector<TargetPlace>& places, double target_step, const Geofence& fence) {
  SteeredCommand kept{commanded, next_clearance(x + commanded, places, target_step), false, false};
  if (kept.clearance >= b) return kept;
  const Vec3 goal = x + wanted;
  double kept_miss = std::numeric_limits<double>::infinity();  // how far from the goal the kept command ends
  const auto consider = [&](Vec3 u) {
    const bool fenced = fence_in(x, u, fence, max_step);
    const double c = next_clearance(x + u, places, target_step);
    const double miss = (x + u - goal).norm();
    const bool better = c >= b ? (kept.clearance < b || miss < kept_miss) : (kept.clearance < b && c > kept.clearance);
    if (better) kept = {u, c, true, fenced}, kept_miss = miss;
  };
  consider(Vec3(0.0, 0.0, commanded.z()));
  constexpr int kHeadings = 32;
  for (int h = 0; h < kHeadings; ++h) {
    const double a = 2.0 * M_PI * h / kHeadings;
    for (const double share : {1.0, 0.75, 0.5, 0.25}) {
      // The height command is kept as (18) asked (the clearance is planar); the planar part takes the speed left.
      const double planar = std::sqrt(std::max(0.0, max_step * max_step - commanded.z() * commanded.z())) * share;
      consider(Vec3(planar * std::cos(a), planar * std::sin(a), commanded.z()));
    }
  }
  return kept;
}

}  // namespace encircle
