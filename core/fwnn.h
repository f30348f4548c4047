#pragma once
// Fuzzy wavelet neural network that predicts the target-centre displacement h (12)-(13).
#include "core/gains.h"
#include "core/types.h"

#include <vector>

namespace encircle {

class Fwnn {
 public:
  explicit Fwnn(const Gains& g);

  /// Adopt new parameters; a change of rules or sets starts the weights again from zero.
  void set_gains(const Gains& g);

  /// h_hat(k) (13) for input dpsi; remembers eta and the basis for the next train().
  Vec3 predict(double dpsi);

  /// Gradient step (12) on the previous prediction: residual = dpsi(k-1) - p12(k-1)^T h_hat(k-1).
  void train(double residual, const Vec3& p12_prev);

  /// psi_k = |p12|^2 eta^2 sum basis^2 of the last prediction, for the per-step condition of (28).
  double step_condition_psi(const Vec3& p12) const;

  double wavelet(double dpsi) const;  ///< eta
  /// Normalised rule firing strengths (sum to 1) for input dpsi, written into out (size rules).
  void basis(double dpsi, std::vector<double>& out) const;
  double center(int rule, int set) const;  ///< c_{iota,i}, rule and set counted from 0

  const std::vector<Vec3>& weights() const { return weights_; }
  std::vector<Vec3>& weights() { return weights_; }

 private:
  Gains g_;
  std::vector<Vec3> weights_;   ///< w_iota in R^3, zero at start
  std::vector<double> basis_;   ///< basis of the last predict()
  double eta_ = 0.0;            ///< eta of the last predict()
};

}  // namespace encircle
