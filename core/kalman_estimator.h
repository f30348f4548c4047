#pragma once
// Beyond the paper: a constant-velocity Kalman filter on the state [C, h] with the paper's own scalar
// measurement psi = p12^T C (9). The paper's FWNN barely learns (its wavelet scale makes eta ~ 1e-3), so its
// estimate lags moving targets; this filter estimates the centre's velocity from the same measurements.
#include "core/center_estimator.h"

#include <Eigen/Core>

namespace encircle {

class KalmanEstimator final : public CenterEstimator {
 public:
  KalmanEstimator(const Gains& g, const Vec3& center, const Vec3& displacement);
  EstimatorStep step(const Vec3& p12, double psi, bool measured) override;
  /// The same with the variance of this psi [m^4] in place of gains.kalman_measurement_noise squared.
  EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance);
  void set_gains(const Gains& g) override { g_ = g; }

  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  const Mat6& covariance() const { return p_; }

 private:
  void bound();

  Gains g_;
  Vec6 x_;   ///< [C_hat, h_hat]
  Mat6 p_;
  bool started_ = false;
};

}  // namespace encircle
