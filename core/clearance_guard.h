#pragma once
// Beyond the paper: the clearance b by construction. (19) keeps b between the circle and the farthest target, but
// the agents are not on the circle: they trail their points, converge onto a new radius one factor (1 + beta) a
// step, and the speed limit clips them; the targets move on before the agents arrive. The guard checks where the
// commands will actually put each agent at k + 1 against every place a target can be by then, and raises r
// (which moves each agent's point, and so its command, outwards) until that clearance is at least b.
#include "core/controller.h"
#include "core/radius.h"
#include "core/types.h"

#include <array>
#include <cmath>
#include <vector>

namespace encircle {

/// The least planar distance from `next` (an agent at k + 1) to the places, less each place's margin and the
/// distance `target_step` every target may still move; +inf without places, -inf with a target placed nowhere.
double next_clearance(const Vec3& next, const std::vector<TargetPlace>& places, double target_step);

struct GuardedRadius {
  double radius;     ///< r0, or the least level above it that assures b
  double clearance;  ///< the agents' least next_clearance at `radius`
  bool assured;      ///< clearance >= b
};

/// The least r = r0 + n q (n >= 0, r <= r_limit) whose next positions keep `b`; r0 when none does (a larger
/// circle that does not assure b is no better a circle). `next_positions(r)` is x_i + u_i(r) after the speed limit.
/// At most kGuardLevels radii are tried (a multiple of q apart when the span holds more): a step's cost is bounded
/// whatever the gains.
constexpr int kGuardLevels = 64;
template <class NextPositions>
GuardedRadius guard_radius(const NextPositions& next_positions, double r0, double q, double r_limit, double b,
                           const std::vector<TargetPlace>& places, double target_step) {
  const auto clearance_at = [&](double r) {
    const std::array<Vec3, 2> next = next_positions(r);
    return std::min(next_clearance(next[0], places, target_step), next_clearance(next[1], places, target_step));
  };
  const double at_r0 = clearance_at(r0);
  if (at_r0 >= b || !(q > 0)) return {r0, at_r0, at_r0 >= b};
  const double levels = std::floor((r_limit - r0) / q + 1e-9);
  const double stride = levels > kGuardLevels ? q * std::ceil(levels / kGuardLevels) : q;
  for (int n = 1; n <= kGuardLevels && r0 + n * stride <= r_limit + 1e-9; ++n)
    if (const double c = clearance_at(r0 + n * stride); c >= b) return {r0 + n * stride, c, true};
  return {r0, at_r0, false};
}

struct SteeredCommand {
  Vec3 u;            ///< the command kept
  double clearance;  ///< its next_clearance
  bool changed;      ///< u is not the one asked for
  bool fenced;       ///< the kept candidate was cut at the geofence
};

/// Decision (steer clear): where no circle keeps b (both agents start on one side of the group, and the DASC sends
/// one of them straight through it to the far side), the agent's own command is replaced by the one, within the
/// speed limit, that keeps b and ends nearest where (18) wanted it (x + `wanted`, before the speed limit): it goes
/// round the group instead of through it. Candidates: 32 headings at 4 speeds, and standing still, each cut at the
/// geofence. Where none keeps b, the one that keeps the most.
SteeredCommand steer_clear(const Vec3& x, const Vec3& commanded, const Vec3& wanted, double max_step, double b,
                           const std::vector<TargetPlace>& places, double target_step, const Geofence& fence);

}  // namespace encircle
