#pragma once
// Beyond the paper: where each target is across the agents' line. psi_j (8) places target j along p12; its two
// ranges place it, in the plane, at one of two mirror images across the agents' line. The image the target is
// at keeps near where it was a step before, while the other, its reflection across a line that turns rho pi a
// step, jumps: so the image is resolved by continuity, and the centre's component across the line, n^T C, is
// measured too (docs/decisions.md, "the centre across the agents' line").
#include "core/types.h"

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

namespace encircle {

/// The agents' line in the plane, with the targets taken at one height: what each target's mirror images are
/// measured from. None with the agents one above the other (no line) or no finite height.
struct AgentsLine {
  Eigen::Vector2d from;    ///< agent 2 in the plane
  Eigen::Vector2d along;   ///< unit, agent 2 to agent 1
  Eigen::Vector2d across;  ///< unit, along turned a quarter left
  double length = 0.0;     ///< the agents' distance in the plane
  double dz1 = 0.0, dz2 = 0.0;  ///< each agent's height above the targets'
};
std::optional<AgentsLine> agents_line(const Vec3& x1, const Vec3& x2, double target_height);

/// Where a target ranged l1 from agent 1 and l2 from agent 2 can be in the plane: the two intersections of the
/// ranges' circles at the targets' height (one when they touch; circles that miss give their nearest points),
/// mirror images across the line; `along` from agent 2 and `off` the line, with the ground-plane ranges.
struct MirrorImages {
  std::array<Eigen::Vector2d, 2> at;  ///< at[0] on the `across` side, at[1] its mirror image
  double along = 0.0, off = 0.0;
  double ground1 = 0.0, ground2 = 0.0;
};
MirrorImages mirror_images(const AgentsLine& line, double l1, double l2);

class TargetImages {
 public:
  explicit TargetImages(std::size_t targets);

  /// An image is taken when the other is farther from where the target should be by this factor (and the noise).
  static constexpr double kDecisive = 2.0;
  /// A target unresolved for longer than this many steps is found again from two steps' images alone.
  static constexpr int kMaxCoastSteps = 10;

  /// The unit vector across the agents' line in the plane, and each target's n^T s_j with its variance [m^2]
  /// (a target resolved to one image: its ranges' noise; not told apart this step but resolved lately: its
  /// carried-on place held to the interval between its images, the interval's half-width counted as its spread).
  /// valid[j] false: no value for target j this step (never resolved, or not ranged).
  struct Across {
    Vec3 direction = Vec3::Zero();
    std::vector<double> value, variance;
    std::vector<std::uint8_t> valid;
    std::vector<std::uint8_t> told_apart;  ///< valid from this step's images alone (not carried on)
    /// Where the line is, n^T x for x on it, and how far from it each target ranged this step is (its images'
    /// half-distance, `off`): what the ranges alone say across the line, told apart or not.
    double line = 0.0;
    std::vector<double> off;
  };

  /// One step from the agents' positions of the ranges' step, the height taken for the targets (C_hat's, as the
  /// radius reads (19)), each target's ranges and whether both agents ranged it, and each range's variance.
  const Across& step(const Vec3& x1, const Vec3& x2, double target_height, const std::vector<double>& l1,
                     const std::vector<double>& l2, const std::vector<std::uint8_t>& ranged,
                     const std::vector<double>& range_variance);

  /// Whether target j's image is resolved (the last step it was ranged).
  bool resolved(std::size_t j) const { return resolved_[j] != 0; }

 private:
  using Vec2 = Eigen::Vector2d;
  std::vector<std::array<Vec2, 2>> before_;  ///< each target's two images at the step before
  std::vector<std::uint8_t> before_valid_;
  std::vector<Vec2> at_;                     ///< each target's image when it was last resolved
  std::vector<Vec2> velocity_;               ///< its step between resolutions, smoothed
  std::vector<int> coast_;                   ///< steps since (at most kMaxCoastSteps + 1)
  std::vector<std::uint8_t> resolved_;
  double residual_ = 0.0;                    ///< mean square distance of the images taken from their prediction
  static constexpr double kResidualWeight = 0.05;
  Across out_;
};

}  // namespace encircle
