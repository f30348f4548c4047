#include "core/target_tracks.h"

#include "core/symmetric_2x2.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

namespace encircle {
namespace {

/// Where a track's prediction lies from `agent` in the ground plane: the unit towards it and how far; none nearer
/// than `nearest`, where the direction is not known well enough.
struct PlanarBearing {
  Eigen::Vector2d unit;
  double distance;
};
std::optional<PlanarBearing> bearing_of_prediction(const KalmanEstimator& f, const Vec3& agent, double nearest) {
  const Eigen::Vector2d d = f.predicted_center().head<2>() - agent.head<2>();
  const double distance = d.norm();
  if (!(distance > nearest)) return std::nullopt;
  return PlanarBearing{d / distance, distance};
}

}  // namespace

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
                        const std::vector<std::uint8_t>& ranged, const Besides& besides) {
  const bool group_seen = std::any_of(ranged.begin(), ranged.end(), [](std::uint8_t r) { return r != 0; });
  for (std::size_t j = 0; j < filters_.size(); ++j) {
    KalmanEstimator& f = filters_[j];
    if (group_seen) f.keep_velocity();  // the coast is for a group unseen (kalman_estimator.h)
    EstimatorStep s;
    if (ranged[j]) {
      const CentreProjection across = j < besides.across.size() ? besides.across[j] : CentreProjection{};
      s = f.step(p12, psi_j[j], true, psi_var[j], across);
    } else if (const std::optional<CentreProjection> lone = lone_range(j, besides)) {
      s = f.step(lone->direction, lone->value, true, lone->variance);
    } else {
      s = f.step(p12, psi_j[j], false, psi_var[j]);
    }
    positions_[j] = s.center;
    // The spread along the ground plane's worst direction.
    const Mat3& c = s.covariance;
    planar_std_[j] = std::sqrt(std::max(0.0, symmetric_eigenvalues(c(0, 0), c(0, 1), c(1, 1)).high));
  }
}

std::optional<CentreProjection> TargetTracks::lone_range(std::size_t j, const Besides& besides) const {
  if (j >= besides.lone.size() || !located(j)) return std::nullopt;
  const LoneRange& r = besides.lone[j];
  if (r.agent < 0 || r.agent > 1 || !(r.range > 0.0) || !(r.variance > 0.0)) return std::nullopt;
  // The range in the ground plane, with the target at the height taken for the targets, as the mirror images are
  // (target_images.h): the tracks' own height is never measured with the agents at one height.
  const Vec3& x = besides.agents[static_cast<std::size_t>(r.agent)];
  const double dz = x.z() - besides.target_height;
  const double ground_sq = r.range * r.range - dz * dz;
  if (!(ground_sq > kLoneMinGround * kLoneMinGround)) return std::nullopt;
  const double ground = std::sqrt(ground_sq);
  // Linearised about the prediction: |s - x| ~ u^T s - u^T x with u the unit from x to the predicted s in the
  // plane. Taken only while the track is located: its spread (at most kLocatedStd) against its distance keeps the
  // linearisation's error a few millimetres.
  const std::optional<PlanarBearing> bearing = bearing_of_prediction(filters_[j], x, kLoneMinGround);
  if (!bearing) return std::nullopt;
  CentreProjection out;
  out.direction = Vec3(bearing->unit.x(), bearing->unit.y(), 0.0);
  out.value = ground + out.direction.dot(Vec3(x.x(), x.y(), 0.0));
  out.variance = r.variance * (r.range * r.range) / ground_sq;  // d ground = (l / ground) d l
  if (!std::isfinite(out.value) || !std::isfinite(out.variance)) return std::nullopt;
  return out;
}

std::optional<TargetTracks::ExpectedRange> TargetTracks::expected_range(std::size_t j, const Vec3& agent,
                                                                        double target_height) const {
  if (j >= filters_.size() || !located(j)) return std::nullopt;
  const KalmanEstimator& f = filters_[j];
  const std::optional<PlanarBearing> bearing = bearing_of_prediction(f, agent, kLoneMinGround);
  if (!bearing) return std::nullopt;
  const Eigen::Vector2d& u = bearing->unit;
  const double ground = bearing->distance;
  const double dz = agent.z() - target_height;
  ExpectedRange out;
  out.range = std::hypot(ground, dz);
  // d range = (ground / range) d ground, and d ground = u^T d s in the plane.
  const double along = u.dot(f.predicted_covariance().topLeftCorner<2, 2>() * u);
  out.variance = along * (ground * ground) / (out.range * out.range);
  if (!std::isfinite(out.range) || !std::isfinite(out.variance)) return std::nullopt;
  return out;
}

bool TargetTracks::all_located() const {
  return std::all_of(planar_std_.begin(), planar_std_.end(), [](double s) { return s <= kLocatedStd; });
}

}  // namespace encircle
