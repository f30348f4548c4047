#pragma once
// What the loop asks of a target-centre estimator, whichever it is: one step on the scalar measurement
// psi(k) = p12(k)^T C(k) (9), giving C_hat(k) and the predicted displacement h_hat(k) the controller feeds forward.
#include "core/gains.h"
#include "core/types.h"

#include <limits>
#include <memory>

namespace encircle {

struct EstimatorStep {
  Vec3 center = Vec3::Zero();        ///< C_hat(k)
  Vec3 displacement = Vec3::Zero();  ///< h_hat(k), the predicted C(k+1) - C(k)
  Mat3 covariance = Mat3::Zero();    ///< uncertainty of C_hat(k)
  double displacement_output = std::numeric_limits<double>::quiet_NaN();  ///< dpsi(k-1), when one was formed
  bool trained = false;              ///< the displacement model learned this step
  bool step_condition_violated = false;  ///< the FWNN's per-step condition of (28) failed
};

class CenterEstimator {
 public:
  virtual ~CenterEstimator() = default;
  /// One step. `measured` false: no psi this step (a range was missing); predict only.
  virtual EstimatorStep step(const Vec3& p12, double psi, bool measured) = 0;
  virtual void set_gains(const Gains& g) = 0;
};

/// The estimator named by g.estimator, starting from C_hat = center and h_hat = displacement.
std::unique_ptr<CenterEstimator> make_estimator(const Gains& g, const Vec3& center, const Vec3& displacement);

}  // namespace encircle
