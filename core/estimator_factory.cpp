// The one place that knows every centre estimator by its gains.estimator name (core/center_estimator.h).
#include "core/center_estimator.h"
#include "core/imm_estimator.h"
#include "core/kalman_estimator.h"
#include "core/paper_estimator.h"

namespace encircle {

std::unique_ptr<CenterEstimator> make_estimator(const Gains& g, const Vec3& center, const Vec3& displacement) {
  switch (g.estimator) {
    case EstimatorKind::kalman: return std::make_unique<KalmanEstimator>(g, center, displacement);
    case EstimatorKind::imm: return std::make_unique<ImmEstimator>(g, center, displacement);
    case EstimatorKind::paper: break;
  }
  return std::make_unique<PaperEstimator>(g, center, displacement);
}

}  // namespace encircle
