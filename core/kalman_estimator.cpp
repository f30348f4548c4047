#include "core/kalman_estimator.h"

#include <cmath>

namespace encircle {

KalmanEstimator::KalmanEstimator(const Gains& g, const Vec3& center, const Vec3& displacement) : g_(g) {
  x_ << center, displacement;
  p_.setZero();
  p_.topLeftCorner<3, 3>() = Mat3::Identity() * (g.kalman_initial_center_std * g.kalman_initial_center_std);
  const double v = g.kalman_velocity_noise * 10.0;  // unknown motion at the start: ten steps' worth of noise
  p_.bottomRightCorner<3, 3>() = Mat3::Identity() * v * v;
}

Mat3 KalmanEstimator::predicted_covariance() const {
  if (!started_) return p_.topLeftCorner<3, 3>();
  const Mat3 pch = p_.topRightCorner<3, 3>();
  const double qc = g_.kalman_position_noise * g_.kalman_position_noise;
  return p_.topLeftCorner<3, 3>() + pch + pch.transpose() + p_.bottomRightCorner<3, 3>() + qc * Mat3::Identity();
}

EstimatorStep KalmanEstimator::step(const Vec3& p12, double psi, bool measured, double psi_variance,
                                    const CentreProjection& across) {
  psi_variance = psi_variance_or_gains(g_, psi_variance);
  if (started_) {
    if (unmeasured_steps_ >= kCoastSteps) x_.tail<3>() *= kCoastDecay;  // the coast (kalman_estimator.h)
    // Predict: C(k) = C(k-1) + h(k-1), h(k) = h(k-1) + noise.
    x_.head<3>() += x_.tail<3>();
    const Mat3 pcc = p_.topLeftCorner<3, 3>(), pch = p_.topRightCorner<3, 3>(), phh = p_.bottomRightCorner<3, 3>();
    const double qc = g_.kalman_position_noise * g_.kalman_position_noise;
    const double qh = g_.kalman_velocity_noise * g_.kalman_velocity_noise;
    p_.topLeftCorner<3, 3>() = pcc + pch + pch.transpose() + phh + qc * Mat3::Identity();
    p_.topRightCorner<3, 3>() = pch + phh;
    p_.bottomLeftCorner<3, 3>() = (pch + phh).transpose();
    p_.bottomRightCorner<3, 3>() = phh + qh * Mat3::Identity();
  }
  started_ = true;
  // Correct on one scalar measurement value = direction^T C, H = [direction^T, 0]; the Joseph form keeps P
  // symmetric positive semidefinite.
  const auto correct = [&](const Vec3& direction, double value, double r) {
    Vec6 h;
    h << direction, Vec3::Zero();
    const Vec6 ph = p_ * h;
    const double s = h.dot(ph) + r;
    if (!(s > 0 && std::isfinite(s))) return;
    const Vec6 k = ph / s;
    const Vec6 updated = x_ + k * (value - h.dot(x_));
    if (!updated.allFinite()) return;
    x_ = updated;
    const Mat6 a = Mat6::Identity() - k * h.transpose();
    p_ = (a * p_ * a.transpose() + r * k * k.transpose()).eval();
  };
  const bool corrected = measured && p12.allFinite() && std::isfinite(psi);
  if (corrected) {
    correct(p12, psi, psi_variance);  // psi = p12^T C (9)
    if (across.usable()) correct(across.direction, across.value, across.variance);
  }
  unmeasured_steps_ = corrected ? 0 : unmeasured_steps_ + 1;
  bound_state(p_, x_, g_.covariance_max);
  EstimatorStep out;
  out.center = x_.head<3>();
  out.displacement = x_.tail<3>();
  out.covariance = p_.topLeftCorner<3, 3>();
  out.trained = measured;
  return out;
}

}  // namespace encircle
