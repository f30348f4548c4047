#pragma once
// The paper's estimator: FWNN displacement prediction (12)-(13) and recursive least squares (14)-(15), in the
// causal order of ALGORITHM.md §2.3-2.6.
#include "core/center_estimator.h"
#include "core/center_rls.h"
#include "core/fwnn.h"

namespace encircle {

class PaperEstimator final : public CenterEstimator {
 public:
  PaperEstimator(const Gains& g, const Vec3& center, const Vec3& displacement);
  using CenterEstimator::step;
  EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance,
                     const CentreProjection& across) override;
  void set_gains(const Gains& g) override;
  bool differences_psi() const override { return true; }

  const Fwnn& fwnn() const { return fwnn_; }

 private:
  Gains g_;
  Fwnn fwnn_;
  CenterRls rls_;
  bool started_ = false;
  bool have_psi_prev_ = false;
  double psi_prev_ = 0.0;
  double dpsi_last_ = 0.0;       ///< last observed displacement output, the FWNN's input (§2.6)
  Vec3 p12_prev_ = Vec3::Zero();
  Vec3 center_prev_;             ///< C_hat(k-1)
  Vec3 h_prev_;                  ///< h_hat(k-1)
};

}  // namespace encircle
