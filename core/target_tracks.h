#pragma once
// Each target's own position, tracked from the ranges that reach it, so that a step on which some targets are
// not ranged by both agents still measures the centre (beyond the paper, docs/decisions.md "Partial ranges").
//
// Target j ranged by both agents gives psi_j = p12^T s_j (8): the same scalar measurement the centre gets from
// (9), of one target. Each track is the constant-velocity Kalman filter of kalman_estimator.h on it (the gains'
// kalman_* noises), with the variance of psi_j from its ranges, so a target keeps its own walk while it is hidden,
// its uncertainty grows, and a far target's range counts for less. The tracks are not the centre estimate: they
// stand in for a target's psi_j on a step it is not ranged, p12^T s_hat_j.
//
// Beyond psi_j, a track also takes what else the step says of its target (docs/decisions.md, "What a track
// learns besides psi_j"): the target's place across the agents' line where its mirror images are told apart
// (target_images.h), and a range from one agent alone where the other's camera missed it. Without these a target
// ranged by one agent for tens of steps walked on at a velocity only psi had ever corrected, and its error went
// into the centre.
#include "core/gains.h"
#include "core/kalman_estimator.h"
#include "core/types.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <optional>
#include <vector>

namespace encircle {

class TargetTracks {
 public:
  /// A track is "located" while the standard deviation of its ground-plane position is at most this, in every
  /// direction: the error a shape may carry into the centre, weighted by gamma_j (a fraction of the group's size).
  static constexpr double kLocatedStd = 0.25;  // [m]

  TargetTracks(const Gains& g, std::size_t targets, const Vec3& start);
  void set_gains(const Gains& g);

  /// The variance of psi_j (8) from ranges l1, l2 [m^4]: psi_j moves by l1 dl1 - l2 dl2, and a range's error
  /// grows with the range (a camera's with its square; kRangeRelativeStd of it here), on top of the
  /// estimator's own measurement noise.
  static constexpr double kRangeRelativeStd = 0.01;
  static double psi_variance(const Gains& g, double l1, double l2);
  /// One range's share of psi_j's variance `psi_var` from ranges l1, l2 (l2 = 0 for a range alone) [m^2]: psi_j
  /// moves by l1 dl1 - l2 dl2.
  static double range_variance(double psi_var, double l1, double l2) {
    return psi_var / std::max(l1 * l1 + l2 * l2, 1e-12);
  }

  /// A target ranged by one agent alone this step: that agent's position, the range [m] and its variance [m^2].
  struct LoneRange {
    int agent = -1;  ///< -1: none
    double range = 0.0, variance = 0.0;
  };
  /// What a step says of each target besides psi_j; either may be empty (size 0).
  struct Besides {
    std::vector<CentreProjection> across;  ///< n^T s_j, where its images were told apart this step
    std::vector<LoneRange> lone;           ///< where one agent alone ranged it
    std::array<Vec3, 2> agents{Vec3::Zero(), Vec3::Zero()};  ///< of the ranges' step
    double target_height = 0.0;            ///< the targets' height taken for a lone range's ground distance
  };

  /// One step of every track: predicted, and corrected on psi_j = p12^T s_j (8) with its variance where ranged[j],
  /// then on its place across the line where given; a target not ranged by both, on a lone range where given.
  void step(const Vec3& p12, const std::vector<double>& psi_j, const std::vector<double>& psi_var,
            const std::vector<std::uint8_t>& ranged, const Besides& besides);
  void step(const Vec3& p12, const std::vector<double>& psi_j, const std::vector<double>& psi_var,
            const std::vector<std::uint8_t>& ranged) {
    step(p12, psi_j, psi_var, ranged, Besides{});
  }

  /// The range from `agent` to target j that the track predicts for the next step, the target at `target_height`,
  /// and the variance of that prediction [m^2] (the track's predicted spread along the range's direction in the
  /// ground plane); none while the track is not located or the target is within kLoneMinGround of the agent.
  struct ExpectedRange {
    double range = 0.0, variance = 0.0;
  };
  std::optional<ExpectedRange> expected_range(std::size_t j, const Vec3& agent, double target_height) const;

  bool located(std::size_t j) const { return planar_std_[j] <= kLocatedStd; }
  bool all_located() const;
  const Vec3& position(std::size_t j) const { return positions_[j]; }
  /// The largest standard deviation of target j's ground-plane position [m].
  double planar_std(std::size_t j) const { return planar_std_[j]; }

 private:
  /// A lone range nearer than this in the ground plane is not taken: its direction is not known well enough.
  static constexpr double kLoneMinGround = 0.3;  // [m]
  /// Target j's lone range as a scalar measurement direction^T s_j, linearised about its track's prediction.
  std::optional<CentreProjection> lone_range(std::size_t j, const Besides& besides) const;

  std::vector<KalmanEstimator> filters_;
  std::vector<Vec3> positions_;
  std::vector<double> planar_std_;
};

}  // namespace encircle
