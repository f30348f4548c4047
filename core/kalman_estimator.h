#pragma once
// Beyond the paper: a constant-velocity Kalman filter on the state [C, h] with the paper's own scalar
// measurement psi = p12^T C (9). The paper's FWNN barely learns (its wavelet scale makes eta ~ 1e-3), so its
// estimate lags moving targets; this filter estimates the centre's velocity from the same measurements.
#include "core/center_estimator.h"

#include <Eigen/Core>

#include <cmath>

namespace encircle {

/// Keeps a filter's state usable: P symmetric, each variance at most covariance_max (scaled back by a diagonal
/// congruence, which keeps P positive semidefinite; a direction the measurements never see, z with the agents at
/// one height, grows by its noise every step), a non-finite row of P reset to covariance_max, a non-finite x to 0.
template <int N>
void bound_state(Eigen::Matrix<double, N, N>& p, Eigen::Matrix<double, N, 1>& x, double covariance_max) {
  p = (0.5 * (p + p.transpose())).eval();
  for (int i = 0; i < N; ++i) {
    if (!std::isfinite(p(i, i)) || !p.row(i).allFinite()) {
      p.row(i).setZero();
      p.col(i).setZero();
      p(i, i) = covariance_max;
    } else if (p(i, i) > covariance_max) {
      const double s = std::sqrt(covariance_max / p(i, i));
      p.row(i) *= s;
      p.col(i) *= s;
    }
  }
  if (!x.allFinite()) x.setZero();
}

// A coast: after kCoastSteps steps without a measurement (a camera that lost every marker, a group out of view),
// each further step keeps kCoastDecay of the estimated displacement (and, in the IMM, of its change). A
// constant-velocity prediction would otherwise walk the estimate on for as long as the gap lasts (at dusk 2 m from
// the group, on a velocity learned from sparse steps), while the targets it stood for may have stopped or turned;
// with the decay the walk beyond the first second is at most 9 steps' worth of the last displacement. The
// covariance still grows as at constant velocity, so the loop's clearance keeps widening for what is not known.
// Ten steps (a second at the paper's rate) leave a short dropout's prediction as it was: every suite scenario
// without cameras runs bit for bit as before (docs/decisions.md, "Partial ranges"). The per-target tracks
// (target_tracks.h) are this filter and coast only while the whole group is unseen: a pedestrian hidden behind
// another walks on beside it (keep_velocity()), and its track's growing spread ends its use after about 4 s.
constexpr int kCoastSteps = 10;
constexpr double kCoastDecay = 0.9;

class KalmanEstimator final : public CenterEstimator {
 public:
  KalmanEstimator(const Gains& g, const Vec3& center, const Vec3& displacement);
  using CenterEstimator::step;
  EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance,
                     const CentreProjection& across) override;
  bool takes_across() const override { return true; }
  bool weighs_psi() const override { return true; }
  void set_gains(const Gains& g) override { g_ = g; }

  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  const Mat6& covariance() const { return p_; }
  /// This step the filter's own target is not measured but others of its group are: no coast begins.
  void keep_velocity() { unmeasured_steps_ = 0; }
  /// Where the next step's prediction puts C, before its correction (the coast's decay included): the point a
  /// measurement that is not linear in C is linearised about.
  Vec3 predicted_center() const {
    if (!started_) return x_.head<3>();
    return x_.head<3>() + (unmeasured_steps_ >= kCoastSteps ? kCoastDecay : 1.0) * x_.tail<3>();
  }
  /// The covariance of predicted_center(), as the next step's prediction makes it (before its correction).
  Mat3 predicted_covariance() const;

 private:
  Gains g_;
  Vec6 x_;   ///< [C_hat, h_hat]
  Mat6 p_;
  bool started_ = false;
  int unmeasured_steps_ = 0;  ///< since the last correction, for the coast
};

}  // namespace encircle
