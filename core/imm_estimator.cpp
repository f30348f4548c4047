#include "core/imm_estimator.h"
#include "core/kalman_estimator.h"

#include <algorithm>
#include <cmath>

namespace encircle {
namespace {

using Mat3s = Eigen::Matrix3d;  // one axis of [C, h, a]
using Vec9 = ImmEstimator::Vec9;
using Mat9 = ImmEstimator::Mat9;

// The 9x9 matrix acting as `per_axis` on each of x, y, z: state order [C(3), h(3), a(3)].
Mat9 on_every_axis(const Mat3s& per_axis) {
  Mat9 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.block<3, 3>(3 * r, 3 * c) = per_axis(r, c) * Mat3::Identity();
  return m;
}

// A model's probability never falls below this: a model that a run of steps ruled out must still be able to
// take over when the group starts (or stops) manoeuvring, and exp() of a large innovation would reach 0.
constexpr double kLeastModeProbability = 1e-6;

// No estimate of a centre, displacement or acceleration is further than this from the origin [m]: a correction that
// would put one there came from garbage, and the spreads of the models' estimates (squared in the mixing) must not
// overflow.
constexpr double kLargestEstimate = 1e7;

// psi's noise where the source does not give it (ranges without a stated error): estimated from the innovations
// (Mehra's innovation-based adaptive estimation: the mean of nu^2 less its predicted part h^T P h), as an
// exponential mean over about 1 / kPsiNoiseRate corrections after the first kPsiNoiseWarmUp. The filter corrects with
// kPsiVarianceMargin times that mean (the three models' mixture follows noise it underrates as manoeuvre) and never
// with less than kLeastPsiVariance of the gains' kalman_measurement_noise squared (ranges without noise still
// leave the models' own error). Measured on the suite (docs/decisions.md, "psi's noise learnt").
// A variance the source states (ranges from images) takes the same margin, and so does the across measurement's:
// a camera's errors have heavier tails than its range model states, and the mixture followed them as manoeuvre
// (docs/decisions.md, "A stated variance takes the margin too").
constexpr double kPsiNoiseRate = 0.03;
constexpr int kPsiNoiseWarmUp = 20;
constexpr double kPsiVarianceMargin = 2.5;
constexpr double kLeastPsiVariance = 0.1;
// A squared innovation counts for at most this many of its predicted variances (a 4-sigma gate), and the learnt
// variance stays below kLargestPsiVariance of the gains': one wild psi (a range from another room) multiplies the
// estimate by 2.5 at most (kPsiNoiseRate x kPsiNoiseGate x kPsiVarianceMargin = 1.2 of it added), and a filter
// thrown far off by it, whose innovations stay large until it is back, is not made deafer the further off it is.
constexpr double kPsiNoiseGate = 16.0;
constexpr double kLargestPsiVariance = 100.0;
// Corrections in a row beyond the gate with the learnt variance at its largest before the filter starts again.
constexpr int kLostCorrections = 3;

// P <- F P F^T + Q over F's nonzeros alone (at most 15 of 81): the step's largest cost, a fifth of the dense
// product.
template <typename Entries>
void predict_covariance(const Entries& f, const Mat9& p0, const Mat9& q, Mat9& out) {
  Mat9 fp = Mat9::Zero();
  for (const auto& [row, col, value] : f) fp.row(row) += value * p0.row(col);
  out = q;
  for (const auto& [row, col, value] : f) out.col(row) += value * fp.col(col);
}

}  // namespace

ImmEstimator::ImmEstimator(const Gains& g, const Vec3& center, const Vec3& displacement) : g_(g) {
  set_models();
  start_from(center, displacement);
}

void ImmEstimator::start_from(const Vec3& center, const Vec3& displacement) {
  const Gains& g = g_;
  Vec9 x0;
  x0 << center, displacement, Vec3::Zero();
  Mat9 p0 = Mat9::Zero();
  // The same prior as the Kalman filter's on [C, h]; a starts at 0 with ten steps' worth of its noise.
  const double v = g.kalman_velocity_noise * 10.0, a = g.imm_acceleration_noise * 10.0;
  p0.topLeftCorner<3, 3>() = Mat3::Identity() * (g.kalman_initial_center_std * g.kalman_initial_center_std);
  p0.block<3, 3>(3, 3) = Mat3::Identity() * v * v;
  p0.block<3, 3>(6, 6) = Mat3::Identity() * a * a;
  for (int j = 0; j < kModels; ++j) {
    x_[j] = x0;
    p_[j] = p0;
  }
  p_[kConstantVelocity].block<3, 3>(6, 6).setZero();  // its a is 0, known
  p_[kConstantAcceleration](8, 8) = 0.0;               // and a_z for both (set_models says why)
  // The turn holds a at 0 and starts omega at 0 with ten steps' worth of its noise.
  p_[kCoordinatedTurn].block<3, 3>(6, 6).setZero();
  const double w = g.imm_turn_rate_noise * 10.0;
  p_[kCoordinatedTurn](kTurnRate, kTurnRate) = w * w;
  mu_.fill(1.0 / static_cast<double>(kModels));
  psi_noise_ = PsiNoise{};
  beyond_gate_deaf_ = false;
  lost_corrections_ = 0;
}

void ImmEstimator::set_gains(const Gains& g) {
  g_ = g;
  set_models();
}

void ImmEstimator::set_models() {
  const double qc = g_.kalman_position_noise * g_.kalman_position_noise;
  const double qh = g_.kalman_velocity_noise * g_.kalman_velocity_noise;
  const double qa = g_.imm_acceleration_noise * g_.imm_acceleration_noise;
  // Constant velocity, as kalman_estimator.h: C(k) = C(k-1) + h(k-1), h(k) = h(k-1) + noise; a is held at 0.
  Mat3s f;
  f << 1, 1, 0,  //
      0, 1, 0,   //
      0, 0, 0;
  f_[kConstantVelocity] = on_every_axis(f);
  q_[kConstantVelocity] = on_every_axis(Eigen::Vector3d(qc, qh, 0.0).asDiagonal());
  // Constant acceleration, a's change white per step (the discrete Wiener-process acceleration model, one step as
  // the time unit): C(k) = C + h + a/2, h(k) = h + a, a(k) = a + w, with w entering as [1/2, 1, 1] w.
  f << 1, 1, 0.5,  //
      0, 1, 1,     //
      0, 0, 1;
  f_[kConstantAcceleration] = on_every_axis(f);
  const Eigen::Vector3d gamma(0.5, 1.0, 1.0);
  q_[kConstantAcceleration] = on_every_axis(gamma * gamma.transpose() * qa + Eigen::Vector3d(qc, 0.0, 0.0).asDiagonal().toDenseMatrix());
  // The acceleration is the ground plane's alone. With the agents at one height a_z is unobservable and its
  // variance would grow as k^3 to covariance_max; the few centimetres by which real agents' heights differ would
  // then read psi's noise into the height. With vertical excitation, where z is measured, the planar model is
  // the better one too (3d-excited: mean AS 8.8e-5 m against 1.2e-4 m with a_z).
  f_[kConstantAcceleration](8, 8) = 0.0;
  f_[kConstantAcceleration](2, 8) = f_[kConstantAcceleration](5, 8) = 0.0;
  q_[kConstantAcceleration].row(8).setZero();
  q_[kConstantAcceleration].col(8).setZero();
  // The coordinated turn: C(k) = C + h, h_xy(k) = R(omega) h_xy, omega(k) = omega + w, with a held at 0. Its
  // transition depends on h and omega, so it is linearised about each step's mixed estimate (predict_turn); here
  // only its noise: the constant-velocity model's on C and h, and omega's own.
  f_[kCoordinatedTurn].setZero();
  q_[kCoordinatedTurn] = q_[kConstantVelocity];
  q_[kCoordinatedTurn](kTurnRate, kTurnRate) = g_.imm_turn_rate_noise * g_.imm_turn_rate_noise;
  for (int j = 0; j < kModels; ++j) {
    nonzeros_[j].clear();
    for (int r = 0; r < 9; ++r)
      for (int c = 0; c < 9; ++c)
        if (f_[j](r, c) != 0.0) nonzeros_[j].push_back({r, c, f_[j](r, c)});
  }
}

EstimatorStep ImmEstimator::step(const Vec3& p12, double psi, bool measured, double psi_variance,
                                 const CentreProjection& across) {
  // A Markov switch: each model is left with imm_switch_probability a step, to each other model alike.
  const double stay = 1.0 - g_.imm_switch_probability, leave = g_.imm_switch_probability / (kModels - 1);
  std::array<double, kModels> predicted_mu = mu_;
  if (started_) {
    // The coast (kalman_estimator.h): the displacement, its change and its turn decay in every model alike.
    if (unmeasured_steps_ >= kCoastSteps)
      for (Vec9& x : x_) x.tail<6>() *= kCoastDecay;
    // Mixing: each model starts from the estimates of both, weighted by the chance it came from each.
    std::array<Vec9, kModels> x0;
    std::array<Mat9, kModels> p0;
    for (int j = 0; j < kModels; ++j) {
      double c = 0.0;
      std::array<double, kModels> w{};
      for (int i = 0; i < kModels; ++i) c += (w[i] = (i == j ? stay : leave) * mu_[i]);
      predicted_mu[j] = c;
      // As x_j plus weighted differences, not as a weighted sum: where the models agree (the height, which the
      // agents at one height never measure), the mixed estimate is theirs bit for bit. A weighted sum whose
      // weights round to 1 + 1e-16 would move it, the agents would follow it apart in height, and p12 would gain a
      // z that reads psi's noise into the height (measured: 0.8 m of height error on noise-0.02).
      x0[j] = x_[j];
      for (int i = 0; i < kModels; ++i) x0[j] += (w[i] / c) * (x_[i] - x_[j]);
      p0[j].setZero();
      for (int i = 0; i < kModels; ++i) {
        const Vec9 d = x_[i] - x0[j];
        p0[j] += (w[i] / c) * (p_[i] + d * d.transpose());
      }
    }
    for (int j = 0; j < kModels; ++j) {
      if (j == kCoordinatedTurn) {
        predict_turn(x0[j], p0[j]);
        continue;
      }
      x_[j] = f_[j] * x0[j];
      predict_covariance(nonzeros_[j], p0[j], q_[j], p_[j]);
    }
  }
  started_ = true;

  std::array<double, kModels> log_likelihood{};
  bool corrected = false;
  if (measured && p12.allFinite() && std::isfinite(psi)) {
    // Correct each model on psi = H x with H = [p12^T, 0, 0] (9), then on `across` where there is one. All or
    // none: a psi that some model cannot take (an overflow, an estimate thrown beyond any workspace) is a step
    // without a measurement for both, so the models never part on garbage.
    // A source that states psi's variance states across's too (both from the images' range model); one that does
    // not gives across the gains' noise, which the suite's rows without cameras were chosen on.
    const bool stated = psi_variance > 0.0;
    const double variance = stated ? kPsiVarianceMargin * psi_variance : estimated_psi_variance(p12, psi, predicted_mu);
    const std::array<CentreProjection, 2> z{
        CentreProjection{p12, psi, variance},
        CentreProjection{across.direction, across.value, (stated ? kPsiVarianceMargin : 1.0) * across.variance}};
    const std::size_t count = across.usable() ? 2 : 1;
    std::array<Vec9, kModels> x = x_;
    std::array<Mat9, kModels> p = p_;
    corrected = true;
    for (int j = 0; j < kModels && corrected; ++j) {
      for (std::size_t i = 0; i < count && corrected; ++i) {
        Vec9 h;
        h << z[i].direction, Vec3::Zero(), Vec3::Zero();
        const Vec9 ph = p[j] * h;
        const double s = h.dot(ph) + z[i].variance;
        const double innovation = z[i].value - h.dot(x[j]);
        // The measurements' noises are independent: the likelihood of both is the product of each one's given
        // the one before.
        log_likelihood[j] += -0.5 * (innovation * innovation / s + std::log(s));
        x[j] += (innovation / s) * ph;
        // The Joseph form (I - k h^T) P (I - k h^T)^T + r k k^T with the optimal k = P h / s is P - P h h^T P / s:
        // the same matrix, as a rank-one update (bound_state keeps it symmetric).
        p[j] -= ph * (ph.transpose() / s);
        corrected = s > 0 && std::isfinite(log_likelihood[j]) && x[j].allFinite() && p[j].allFinite() &&
                    x[j].cwiseAbs().maxCoeff() <= kLargestEstimate;
      }
    }
    if (corrected) {
      x_ = x;
      p_ = p;
      if (!stated) {
        learn_psi_variance();
        lost_corrections_ = beyond_gate_deaf_ ? lost_corrections_ + 1 : 0;
      }
    }
  }
  unmeasured_steps_ = corrected ? 0 : unmeasured_steps_ + 1;
  // Mode probabilities: mu_j proportional to c_j times the likelihood of psi under model j (the largest factored
  // out, so that neither underflows); without a measurement, the transition alone.
  double total = 0.0;
  const double most = *std::max_element(log_likelihood.begin(), log_likelihood.end());
  for (int j = 0; j < kModels; ++j) total += (mu_[j] = predicted_mu[j] * (corrected ? std::exp(log_likelihood[j] - most) : 1.0));
  for (int j = 0; j < kModels; ++j) mu_[j] = std::max(mu_[j] / total, kLeastModeProbability);
  total = 0.0;
  for (double m : mu_) total += m;
  for (double& m : mu_) m /= total;
  for (int j = 0; j < kModels; ++j) bound_state(p_[j], x_[j], g_.covariance_max);
  if (lost_corrections_ >= kLostCorrections) {
    // Lost: psi's learnt variance is at its largest and psi still beyond the gate, correction after correction.
    // The models then follow their own extrapolation, not psi (dead reckoning at a start phase the suite does
    // not use: a biased psi read as acceleration, the displacement turning and growing to 1.7 m a step, the
    // centre 15 m off with a covariance of 1e-3 m^2). Starting again from the prior about the centre where it
    // is lets psi place it, as at the start (docs/decisions.md, "A filter that knows it is lost").
    start_from(combined_state().head<3>(), Vec3::Zero());
  }

  // The combined estimate and its covariance (the spread of the models' estimates included).
  const Vec9 x = combined_state();
  Mat3 p = Mat3::Zero();  // of C alone: what the loop reads
  for (int j = 0; j < kModels; ++j) {
    const Vec3 d = x_[j].head<3>() - x.head<3>();
    p += mu_[j] * (p_[j].topLeftCorner<3, 3>() + d * d.transpose());
  }
  // Each model's covariance is bounded, but the spread of their estimates is not: three models thrown apart by
  // garbage (the fuzzer's) added more than covariance_max, which the loop takes as the bound of what it reads.
  Vec3 center = x.head<3>();
  bound_state(p, center, g_.covariance_max);
  EstimatorStep out;
  out.center = center;
  // h_hat(k), the predicted C(k+1) - C(k) the controller feeds forward: the displacement plus half the change of
  // it under the acceleration model, as its transition moves C (the turn moves C by h itself).
  out.displacement = x.segment<3>(3) + 0.5 * Vec3(x(6), x(7), 0.0);
  out.covariance = p;
  out.trained = measured;
  return out;
}

ImmEstimator::Vec9 ImmEstimator::combined_state() const {
  Vec9 x = x_[kConstantVelocity];  // and the same care as in the mixing
  for (int j = 1; j < kModels; ++j) x += mu_[j] * (x_[j] - x_[kConstantVelocity]);
  return x;
}

double ImmEstimator::estimated_psi_variance(const Vec3& p12, double psi, const std::array<double, kModels>& mu) {
  const double given = psi_variance_or_gains(g_, 0.0);
  // The mixture's prediction of psi and its variance without psi's noise: sum mu_j (h^T P_j h + (h^T x_j - psi_hat)^2).
  Vec9 h;
  h << p12, Vec3::Zero(), Vec3::Zero();
  double predicted = 0.0, spread = 0.0;
  for (int j = 0; j < kModels; ++j) predicted += mu[j] * h.dot(x_[j]);
  for (int j = 0; j < kModels; ++j) {
    const double d = h.dot(x_[j]) - predicted;
    spread += mu[j] * (h.dot(p_[j] * h) + d * d);
  }
  const double learnt = psi_noise_.samples >= kPsiNoiseWarmUp ? psi_noise_.variance : given;
  const double used = std::max(kLeastPsiVariance * given, kPsiVarianceMargin * learnt);
  // Held until the correction is taken (learn_psi_variance): a psi the models reject teaches nothing. One psi far
  // off counts as a gated one, so that a single outlier cannot make the filter deaf for hundreds of steps.
  const double innovation = psi - predicted, gate = kPsiNoiseGate * (spread + used);
  beyond_gate_deaf_ = psi_noise_.samples > kPsiNoiseWarmUp &&
                      psi_noise_.variance >= kLargestPsiVariance * given &&
                      !(innovation * innovation <= gate);
  psi_noise_.pending = std::isfinite(innovation) && std::isfinite(spread)
                           ? std::max(0.0, std::min(innovation * innovation, gate) - spread)
                           : -1.0;
  return used;
}

void ImmEstimator::learn_psi_variance() {
  if (!(psi_noise_.pending >= 0.0)) return;
  if (psi_noise_.samples == 0) psi_noise_.variance = psi_variance_or_gains(g_, 0.0);
  psi_noise_.samples = std::min(psi_noise_.samples + 1, kPsiNoiseWarmUp + 1);  // counts the warm-up, no further
  // The start transient's innovations are the prior's error, not psi's noise.
  if (psi_noise_.samples > kPsiNoiseWarmUp)
    psi_noise_.variance = std::min(psi_noise_.variance + kPsiNoiseRate * (psi_noise_.pending - psi_noise_.variance),
                                   kLargestPsiVariance * psi_variance_or_gains(g_, 0.0));
}

void ImmEstimator::predict_turn(const Vec9& x0, const Mat9& p0) {
  const double w = x0(kTurnRate), cw = std::cos(w), sw = std::sin(w), hx = x0(3), hy = x0(4);
  Vec9& x = x_[kCoordinatedTurn];
  x.setZero();
  x.head<3>() = x0.head<3>() + x0.segment<3>(3);
  x(3) = cw * hx - sw * hy;
  x(4) = sw * hx + cw * hy;
  x(5) = x0(5);
  x(kTurnRate) = w;
  // The Jacobian of that transition at x0 (an extended Kalman filter's prediction): h_xy's derivative along omega
  // is R'(omega) h_xy.
  const std::array<Entry, 14> f{{{0, 0, 1.0}, {0, 3, 1.0}, {1, 1, 1.0}, {1, 4, 1.0}, {2, 2, 1.0}, {2, 5, 1.0},
                                 {3, 3, cw}, {3, 4, -sw}, {3, kTurnRate, -sw * hx - cw * hy},
                                 {4, 3, sw}, {4, 4, cw}, {4, kTurnRate, cw * hx - sw * hy},
                                 {5, 5, 1.0}, {kTurnRate, kTurnRate, 1.0}}};
  predict_covariance(f, p0, q_[kCoordinatedTurn], p_[kCoordinatedTurn]);
}

}  // namespace encircle
