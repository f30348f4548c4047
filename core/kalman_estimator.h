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

 private:
  Gains g_;
  Vec6 x_;   ///< [C_hat, h_hat]
  Mat6 p_;
  bool started_ = false;
};

}  // namespace encircle
