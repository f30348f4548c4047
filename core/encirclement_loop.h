#pragma once
// The paper's estimate-control loop, one step at a time (ALGORITHM.md §2), composed of the units beside it.
#include "core/center_estimator.h"
#include "core/fwnn.h"
#include "core/gains.h"
#include "core/radius.h"
#include "core/types.h"

#include <vector>

namespace encircle {

struct LoopSetup {
  Vec3 center_estimate = Vec3::Zero();  ///< C_hat(0) before the first correction
  std::vector<double> target_weights;   ///< gamma_j, sum 1; size M
};

/// Missing ranges (masked or non-finite) never reach the arithmetic. On such a step:
/// - the estimator predicts only: C_hat(k) = C_hat(k-1) + h_hat(k-1), xi is held;
/// - no displacement output is formed, so the FWNN neither trains on this step nor on the next (dpsi needs two
///   consecutive measured psi); it keeps predicting from the last observed dpsi;
/// - the radius is held at r(k-1) (b before any measurement);
/// - the controller runs on the predicted centre, so the agents keep circling.
/// psi_j needs both agents' ranges to target j and psi sums over every target, so one missing range makes the
/// whole step a prediction step: a partial sum would measure the centre of a different set of targets.
class EncirclementLoop {
 public:
  EncirclementLoop(const Gains& gains, const LoopSetup& setup);

  StepResult step(const Frame& frame);

  /// New gains from the next step on. Precondition: !has_errors(validate(gains)).
  void set_gains(const Gains& gains);
  const Gains& gains() const { return gains_; }

  const Mat3& covariance() const { return rls_.covariance(); }
  const Fwnn& fwnn() const { return fwnn_; }
  int radius_changes() const { return radius_.changes(); }
  std::size_t target_count() const { return gamma_.size(); }

 private:
  Gains gains_;
  std::vector<double> gamma_;
  Fwnn fwnn_;
  CenterRls rls_;
  RadiusRule radius_;

  bool started_ = false;
  bool have_psi_prev_ = false;
  double psi_prev_ = 0.0;
  double dpsi_last_ = 0.0;       ///< last observed displacement output, the FWNN's input (§2.6)
  Vec3 p12_prev_ = Vec3::Zero();
  Vec3 center_prev_;             ///< C_hat(k-1)
  Vec3 h_prev_ = Vec3::Zero();   ///< h_hat(k-1)
  StepResult last_;
};

}  // namespace encircle
