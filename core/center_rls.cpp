#include "core/center_rls.h"

#include "core/symmetric_2x2.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

namespace encircle {

CenterRls::CenterRls(const Gains& g)
    : g_(g), xi_(Mat3::Identity() * g.initial_covariance) {}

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

namespace {

/// All eigenvalues of the symmetric m are > 0, by its leading principal minors (Sylvester). Cheap, and false
/// for NaN, so any doubt falls through to the eigendecomposition.
bool positive_definite(const Mat3& m) {
  const double d2 = m(0, 0) * m(1, 1) - m(0, 1) * m(0, 1);
  return m(0, 0) > 0.0 && d2 > 0.0 && m.determinant() > 0.0;
}

}  // namespace

void CenterRls::bound_covariance() {
  // Decision (bounded covariance): a direction p12 never visits (z, when agents and centre share a height)
  // grows by 1/th1 per step and overflows in ~300 steps at th1 = 0.1. Keep xi symmetric and clamp its
  // eigenvalues into [covariance_min, covariance_max]; directions that are excited are untouched.
  const double lo = g_.covariance_min, hi = g_.covariance_max;
  xi_ = (0.5 * (xi_ + xi_.transpose())).eval();  // eval: the transpose aliases xi_

  // An axis whose row is exactly zero off the diagonal is an eigenvector: clamp it alone and bound the 2x2
  // block of the other two in closed form. The planar case keeps z so for ever, and needs no 3x3 solver.
  for (int a = 2; a >= 0; --a) {
    const int i = a == 0 ? 1 : 0, j = a == 2 ? 1 : 2;
    if (xi_(a, i) == 0.0 && xi_(a, j) == 0.0) {
      xi_(a, a) = std::isfinite(xi_(a, a)) ? std::clamp(xi_(a, a), lo, hi) : hi;
      bound_block(i, j);
      return;
    }
  }
  // Inside the bounds iff xi - lo I and hi I - xi are both positive definite.
  if (positive_definite(xi_ - lo * Mat3::Identity()) && positive_definite(hi * Mat3::Identity() - xi_)) return;

  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(xi_);
  Vec3 lambda = eig.eigenvalues();
  const Mat3& v = eig.eigenvectors();
  if (!lambda.allFinite() || !v.allFinite()) {  // from a non-finite input: every direction unknown again
    xi_ = Mat3::Identity() * hi;
    return;
  }
  for (int i = 0; i < 3; ++i) lambda[i] = std::clamp(lambda[i], lo, hi);
  xi_ = v * lambda.asDiagonal() * v.transpose();
  xi_ = (0.5 * (xi_ + xi_.transpose())).eval();
}

void CenterRls::bound_block(int i, int j) {
  const double lo = g_.covariance_min, hi = g_.covariance_max;
  const double a = xi_(i, i), b = xi_(i, j), c = xi_(j, j);
  const auto [l1, l2] = symmetric_eigenvalues(a, b, c);  // l1 >= l2
  if (l2 >= lo && l1 <= hi) return;
  if (!std::isfinite(l1) || !std::isfinite(l2)) {
    xi_(i, i) = xi_(j, j) = hi;
    xi_(i, j) = xi_(j, i) = 0.0;
    return;
  }
  if (b == 0.0) {  // already diagonal
    xi_(i, i) = std::clamp(a, lo, hi);
    xi_(j, j) = std::clamp(c, lo, hi);
    return;
  }
  // Eigenvector of l1: (b, l1 - a) or (l1 - c, b); take the longer of the two for accuracy.
  Eigen::Vector2d v1(b, l1 - a), alt(l1 - c, b);
  if (alt.squaredNorm() > v1.squaredNorm()) v1 = alt;
  v1.normalize();
  const Eigen::Vector2d v2(-v1.y(), v1.x());
  const Eigen::Matrix2d block = std::clamp(l1, lo, hi) * v1 * v1.transpose() + std::clamp(l2, lo, hi) * v2 * v2.transpose();
  xi_(i, i) = block(0, 0);
  xi_(j, j) = block(1, 1);
  xi_(i, j) = xi_(j, i) = 0.5 * (block(0, 1) + block(1, 0));
}

}  // namespace encircle
