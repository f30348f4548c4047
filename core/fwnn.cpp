#include "core/fwnn.h"

#include <algorithm>
#include <cmath>

namespace encircle {

Fwnn::Fwnn(const Gains& g) : g_(g), weights_(g.rules, Vec3::Zero()), basis_(g.rules, 1.0 / g.rules) {}

void Fwnn::set_gains(const Gains& g) {
  if (g.rules != g_.rules || g.sets != g_.sets) {
    weights_.assign(g.rules, Vec3::Zero());
    basis_.assign(g.rules, 1.0 / g.rules);
    eta_ = 0.0;
  }
  g_ = g;
}

double Fwnn::center(int rule, int set) const {
  // c_{iota,i} = sigma - varrho (i + (iota - 1) nu), i = 1..nu; for l = 1 this is theta_i = dpsi - sigma + varrho i.
  return g_.sigma - g_.varrho * ((set + 1) + rule * g_.sets);
}

double Fwnn::wavelet(double dpsi) const {
  const double z = g_.wavelet_scale * dpsi - g_.wavelet_scale;
  return -z * std::exp(-0.5 * z * z);  // mother wavelet, §V of the paper
}

void Fwnn::basis(double dpsi, std::vector<double>& out) const {
  out.resize(g_.rules);
  if (g_.rules == 1) {
    // One rule normalised over itself is exactly 1 (exp(e - e) / exp(e - e)), wherever dpsi is: the paper's l = 1.
    out[0] = 1.0;
    return;
  }
  // Firing = product of Gaussians = exp(sum of exponents); work with the exponents so that an input far from
  // every centre does not underflow every rule to 0 and leave 0/0.
  const double inv_two_var = 1.0 / (2.0 * g_.spread * g_.spread);
  double best = -INFINITY;
  for (int r = 0; r < g_.rules; ++r) {
    double exponent = 0.0;
    for (int i = 0; i < g_.sets; ++i) {
      const double d = dpsi - center(r, i);
      exponent -= d * d * inv_two_var;
    }
    out[r] = exponent;
    best = std::max(best, exponent);
  }
  double sum = 0.0;
  for (double& v : out) sum += (v = std::exp(v - best));
  for (double& v : out) v /= sum;
}

Vec3 Fwnn::predict(double dpsi) {
  if (!std::isfinite(dpsi)) dpsi = 0.0;
  eta_ = wavelet(dpsi);
  basis(dpsi, basis_);
  Vec3 h = Vec3::Zero();
  for (int r = 0; r < g_.rules; ++r) h += eta_ * basis_[r] * weights_[r];  // (13)
  return h;
}

void Fwnn::train(double residual, const Vec3& p12_prev) {
  if (!std::isfinite(residual)) return;
  for (int r = 0; r < g_.rules; ++r)
    weights_[r] += g_.alpha * residual * eta_ * basis_[r] * p12_prev;  // (12), -alpha dJ/dw with J from (10)
}

double Fwnn::step_condition_psi(const Vec3& p12) const {
  double sum_sq = 0.0;
  for (double v : basis_) sum_sq += v * v;
  return p12.squaredNorm() * eta_ * eta_ * sum_sq;
}

}  // namespace encircle
