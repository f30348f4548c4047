#pragma once
// What the loop asks of a target-centre estimator, whichever it is: one step on the scalar measurement
// psi(k) = p12(k)^T C(k) (9), giving C_hat(k) and the predicted displacement h_hat(k) the controller feeds forward.
#include "core/gains.h"
#include "core/types.h"

#include <cmath>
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

/// A second scalar measurement of the centre beside psi, value = direction^T C with its variance [m^2] (beyond the
/// paper: the centre across the agents' line from the targets' mirror images, target_images.h). No variance: none.
struct CentreProjection {
  Vec3 direction = Vec3::Zero();
  double value = 0.0;
  double variance = std::numeric_limits<double>::quiet_NaN();
  bool usable() const {
    return variance > 0.0 && std::isfinite(variance) && std::isfinite(value) && direction.allFinite() &&
           direction.squaredNorm() > 0.0;
  }
};

class CenterEstimator {
 public:
  virtual ~CenterEstimator() = default;
  /// psi_variance for "the gains' own": kalman_measurement_noise squared (the IMM's learnt from its innovations,
  /// never below a tenth of that: imm_estimator.cpp).
  static constexpr double kGainsPsiVariance = std::numeric_limits<double>::quiet_NaN();
  /// One step. `measured` false: no psi this step (a range was missing); predict only. `psi_variance` [m^4]: how
  /// uncertain this psi is where the ranges say so (a camera's range error grows with the range); the filters
  /// weigh psi by it, the paper's RLS has no noise model and ignores it. `across`: a second measurement on a step
  /// that is measured; the filters take it after psi, the paper's RLS ignores it.
  virtual EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance,
                             const CentreProjection& across) = 0;
  EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance) {
    return step(p12, psi, measured, psi_variance, CentreProjection{});
  }
  EstimatorStep step(const Vec3& p12, double psi, bool measured) { return step(p12, psi, measured, kGainsPsiVariance); }
  virtual void set_gains(const Gains& g) = 0;
  /// Whether step() takes `across`: the loop forms it only for an estimator that does.
  virtual bool takes_across() const { return false; }
  /// Whether step() weighs psi by psi_variance (the paper's RLS takes every psi alike): the loop gives such an
  /// estimator measurements that are weak but honest about it.
  virtual bool weighs_psi() const { return false; }
  /// Whether step() learns the centre's motion from psi(k) - psi(k-1) (the paper's displacement output, §2.3):
  /// two psi in a row must then be of the same targets, or their centres' offset reads as motion.
  virtual bool differences_psi() const { return false; }

 protected:
  /// The variance a filter corrects with: psi_variance where given (> 0), else kalman_measurement_noise squared.
  static double psi_variance_or_gains(const Gains& g, double psi_variance) {
    return psi_variance > 0.0 ? psi_variance : g.kalman_measurement_noise * g.kalman_measurement_noise;
  }
};

/// The estimator named by g.estimator, starting from C_hat = center and h_hat = displacement.
std::unique_ptr<CenterEstimator> make_estimator(const Gains& g, const Vec3& center, const Vec3& displacement);

}  // namespace encircle
