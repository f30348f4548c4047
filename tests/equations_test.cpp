// Each equation of ALGORITHM.md §2 against an independent formula or numbers worked by hand.
#include "core/center_rls.h"
#include "core/controller.h"
#include "core/displacement_output.h"
#include "core/fwnn.h"
#include "core/radius.h"
#include "test_support.h"

#include <Eigen/Dense>

#include <random>

namespace encircle {
namespace {

std::mt19937_64 rng(12345);
Vec3 random_point(double scale = 10.0) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return Vec3(u(rng), u(rng), u(rng));
}

TEST(PositionOutput, EqualsP12DotTargetForRandomGeometry) {  // (8)
  for (int trial = 0; trial < 1000; ++trial) {
    const Vec3 x1 = random_point(), x2 = random_point(), s = random_point();
    const double psi = target_output(x1, x2, (x1 - s).norm(), (x2 - s).norm());
    EXPECT_NEAR(psi, (x1 - x2).dot(s), 1e-12 * std::max(1.0, std::abs(psi))) << "trial " << trial;
  }
}

TEST(PositionOutput, WeightedSumIsP12DotCenter) {  // (9)
  const Vec3 x1 = random_point(), x2 = random_point();
  const std::vector<Vec3> s = {random_point(), random_point(), random_point(), random_point()};
  const std::vector<double> gamma = {0.1, 0.2, 0.3, 0.4};
  double psi = 0.0;
  Vec3 c = Vec3::Zero();
  for (std::size_t j = 0; j < s.size(); ++j) {
    psi += gamma[j] * target_output(x1, x2, (x1 - s[j]).norm(), (x2 - s[j]).norm());
    c += gamma[j] * s[j];
  }
  EXPECT_NEAR(psi, (x1 - x2).dot(c), 1e-11);
}

TEST(DisplacementOutput, CompensatedRecoversP12DotHWhenPredictionIsExact) {
  // C(k) = C(k-1) + h; with C_pred = C(k) the compensated output is exactly p12(k-1)^T h, the raw one is not.
  const Vec3 c_prev = Vec3(5, -3, 1), h = Vec3(0.02, -0.01, 0.0), c = c_prev + h;
  const Vec3 p12_prev = Vec3(1, 2, 0), p12 = Vec3(0.7, 2.2, 0.1);
  const double psi_prev = p12_prev.dot(c_prev), psi = p12.dot(c);
  EXPECT_NEAR(displacement_output_compensated(psi, psi_prev, p12, p12_prev, c), p12_prev.dot(h), 1e-13);
  EXPECT_NEAR(displacement_output_raw(psi, psi_prev), p12_prev.dot(h) + (p12 - p12_prev).dot(c), 1e-13);
  EXPECT_GT(std::abs(displacement_output_raw(psi, psi_prev) - p12_prev.dot(h)), 0.5);
}

TEST(Fwnn, PaperCentersWaveletAndBasis) {
  Gains g;
  Fwnn net(g);
  // l = 1: c_i = sigma - varrho i = 9 - 3 i, i = 1..5 -> 6, 3, 0, -3, -6.
  EXPECT_DOUBLE_EQ(net.center(0, 0), 6.0);
  EXPECT_DOUBLE_EQ(net.center(0, 4), -6.0);
  // eta(dpsi) = -(0.001 dpsi - 0.001) exp(-0.5 (0.001 dpsi - 0.001)^2), paper §V.
  for (double d : {-50.0, -1.0, 0.0, 0.5, 3.0, 1000.0}) {
    const double z = 0.001 * d - 0.001;
    EXPECT_DOUBLE_EQ(net.wavelet(d), -z * std::exp(-0.5 * z * z));
  }
  std::vector<double> basis;
  net.basis(2.5, basis);
  ASSERT_EQ(basis.size(), 1u);
  EXPECT_DOUBLE_EQ(basis[0], 1.0);
}

TEST(Fwnn, BasisOfManyRulesSumsToOneEvenFarFromEveryCenter) {
  Gains g;
  g.rules = 4;
  g.sets = 3;
  g.spread = 0.5;
  Fwnn net(g);
  for (double d : {-1e6, -3.0, 0.0, 1.7, 1e6}) {
    std::vector<double> basis;
    net.basis(d, basis);
    double sum = 0.0;
    for (double v : basis) {
      EXPECT_TRUE(std::isfinite(v));
      sum += v;
    }
    EXPECT_NEAR(sum, 1.0, 1e-12) << "dpsi = " << d;
  }
}

TEST(Fwnn, UpdateIsMinusAlphaTimesFiniteDifferenceGradientOfJ) {  // (10), (12)
  Gains g;
  g.rules = 3;
  g.sets = 2;
  g.spread = 4.0;
  g.wavelet_scale = 0.3;
  g.alpha = 0.05;
  Fwnn net(g);
  for (auto& w : net.weights()) w = random_point(1.0);
  const double dpsi_in = 1.3, dpsi_observed = 0.4;
  const Vec3 p12 = Vec3(2.0, -1.0, 0.5);
  auto J = [&](Fwnn& n) {
    const Vec3 h = n.predict(dpsi_in);
    const double r = dpsi_observed - p12.dot(h);
    return 0.5 * r * r;
  };
  // Central differences of J in every weight coordinate.
  std::vector<Vec3> grad(g.rules, Vec3::Zero());
  const double eps = 1e-6;
  for (int r = 0; r < g.rules; ++r)
    for (int a = 0; a < 3; ++a) {
      Fwnn plus = net, minus = net;
      plus.weights()[r][a] += eps;
      minus.weights()[r][a] -= eps;
      grad[r][a] = (J(plus) - J(minus)) / (2 * eps);
    }
  const std::vector<Vec3> before = net.weights();
  const Vec3 h = net.predict(dpsi_in);
  net.train(dpsi_observed - p12.dot(h), p12);
  for (int r = 0; r < g.rules; ++r) EXPECT_EIGEN_NEAR(net.weights()[r] - before[r], Vec3(-g.alpha * grad[r]), 1e-9);
}

TEST(CenterRls, MatchesTheInverseFormOf15) {
  Gains g;
  g.covariance_max = 1e12;
  CenterRls rls(g);
  Mat3 info = Mat3::Identity() / g.initial_covariance;  // xi^-1(-1)
  Vec3 c = Vec3(1, 2, 3);
  for (int k = 0; k < 8; ++k) {
    const Vec3 p12 = random_point(3.0);
    const Vec3 pred = c + Vec3(0.01, 0, 0);
    const double psi = p12.dot(Vec3(4, -1, 2));
    // (15-2) directly: xi^-1(k) = th1 xi^-1(k-1) + p12 p12^T / th2; K = xi(k-1) p / (th1 th2 + p^T xi(k-1) p).
    const Mat3 xi_prev = info.inverse();
    const Vec3 gain = xi_prev * p12 / (g.forgetting * g.information + p12.dot(xi_prev * p12));
    info = g.forgetting * info + p12 * p12.transpose() / g.information;
    const Vec3 expected = pred + gain * (psi - p12.dot(pred));
    c = rls.correct(pred, p12, psi);
    EXPECT_EIGEN_NEAR(c, expected, 1e-9 * std::max(1.0, expected.norm()));
    EXPECT_EIGEN_NEAR(rls.covariance(), Mat3(info.inverse()), 1e-8 * info.inverse().norm());
  }
}

TEST(CenterRls, CovarianceStaysBoundedAndSymmetricInAnUnexcitedDirection) {
  Gains g;  // paper th1 = 0.1: an unexcited direction grows 10x per step without the bound
  CenterRls rls(g);
  Vec3 c = Vec3::Zero();
  for (int k = 0; k < 2000; ++k) {
    const double a = 0.13 * k;
    const Vec3 p12 = 3.0 * Vec3(std::cos(a), std::sin(a), 0.0);  // planar: z never visited
    c = rls.correct(c, p12, p12.dot(Vec3(1, 2, 0.5)));
    const Mat3& xi = rls.covariance();
    ASSERT_TRUE(xi.allFinite()) << "step " << k;
    EXPECT_EIGEN_NEAR(xi, Mat3(xi.transpose()), 0.0);
    Eigen::SelfAdjointEigenSolver<Mat3> eig(xi);
    EXPECT_GE(eig.eigenvalues().minCoeff(), g.covariance_min * (1 - 1e-9));
    EXPECT_LE(eig.eigenvalues().maxCoeff(), g.covariance_max * (1 + 1e-9));
  }
  EXPECT_EIGEN_NEAR(Vec3(c.x(), c.y(), 0), Vec3(1, 2, 0), 1e-9);  // the excited plane is still exact
}

TEST(Radius, TargetDistanceEqualsTheGroundPlaneDistanceFromTheEstimate) {  // (19)
  for (int trial = 0; trial < 500; ++trial) {
    Vec3 x1 = random_point(), x2 = random_point(), c = random_point(), s = random_point();
    x1.z() = x2.z() = c.z() = s.z() = 0.5;  // the paper's planar case: the formula is exact
    const double l1 = (x1 - s).norm(), l2 = (x2 - s).norm();
    const double truth = std::hypot(s.x() - c.x(), s.y() - c.y());
    const double mirrored_truth = [&] {  // s reflected across the agents' line
      const Eigen::Vector2d a = x2.head<2>(), d = (x1 - x2).head<2>().normalized(), v = s.head<2>() - a;
      const Eigen::Vector2d r = a + 2 * v.dot(d) * d - v;
      return (r - c.head<2>()).norm();
    }();
    auto side = [&](const Vec3& q) {  // sign of the 2-D cross product: which side of the agents' line
      const Vec3 d = x1 - x2, v = q - x2;
      return d.x() * v.y() - d.y() * v.x();
    };
    const bool same_side = side(s) * side(c) >= 0;
    const double plain = target_distance_from_center(x1, x2, c, l1, l2, false);
    const double conservative = target_distance_from_center(x1, x2, c, l1, l2, true);
    EXPECT_NEAR(plain, same_side ? truth : mirrored_truth, 1e-6) << "trial " << trial;
    EXPECT_NEAR(conservative, std::max(truth, mirrored_truth), 1e-6) << "trial " << trial;
    EXPECT_GE(conservative, truth - 1e-6);  // never under-reports the true distance
  }
}

TEST(Radius, DegenerateGeometryIsFiniteAndConservative) {
  const Vec3 c(0, 0, 0.5), s(1, 0, 0.5);
  const Vec3 x(0, 3, 0.5);
  const double l = (x - s).norm();
  // Both agents at one point: the triangle bound |x - s| + |x - C|.
  EXPECT_NEAR(target_distance_from_center(x, x, c, l, l, true), l + 3.0, 1e-12);
  // Agent 2 at the estimate: d = ltilde_2j exactly.
  EXPECT_NEAR(target_distance_from_center(Vec3(0, 3, 0.5), c, c, l, 1.0, true), 1.0, 1e-12);
  // A range shorter than the height difference clamps the projection to 0 instead of NaN.
  EXPECT_TRUE(std::isfinite(target_distance_from_center(Vec3(0, 3, 5), Vec3(0, 6, 5), c, 0.1, 0.1, true)));
}

/// A requirement of `d` for the radius rule: one target at distance d from a still centre.
double feed(RadiusRule& rule, double d) {
  RequirementSample sample;
  sample.located = {Vec3(d, 0, 0)};
  sample.located_margin = {0.0};
  return rule.update(sample, Vec3::Zero(), Vec3::Zero());
}

TEST(RadiusRule, QuantisedCeilingRisesAtOnceAndFallsAfterHold) {
  Gains g;  // q = 0.1, b = 0.8, margin 0.05, hold 20
  g.radius_lead = 0.0;  // the ceiling alone; the lead has its own test
  RadiusRule rule(g);
  EXPECT_NEAR(feed(rule, 1.0), 1.8, 1e-12);           // exact multiple: no jump on rounding error
  EXPECT_NEAR(feed(rule, 1.0 + 1e-12), 1.8, 1e-12);   // within the 1e-9 tolerance
  EXPECT_NEAR(feed(rule, 1.01), 1.9, 1e-12);          // ceiling, not nearest: 1.01 -> 1.1
  EXPECT_NEAR(feed(rule, 1.04), 1.9, 1e-12);
  // 0.96 is not a margin below the lower level 1.0: no fall however long it lasts.
  for (int i = 0; i < 100; ++i) EXPECT_NEAR(feed(rule, 0.96), 1.9, 1e-12);
  // 0.9 is: falls after 20 steps, to the lowest level that kept the margin (ceil(0.9 + 0.05) = 1.0).
  for (int i = 0; i < 19; ++i) EXPECT_NEAR(feed(rule, 0.9), 1.9, 1e-12) << i;
  EXPECT_NEAR(feed(rule, 0.9), 1.8, 1e-12);
  // A single step above the level interrupts the count and raises r at once.
  for (int i = 0; i < 10; ++i) feed(rule, 0.5);
  EXPECT_NEAR(feed(rule, 1.25), 2.1, 1e-12);
  EXPECT_EQ(rule.changes(), 3);
}

TEST(RadiusRule, LeadRisesEarlyByTheRecentGrowthOfTheRequirement) {
  Gains g;  // q = 0.1, b = 0.8, lead 2 steps
  RadiusRule rule(g);
  EXPECT_NEAR(feed(rule, 1.0), 1.8, 1e-12);
  // Growing 0.02 per step: at 1.02 the target will be at 1.06 in two steps -> level 1.1 now, not one step late.
  EXPECT_NEAR(feed(rule, 1.02), 1.9, 1e-12);
  // Without the lead the same input waits until the requirement itself crosses 1.1.
  Gains no_lead = g;
  no_lead.radius_lead = 0.0;
  RadiusRule late(no_lead);
  feed(late, 1.0);
  EXPECT_NEAR(feed(late, 1.02), 1.9, 1e-12);  // ceiling of 1.02 is 1.1 as well
  RadiusRule a(g), b(no_lead);
  for (int i = 0; i < 25; ++i) feed(a, 1.0), feed(b, 1.0);  // past the start's 20 steps, whose falls are free
  EXPECT_NEAR(feed(a, 1.09), 2.1, 1e-12);  // 1.09 + 2 * 0.09 = 1.27 -> 1.3
  EXPECT_NEAR(feed(b, 1.09), 1.9, 1e-12);
  // The lead only raises; the fall is the hysteresis rule's: 20 steps a margin below the next lower level, then
  // to the lowest level that kept the margin (ceil(1.09 + 0.05) = 1.2).
  for (int i = 0; i < 19; ++i) EXPECT_NEAR(feed(a, 1.09), 2.1, 1e-12) << i;
  EXPECT_NEAR(feed(a, 1.09), 2.0, 1e-12);
  // After the start's 20 steps, a rise is held 20 steps as well.
  RadiusRule held(no_lead);
  for (int i = 0; i < 25; ++i) feed(held, 1.0);
  EXPECT_NEAR(feed(held, 1.25), 2.1, 1e-12);
  for (int i = 0; i < 19; ++i) EXPECT_NEAR(feed(held, 1.0), 2.1, 1e-12) << i;
  EXPECT_NEAR(feed(held, 1.0), 1.9, 1e-12);
}

TEST(RadiusRule, ACorrectionOfTheEstimateIsNeitherGrowthNorHeld) {
  Gains g;  // q = 0.1, b = 0.8, lead 2 steps, hold 20
  RadiusRule rule(g);
  RequirementSample sample;
  sample.located = {Vec3(0.5, 0, 0), Vec3(-0.5, 0, 0)};
  sample.located_margin = {0.0, 0.0};
  // A first guess 3 m off: the targets are 3.5 m from it.
  EXPECT_NEAR(rule.update(sample, Vec3(3, 0, 0), Vec3::Zero()), 3.5 + 0.8, 1e-12);
  // The estimate corrects itself onto the group. Read at their own estimates the requirements would have shrunk
  // from 3.5 to 0.5 m and the hold kept 4.3 m for 20 steps; read at the present estimate both are 0.5 m.
  EXPECT_NEAR(rule.update(sample, Vec3::Zero(), Vec3::Zero()), 0.6 + 0.8, 1e-12);
  EXPECT_NEAR(rule.requirement(), 0.5, 1e-12);
  // The other way, a correction away from the group is not growth: no lead.
  RadiusRule away(g);
  away.update(sample, Vec3::Zero(), Vec3::Zero());
  EXPECT_NEAR(away.update(sample, Vec3(1, 0, 0), Vec3::Zero()), 1.5 + 0.8, 1e-12);
  // A group moving with the estimate's own prediction reads the same as a still one.
  RadiusRule moving(g);
  RequirementSample then = sample;
  for (int k = 0; k < 30; ++k) {
    for (std::size_t j = 0; j < 2; ++j) then.located[j] = sample.located[j] + Vec3(0.05 * k, 0, 0);
    EXPECT_NEAR(moving.update(then, Vec3(0.05 * k, 0, 0), Vec3(0.05, 0, 0)), 0.5 + 0.8, 1e-12) << k;
  }
}

TEST(RadiusRule, ATargetRangedAgainAfterAGapIsNotGrowth) {
  // The agents either side of a still group on the x axis; the middle target is 0.5 m from C, the outer ones 1.5 m.
  Gains g;  // q = 0.1, b = 0.8, lead 2 steps
  const std::array<Vec3, 2> agents{Vec3(0, 3, 0), Vec3(0, -3, 0)};
  const std::array<Vec3, 3> targets{Vec3(-1.5, 0, 0), Vec3(0.5, 0, 0), Vec3(1.5, 0, 0)};
  const auto ranged = [&](std::vector<std::uint32_t> which) {
    RequirementSample s;
    s.agents = agents;
    for (const std::uint32_t j : which) {
      s.target.push_back(j);
      s.ranges.push_back({(agents[0] - targets[j]).norm(), (agents[1] - targets[j]).norm()});
    }
    return s;
  };
  // A step on which the camera saw the middle target alone, then one on which it saw all three: nothing moved,
  // and the outer targets' 1.5 m is the requirement, not a growth of 1 m in a step (which the lead doubled: 4.3 m).
  RadiusRule rule(g);
  EXPECT_NEAR(rule.update(ranged({1}), Vec3::Zero(), Vec3::Zero()), 0.5 + 0.8, 1e-9);
  EXPECT_NEAR(rule.update(ranged({0, 1, 2}), Vec3::Zero(), Vec3::Zero()), 1.5 + 0.8, 1e-9);
  // A target that moves out between two steps that ranged it is growth, whatever else was seen.
  RadiusRule moving(g);
  moving.update(ranged({1}), Vec3::Zero(), Vec3::Zero());
  RequirementSample out = ranged({1});
  const Vec3 moved(0.8, 0, 0);  // 0.3 m out in a step
  out.ranges[0] = {(agents[0] - moved).norm(), (agents[1] - moved).norm()};
  EXPECT_NEAR(moving.update(out, Vec3::Zero(), Vec3::Zero()), 1.4 + 0.8, 1e-9);  // 0.8 + 2 x 0.3
}

TEST(RadiusRule, AShorterOrLongerHoldSetLiveKeepsTheNewestSamples) {
  Gains g;
  g.radius_lead = 0.0;
  RadiusRule rule(g);
  for (int i = 0; i < 30; ++i) feed(rule, 1.0);
  EXPECT_NEAR(feed(rule, 1.5), 2.3, 1e-12);
  g.radius_hold_steps = 5;
  rule.set_gains(g);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(feed(rule, 1.0), 2.3, 1e-12) << i;
  EXPECT_NEAR(feed(rule, 1.0), 1.9, 1e-12);  // 5 steps below since the rise: falls to ceil(1.0 + 0.05)
  g.radius_hold_steps = kMaxRadiusHoldSteps;
  rule.set_gains(g);
  EXPECT_NEAR(feed(rule, 1.5), 2.3, 1e-12);
  for (int i = 0; i < kMaxRadiusHoldSteps - 1; ++i) ASSERT_NEAR(feed(rule, 1.0), 2.3, 1e-12) << i;
  EXPECT_NEAR(feed(rule, 1.0), 1.9, 1e-12);
  g.radius_hold_steps = 0;  // no hold: a fall as soon as the requirement is a margin below
  rule.set_gains(g);
  EXPECT_NEAR(feed(rule, 1.5), 2.3, 1e-12);
  EXPECT_NEAR(feed(rule, 1.0), 1.9, 1e-12);
}

/// The sample of step k with one target at `s`, ranged exactly by agents on a line 3 m from it (its mirror image
/// across their line is 6 m away, so the nearest pair of images is the target's own).
RequirementSample ranged_at(std::int64_t k, const Vec3& s) {
  RequirementSample sample;
  sample.step = k;
  sample.agents = {Vec3(-3, 3, 0.5), Vec3(3, 3, 0.5)};
  sample.target = {0};
  sample.ranges = {{(sample.agents[0] - s).norm(), (sample.agents[1] - s).norm()}};
  return sample;
}

TEST(RadiusRule, OldRangesBoundATargetByItsDisplacementOverTheirAgeNotByAgeTimesOneFixsError) {
  Gains g;
  // A still target whose fix wanders 0.2 m from it (a camera's range error): fix to fix it seems to step 0.37 m,
  // and four steps of that would be 1.5 m.
  RadiusRule still(g);
  for (std::int64_t k = 0; k < 40; ++k) {
    const double angle = 2.4 * static_cast<double>(k);
    still.update(ranged_at(k, Vec3(0.2 * std::cos(angle), 0.2 * std::sin(angle), 0.5)), Vec3(0, 0, 0.5),
                 Vec3::Zero(), 4);
  }
  EXPECT_NEAR(still.recent_target_step(), 0.4 * std::sin(1.2), 1e-6);
  EXPECT_LE(still.lookahead_target_step(4), 0.4 + 1e-9);
  // A target walking 0.1 m a step with exact fixes: four steps are 0.4 m, seen as such.
  RadiusRule walking(g);
  for (std::int64_t k = 0; k < 40; ++k)
    walking.update(ranged_at(k, Vec3(0.1 * static_cast<double>(k), 0, 0.5)), Vec3(0, 0, 0.5), Vec3::Zero(), 4);
  EXPECT_NEAR(walking.recent_target_step(), 0.1, 1e-6);
  EXPECT_NEAR(walking.lookahead_target_step(4), 0.4, 1e-6);
  // A span of four bounds three steps as well, not five.
  EXPECT_NEAR(walking.lookahead_target_step(3), 0.4, 1e-6);
  EXPECT_TRUE(std::isnan(walking.lookahead_target_step(5)));
  // Steps without ranges in between: the span is measured from the newest sample at least four steps older.
  RadiusRule gaps(g);
  for (std::int64_t k : {0, 1, 2, 6, 7})
    gaps.update(ranged_at(k, Vec3(0.1 * static_cast<double>(k), 0, 0.5)), Vec3(0, 0, 0.5), Vec3::Zero(), 4);
  EXPECT_NEAR(gaps.lookahead_target_step(4), 0.5, 1e-6);  // from step 2 to step 7
}

TEST(RadiusRule, ClearanceNeverBelowBForTheFarthestTarget) {
  Gains g;
  RadiusRule rule(g);
  std::uniform_real_distribution<double> u(0.0, 5.0);
  for (int i = 0; i < 5000; ++i) {
    const double d = u(rng);
    EXPECT_GE(feed(rule, d) - d, g.b - 1e-9);  // the circle passes at least b beyond the farthest target
  }
}

TEST(Trajectory, UpsilonAsWrittenInThePaper) {
  const Vec3 c(1, 1, 0.5);
  const double rho = 1.0 / 24, r = 2.0;
  const Vec3 planar = preset_trajectory(r, rho, 6, Vec3(4, 1, 0.5), c);  // rho k pi = pi/4, el = 0
  EXPECT_EIGEN_NEAR(planar, Vec3(r * std::sqrt(0.5), r * std::sqrt(0.5), 0.0), 1e-12);
  EXPECT_NEAR(planar.norm(), r, 1e-12);
  const Vec3 x1(1 + 3, 1, 0.5 + 3);  // el = atan2(3, 3) = pi/4
  const Vec3 u = preset_trajectory(r, rho, 0, x1, c);
  EXPECT_EIGEN_NEAR(u, Vec3(0.0, r, r * std::sqrt(0.5)), 1e-12);
}

TEST(Dasc, ControlLawAndSaturation) {  // (18)
  const std::array<Vec3, 2> x = {Vec3(0, 3, 0.5), Vec3(0, 6, 0.5)};
  const Vec3 c(0, 0, 0.5), ups(0, 1, 0), h(0.01, 0, 0);
  const Commands free = dasc(x, c, ups, Vec3::Zero(), h, -0.85, 100.0);
  EXPECT_EIGEN_NEAR(free.u[0], Vec3(-0.85 * (x[0] - c + ups) + h), 1e-15);
  EXPECT_EIGEN_NEAR(free.u[1], Vec3(-0.85 * (x[1] - c - ups) + h), 1e-15);
  EXPECT_FALSE(free.saturated[0] || free.saturated[1]);
  const Commands clipped = dasc(x, c, ups, Vec3::Zero(), h, -0.85, 1.0);
  EXPECT_NEAR(clipped.u[0].norm(), 1.0, 1e-12);
  EXPECT_EIGEN_NEAR(clipped.u[0].normalized(), free.u[0].normalized(), 1e-12);  // direction kept
  EXPECT_TRUE(clipped.saturated[0] && clipped.saturated[1]);
}

// The error recursion that (18) implies, e_i(k+1) = (1 + beta) e_i(k) + dUpsilon (+ h - h_hat): with the advance of
// Upsilon fed forward, an agent on its point stays on it as Upsilon turns; without, it trails by |dUpsilon| / |beta|.
TEST(Dasc, FeedingUpsilonsAdvanceForwardKeepsTheAgentsOnTheirPoints) {
  const Vec3 c(1, 2, 0.5), h = Vec3::Zero();
  const double r = 2.0, rho = 1.0 / 24.0, beta = -0.85;
  for (bool feedforward : {false, true}) {
    std::array<Vec3, 2> x = {c - preset_trajectory(r, rho, 0, Vec3(1, 5, 0.5), c), Vec3::Zero()};
    x[1] = c + preset_trajectory(r, rho, 0, x[0], c);
    double worst = 0.0;
    for (std::int64_t k = 0; k < 200; ++k) {
      const Vec3 ups = preset_trajectory(r, rho, k, x[0], c);
      worst = std::max({worst, (x[0] - c + ups).norm(), (x[1] - c - ups).norm()});
      const Vec3 advance = feedforward ? Vec3(preset_trajectory(r, rho, k + 1, x[0], c) - ups) : Vec3::Zero();
      const Commands u = dasc(x, c, ups, advance, h, beta, 100.0);
      x[0] += u.u[0];
      x[1] += u.u[1];
      EXPECT_NEAR((x[0] + x[1] - 2.0 * c).norm(), 0.0, 1e-12) << "the AS error does not see the advance, k " << k;
    }
    if (feedforward) EXPECT_LT(worst, 1e-12);
    // |dUpsilon| = 2 r sin(rho pi / 2) = 0.2616 m; the trailing error settles at that over |beta|.
    else EXPECT_NEAR(worst, 2.0 * r * std::sin(rho * M_PI / 2.0) / 0.85, 0.01);
  }
}

}  // namespace
}  // namespace encircle
