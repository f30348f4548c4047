#pragma once
// Recursive least squares on the scalar measurement psi = p12^T C (14)-(15), with a bounded covariance.
#include "core/gains.h"
#include "core/types.h"

namespace encircle {

class CenterRls {
 public:
  explicit CenterRls(const Gains& g);
  void set_gains(const Gains& g);

  /// C_hat(k) = C_pred + K_s(k) (psi(k) - p12(k)^T C_pred) (14); updates xi (15).
  Vec3 correct(const Vec3& center_prediction, const Vec3& p12, double psi);

  const Mat3& covariance() const { return xi_; }

 private:
  void bound_covariance();
  void bound_block(int i, int j);  ///< clamps the eigenvalues of the 2x2 block on axes i, j

  Gains g_;
  Mat3 xi_;
};

}  // namespace encircle
