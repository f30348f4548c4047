#include "core/paper_estimator.h"

#include "core/displacement_output.h"

#include <cmath>

namespace encircle {

PaperEstimator::PaperEstimator(const Gains& g, const Vec3& center, const Vec3& displacement)
    : g_(g), fwnn_(g), rls_(g), center_prev_(center), h_prev_(displacement) {}

void PaperEstimator::set_gains(const Gains& g) {
  g_ = g;
  fwnn_.set_gains(g);
  rls_.set_gains(g);
}

EstimatorStep PaperEstimator::step(const Vec3& p12, double psi, bool measured, double, const CentreProjection&) {
  EstimatorStep out;
  const Vec3 center_prediction = started_ ? Vec3(center_prev_ + h_prev_) : center_prev_;  // C_pred, §2.5

  if (measured && have_psi_prev_) {  // §2.3-2.4
    const double dpsi = g_.displacement_output == DisplacementOutputMode::raw
                            ? displacement_output_raw(psi, psi_prev_)
                            : displacement_output_compensated(psi, psi_prev_, p12, p12_prev_, center_prediction);
    if (std::isfinite(dpsi)) {
      fwnn_.train(dpsi - p12_prev_.dot(h_prev_), p12_prev_);  // (12) on the observable residual p12^T e_h
      dpsi_last_ = dpsi;
      out.displacement_output = dpsi;
      out.trained = true;
    }
  }

  Vec3 center = measured ? rls_.correct(center_prediction, p12, psi) : center_prediction;  // (14)-(15)
  if (!center.allFinite()) center = center_prediction.allFinite() ? center_prediction : center_prev_;
  Vec3 h = fwnn_.predict(dpsi_last_);  // (13)
  if (!h.allFinite()) h.setZero();

  const double a_psi = g_.alpha * fwnn_.step_condition_psi(p12);
  out.step_condition_violated = !(a_psi * (2.0 - a_psi) > 0.0);
  out.center = center;
  out.displacement = h;
  out.covariance = rls_.covariance();

  started_ = true;
  have_psi_prev_ = measured;
  if (measured) psi_prev_ = psi;
  p12_prev_ = p12;
  center_prev_ = center;
  h_prev_ = h;
  return out;
}

}  // namespace encircle
