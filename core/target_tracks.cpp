#include "core/target_tracks.h"

#include "core/symmetric_2x2.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace encircle {

TargetTracks::TargetTracks(const Gains& g, std::size_t targets, const Vec3& start)
    : filters_(targets, KalmanEstimator(g, start, Vec3::Zero())), positions_(targets, start),
      planar_std_(targets, std::numeric_limits<double>::infinity()) {}

void TargetTracks::set_gains(const Gains& g) {
  for (KalmanEstimator& f : filters_) f.set_gains(g);
}

double TargetTracks::psi_variance(const Gains& g, double l1, double l2) {
  const double e = kRangeRelativeStd;
  return g.kalman_measurement_noise * g.kalman_measurement_noise + e * e * (l1 * l1 * l1 * l1 + l2 * l2 * l2 * l2);
}

void TargetTracks::step(const Vec3& p12, const std::vector<double>& psi_j, const std::vector<double>& psi_var,
                        const std::vector<std::uint8_t>& ranged) {
  const bool group_seen = std::any_of(ranged.begin(), ranged.end(), [](std::uint8_t r) { return r != 0; });
  for (std::size_t j = 0; j < filters_.size(); ++j) {
    if (group_seen) filters_[j].keep_velocity();  // the coast is for a group unseen (kalman_estimator.h)
    const EstimatorStep s = filters_[j].step(p12, psi_j[j], ranged[j] != 0, psi_var[j]);
    positions_[j] = s.center;
    // The spread along the ground plane's worst direction.
    const Mat3& c = s.covariance;
    planar_std_[j] = std::sqrt(std::max(0.0, symmetric_eigenvalues(c(0, 0), c(0, 1), c(1, 1)).high));
  }
}

bool TargetTracks::all_located() const {
  return std::all_of(planar_std_.begin(), planar_std_.end(), [](double s) { return s <= kLocatedStd; });
}

}  // namespace encircle
