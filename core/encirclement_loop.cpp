#include "core/encirclement_loop.h"

#include "core/controller.h"
#include "core/displacement_output.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace encircle {

bool Frame::range_ok(int agent, std::size_t target) const {
  const std::size_t idx = agent * target_count() + target;
  return range_valid[idx] != 0 && std::isfinite(ranges[idx]) && ranges[idx] >= 0.0;
}

EncirclementLoop::EncirclementLoop(const Gains& gains, const LoopSetup& setup)
    : gains_(gains), gamma_(setup.target_weights), fwnn_(gains), rls_(gains), radius_(gains),
      center_prev_(setup.center_estimate) {}

void EncirclementLoop::set_gains(const Gains& gains) {
  gains_ = gains;
  fwnn_.set_gains(gains);
  rls_.set_gains(gains);
  radius_.set_gains(gains);
}

StepResult EncirclementLoop::step(const Frame& f) {
  StepResult out;
  out.k = f.k;
  out.t = f.t;
  const std::size_t m = gamma_.size();
  if (!f.agents[0].allFinite() || !f.agents[1].allFinite() || f.target_count() != m ||
      f.range_valid.size() != f.ranges.size()) {
    // Nothing trustworthy to compute with: repeat the last result, flagged, and keep the state untouched.
    out = last_;
    out.k = f.k;
    out.t = f.t;
    out.flags |= kInputRejected;
    return out;
  }
  const Vec3& x1 = f.agents[0];
  const Vec3& x2 = f.agents[1];
  const Vec3 p12 = x1 - x2;  // §2.1

  bool measured = m > 0;
  double psi = 0.0;
  for (std::size_t j = 0; j < m && measured; ++j) {
    measured = f.range_ok(0, j) && f.range_ok(1, j);
    if (measured) psi += gamma_[j] * target_output(x1, x2, f.range(0, j), f.range(1, j));  // (8)-(9)
  }
  out.psi = measured ? psi : std::numeric_limits<double>::quiet_NaN();
  out.displacement_output = std::numeric_limits<double>::quiet_NaN();

  const Vec3 center_prediction = started_ ? Vec3(center_prev_ + h_prev_) : center_prev_;  // C_pred, §2.5

  if (measured && have_psi_prev_) {  // §2.3-2.4
    const double dpsi = gains_.displacement_output == DisplacementOutputMode::raw
                            ? displacement_output_raw(psi, psi_prev_)
                            : displacement_output_compensated(psi, psi_prev_, p12, p12_prev_, center_prediction);
    if (std::isfinite(dpsi)) {
      fwnn_.train(dpsi - p12_prev_.dot(h_prev_), p12_prev_);  // (12) on the observable residual p12^T e_h
      dpsi_last_ = dpsi;
      out.displacement_output = dpsi;
      out.flags |= kFwnnTrained;
    }
  }

  Vec3 center = measured ? rls_.correct(center_prediction, p12, psi) : center_prediction;  // (14)-(15)
  if (!center.allFinite()) center = center_prediction.allFinite() ? center_prediction : center_prev_;
  Vec3 h = fwnn_.predict(dpsi_last_);  // (13)
  if (!h.allFinite()) h.setZero();

  double radius;
  if (measured) {
    out.radius_requirement = radius_requirement(f, center, gains_.conservative_mirror);
    radius = radius_.update(out.radius_requirement);  // (19)
  } else {
    out.radius_requirement = last_.radius_requirement;
    radius = radius_.hold();
    out.flags |= kRadiusHeld;
  }

  const double psi_k = fwnn_.step_condition_psi(p12);
  const double a_psi = gains_.alpha * psi_k;
  if (!(a_psi * (2.0 - a_psi) > 0.0)) out.flags |= kFwnnStepConditionViolated;

  out.upsilon = preset_trajectory(radius, gains_.rho, f.k, x1, center);
  const Commands cmd = dasc(f.agents, center, out.upsilon, h, gains_.beta, gains_.max_step);  // (18)
  out.commands = cmd.u;
  if (cmd.saturated[0]) out.flags |= kAgent1Saturated;
  if (cmd.saturated[1]) out.flags |= kAgent2Saturated;
  if (measured) out.flags |= kMeasurementUsed;

  out.center_estimate = center;
  out.displacement_prediction = h;
  out.radius = radius;
  out.covariance = rls_.covariance();

  // Errors, ALGORITHM.md §3.
  out.errors_from_truth = f.has_truth;
  const std::array<Vec3, 2>& xs = f.has_truth ? f.agents_true : f.agents;
  const Vec3 c_ref = f.has_truth ? f.center_true : center;
  const Vec3 p1c = xs[0] - c_ref, p2c = xs[1] - c_ref;
  out.as_error = p1c + p2c;
  out.agent_errors = {p1c + out.upsilon, p2c - out.upsilon};
  double clearance = std::numeric_limits<double>::infinity();
  if (f.has_truth) {
    out.center_error = f.center_true - center;                      // (16)
    out.displacement_error = f.center_displacement_true - h;
    for (const Vec3& s : f.targets_true)
      for (const Vec3& x : xs) clearance = std::min(clearance, (x - s).norm());
  } else {
    for (std::size_t j = 0; j < m; ++j)
      for (int i = 0; i < 2; ++i)
        if (f.range_ok(i, j)) clearance = std::min(clearance, f.range(i, j));
  }
  out.clearance = clearance;
  if (clearance < gains_.b) out.flags |= kClearanceUnderB;

  // Carry the state into step k+1.
  started_ = true;
  have_psi_prev_ = measured;
  if (measured) psi_prev_ = psi;
  p12_prev_ = p12;
  center_prev_ = center;
  h_prev_ = h;
  last_ = out;
  return out;
}

}  // namespace encircle
