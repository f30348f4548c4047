#include "core/center_estimator.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

namespace encircle {

CenterRls::CenterRls(const Gains& g)
    : g_(g), xi_(Mat3::Identity() * g.initial_covariance), eig_min_(g.initial_covariance),
      eig_max_(g.initial_covariance) {}

void CenterRls::set_gains(const Gains& g) {
  g_ = g;
  bound_covariance();
}

Vec3 CenterRls::correct(const Vec3& center_prediction, const Vec3& p12, double psi) {
  const double th1 = g_.forgetting, th2 = g_.information;
  const Vec3 xi_p = xi_ * p12;
  const Vec3 gain = xi_p / (th1 * th2 + p12.dot(xi_p));          // K_s(k) (15-1)
  const double innovation = psi - p12.dot(center_prediction);     // e_out = psi(k) - psi_hat(k) (14)
  xi_ = (xi_ - gain * xi_p.transpose()) / th1;                    // (15-2) by the matrix inversion lemma
  bound_covariance();
  return center_prediction + gain * innovation;                   // (14)
}

void CenterRls::bound_covariance() {
  // Decision (bounded covariance): a direction p12 never visits (z, when agents and centre share a height)
  // grows by 1/th1 per step and overflows in ~300 steps at th1 = 0.1. Keep xi symmetric and clamp its
  // eigenvalues into [covariance_min, covariance_max]; directions that are excited are untouched.
  xi_ = (0.5 * (xi_ + xi_.transpose())).eval();  // eval: the transpose aliases xi_
  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(xi_);
  Vec3 lambda = eig.eigenvalues();
  eig_min_ = lambda.minCoeff();
  eig_max_ = lambda.maxCoeff();
  if (!(eig_min_ >= g_.covariance_min && eig_max_ <= g_.covariance_max)) {
    // A NaN eigenvalue (from a non-finite input) resets that direction to the upper bound: unknown.
    for (int i = 0; i < 3; ++i)
      lambda[i] = std::isfinite(lambda[i]) ? std::clamp(lambda[i], g_.covariance_min, g_.covariance_max)
                                           : g_.covariance_max;
    const Mat3& v = eig.eigenvectors();
    if (v.allFinite()) {
      xi_ = v * lambda.asDiagonal() * v.transpose();
      xi_ = (0.5 * (xi_ + xi_.transpose())).eval();  // eval: the transpose aliases xi_
    } else {
      xi_ = Mat3::Identity() * g_.covariance_max;
      lambda.setConstant(g_.covariance_max);
    }
    eig_min_ = lambda.minCoeff();
    eig_max_ = lambda.maxCoeff();
  }
}

}  // namespace encircle
