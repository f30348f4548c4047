// Beyond the paper: the Kalman and IMM estimators against the paper's, and switching between them mid-run.
#include "core/imm_estimator.h"
#include "core/kalman_estimator.h"
#include "core/target_images.h"
#include "simulation_support.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <memory>
#include <random>

namespace encircle {
namespace {

double mean_as_error(Scenario s, EstimatorKind kind) {
  s.gains.estimator = kind;
  return test::run_closed_loop(s, s.steps).as_error_mean();
}

TEST(KalmanEstimator, BeatsThePapersOnDriftingAndOnRealPedestrians) {
  // Issue 5's goal: at most a third of the paper's mean AS error on moving targets. Measured (docs/decisions.md):
  // drift 0.082 -> 0.000 m, pedestrians 0.477 -> 0.142 m. Asserted with a margin.
  for (const char* name : {"paper-drift", "pedestrians-univ", "paper"}) {
    const Scenario s = load_scenario(test::source_dir() + "/scenarios/" + name + ".json");
    const double paper = mean_as_error(s, EstimatorKind::paper), kalman = mean_as_error(s, EstimatorKind::kalman);
    std::printf("%-18s mean |e| after step 50: paper %.3f m, kalman %.3f m (%.1fx)\n", name, paper, kalman, paper / kalman);
    EXPECT_LT(kalman, paper / 2.5) << name;
  }
}

TEST(KalmanEstimator, StaticTargetsConvergeAndTheCovarianceStaysBounded) {
  Scenario s = test::paper_scenario_with(R"([{"start": [1, 0, 0.5]}, {"start": [2, 0, 0.5]}, {"start": [3, 0, 0.5]}])",
                                         R"({"estimator": "kalman"})");
  Simulator sim(s);
  ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
  for (int k = 0; k < 100000; ++k) {
    const StepResult& r = closed.step(sim);
    ASSERT_TRUE(r.center_estimate.allFinite() && r.covariance.allFinite()) << "k = " << k;
    if (k > 200) {
      ASSERT_LT(r.center_error.norm(), 1e-3) << "k = " << k;
    }
  }
  Eigen::SelfAdjointEigenSolver<Mat3> eig(closed.loop().covariance());
  EXPECT_GE(eig.eigenvalues().minCoeff(), -1e-12);
  EXPECT_LE(eig.eigenvalues().maxCoeff(), s.gains.covariance_max * (1 + 1e-9));
}

TEST(KalmanEstimator, SwitchingEstimatorsMidRunDoesNotJump) {
  for (EstimatorKind to : {EstimatorKind::kalman, EstimatorKind::imm}) {
  SCOPED_TRACE(choice_name(to));
  Scenario s = load_scenario(test::source_dir() + "/scenarios/paper-drift.json");
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  StepResult before;
  for (int k = 0; k < 150; ++k) sim.apply((before = loop.step(sim.frame())).commands);
  Gains g = s.gains;
  g.estimator = to;
  loop.set_gains(g);
  const StepResult after = loop.step(sim.frame());
  // The new estimator starts from the old estimate: one step of motion apart, not a restart from C_hat(0).
  EXPECT_LT((after.center_estimate - before.center_estimate).norm(), 0.05);
  EXPECT_LT((after.commands[0] - before.commands[0]).norm(), 0.5);
  double worst = 0.0;
  for (int k = 0; k < 300; ++k) {
    const StepResult r = loop.step(sim.frame());
    if (k > 50) worst = std::max(worst, r.as_error.norm());
    sim.apply(r.commands);
  }
  EXPECT_LT(worst, 0.05);
  }
}

TEST(KalmanEstimator, AFarCameraRangesErrorAtTheStartIsNotTakenForMotion) {
  // camera-paper seed 10 (docs/sources.md): at step 0 agent 2, 6-7 m from the group, ranged the far target 12 %
  // long; psi was 5 m^2 off against the 0.05 m^2 the filters expect, the next step's swing back was read as a
  // centre velocity of 0.3 m a step, and with the targets then seen by one agent at a time the filters coasted
  // on it out of the group. Ranges from images now weigh psi by the range (their error grows with it).
  for (EstimatorKind kind : {EstimatorKind::kalman, EstimatorKind::imm}) {
    for (bool from_images : {false, true}) {
      Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
      s.gains.estimator = kind;
      Simulator sim(s);
      EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
      double fastest = 0.0;
      for (int k = 0; k < 5; ++k) {
        Frame f = sim.frame();
        const std::size_t m = f.target_count();
        if (k == 0) f.ranges[m + 2] *= 1.12;
        if (from_images) f.detections.assign(2 * m, RangeDetection{1, 1, 0.3f});
        const StepResult r = loop.step(f);
        fastest = std::max(fastest, r.displacement_prediction.norm());
        sim.apply(r.commands);
      }
      std::printf("%-6s %-12s fastest centre velocity in steps 0-4: %.3f m/step\n", std::string(choice_name(kind)).c_str(),
                  from_images ? "from images" : "other", fastest);
      // The targets move at most 0.01 m a step. Measured: 0.27-0.28 m/step with the gains' fixed noise, 0.03 from
      // images.
      if (from_images) EXPECT_LT(fastest, 0.05) << choice_name(kind);
      else EXPECT_GT(fastest, 0.1) << choice_name(kind) << ": the case the test is for no longer arises";
    }
  }
}

TEST(KalmanEstimator, ALongCoastSlowsToRestAndAShortOneKeepsItsVelocity) {
  // A walker at 0.05 m a step, measured for 300 steps, then not measured: for 9 steps (a dropout) and for 60 (a
  // camera that lost every marker at dusk), then measured again.
  Gains g;
  for (EstimatorKind kind : {EstimatorKind::kalman, EstimatorKind::imm}) {
    g.estimator = kind;
    for (int gap : {9, 60}) {
      const std::unique_ptr<CenterEstimator> e = make_estimator(g, Vec3(0, 0, 0.5), Vec3::Zero());
      const Vec3 v(0.05, 0, 0);
      Vec3 c(0, 0, 0.5);
      EstimatorStep r;
      int k = 0;
      const auto measure = [&](bool measured) {
        c += v;
        const double th = 0.13 * k++;
        const Vec3 p12(4 * std::cos(th), 4 * std::sin(th), 0);
        r = e->step(p12, p12.dot(c), measured);
      };
      for (int i = 0; i < 300; ++i) measure(true);
      const Vec3 seen_last = r.center;
      // In the ground plane: z, which the agents at one height never measure, sits at covariance_max.
      const auto planar = [&] { return r.covariance.topLeftCorner<2, 2>().trace(); };
      const double variance_then = planar();
      for (int i = 0; i < gap; ++i) measure(false);
      const double walked = (r.center - seen_last).norm();
      std::printf("%-6s gap %2d: walked %.3f m unseen, displacement at its end %.4f m/step, planar C variance %.2e -> %.2e m^2\n",
                  std::string(choice_name(kind)).c_str(), gap, walked, r.displacement.norm(), variance_then,
                  planar());
      if (gap < kCoastSteps) {
        // A dropout is predicted at the velocity estimated: as before the coast existed.
        EXPECT_NEAR(r.displacement.norm(), 0.05, 0.002) << choice_name(kind);
        EXPECT_NEAR(walked, 0.05 * gap, 0.02) << choice_name(kind);
      } else {
        // Constant velocity would walk 3 m; the coast stops within 10 + 9 steps' worth (0.95 m).
        EXPECT_LT(walked, 0.96) << choice_name(kind);
        EXPECT_GT(walked, 0.5) << choice_name(kind);
        EXPECT_LT(r.displacement.norm(), 0.005) << choice_name(kind);
      }
      // What is not known is not forgotten: the centre's variance grows through the gap.
      EXPECT_GT(planar(), variance_then) << choice_name(kind);
      // Measured again, the velocity is learnt again and the estimate comes back to the walker.
      for (int i = 0; i < 200; ++i) measure(true);
      EXPECT_LT((r.center - c).norm(), 0.05) << choice_name(kind) << " gap " << gap;
      EXPECT_NEAR(r.displacement.x(), 0.05, 0.005) << choice_name(kind) << " gap " << gap;
    }
  }
}

TEST(ImmEstimator, FollowsManoeuvringGroupsCloserThanTheKalmanFilter) {
  // Issue 17: a swaying group, a real pedestrian group and a drone's flight, where a filter on psi alone lags each
  // turn. Its target: the IMM at most a third of the paper's mean AS error. Measured with its three models and psi's
  // noise learnt (docs/decisions.md, paper controller): sinusoid 0.028 m (paper 0.116), students003 0.155 m (0.479),
  // drone-v102 0.065 m (0.312); the Kalman filter 0.037, 0.188 and 0.083 m.
  for (const char* name : {"sinusoid", "pedestrians-students003", "drone-v102"}) {
    const Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/" + name + ".json");
    const double kalman = mean_as_error(s, EstimatorKind::kalman), imm = mean_as_error(s, EstimatorKind::imm);
    const double paper = mean_as_error(s, EstimatorKind::paper);
    std::printf("%-24s mean AS after step 50: paper %.4f m, kalman %.4f m, imm %.4f m\n", name, paper, kalman, imm);
    EXPECT_LT(imm, 0.9 * kalman) << name;
    EXPECT_LT(imm, paper / 3.0) << name;
  }
}

TEST(ImmEstimator, WithNoisyRangesStaysWithinATenthOfTheKalmanFilter) {
  // Issue 17's other half: no worse than the Kalman filter by more than 10 % anywhere. The rows where the IMM came
  // closest to it, over the suite's 20 seeds (docs/decisions.md, "psi's noise learnt"): noise-0.02 1.053, the
  // random walk 1.007; before psi's noise was learnt 1.32 and 1.09. A difference under 1 mm is a tie.
  for (const char* name : {"noise-0.02", "noise-0.05", "random-walk", "3d-excited"}) {
    Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/" + name + ".json");
    const std::uint64_t first_seed = s.noise.seed;
    double kalman = 0.0, imm = 0.0;
    for (int i = 0; i < 20; ++i) {
      s.noise.seed = first_seed + static_cast<std::uint64_t>(i);
      kalman += mean_as_error(s, EstimatorKind::kalman) / 20;
      imm += mean_as_error(s, EstimatorKind::imm) / 20;
    }
    std::printf("%-12s mean AS after step 50 over 20 seeds: kalman %.4f m, imm %.4f m (%.3f)\n", name, kalman, imm,
                imm / kalman);
    EXPECT_LT(imm, std::max(1.1 * kalman, kalman + 1e-3)) << name;
  }
}

TEST(ImmEstimator, LearnsPsisNoiseAndOneWildPsiCannotDeafenIt) {
  // A group walking straight, psi with a noise 4 x the gains' (std 0.2 m^2 against kalman_measurement_noise 0.05):
  // the filter learns its variance from the innovations. One psi 10^4 m^2 off (a range from another room; it
  // throws either filter 600-3000 m off, as no filter here rejects a psi) multiplies that estimate by at most 2.5,
  // and it is back near the truth 300 steps later; the centre is back within 0.1 m from 100 steps after.
  Gains g;
  g.estimator = EstimatorKind::imm;
  ImmEstimator imm(g, Vec3(0, 0, 0.5), Vec3::Zero());
  std::mt19937_64 random(7);
  std::normal_distribution<double> noise(0.0, 0.2);
  Vec3 c(0, 0, 0.5);
  const Vec3 v(0.01, 0.005, 0.0);
  double before = 0.0, error_after = 0.0;
  for (int k = 0; k < 900; ++k) {
    c += v;
    const double th = 0.13 * k;
    const Vec3 p12(4 * std::cos(th), 4 * std::sin(th), 0);
    const double psi = p12.dot(c) + noise(random) + (k == 600 ? 1e4 : 0.0);
    // The centre across the agents' line, from the targets' images, as the loop gives it (0.05 m of noise).
    const Vec3 n = Vec3(-p12.y(), p12.x(), 0).normalized();
    const CentreProjection across{n, n.dot(c) + 0.05 * noise(random) / 0.2, 0.05 * 0.05};
    const Vec3 estimate = imm.step(p12, psi, true, CenterEstimator::kGainsPsiVariance, across).center;
    if (k == 599) before = imm.learnt_psi_variance();
    if (k == 600) {
      EXPECT_LT(imm.learnt_psi_variance(), 2.5 * before);
    }
    EXPECT_LE(imm.learnt_psi_variance(), 100 * 0.05 * 0.05 * (1 + 1e-12));
    if (k >= 700) error_after += (estimate - c).norm() / 200;
  }
  // Measured: 0.050 m^4 at k = 599, 0.046 at the end; centre error from k = 700 on 0.026 m.
  std::printf("learnt psi variance %.4f m^4 (true 0.04) at k = 599, %.4f at the end; centre error after the wild psi "
              "%.4f m\n", before, imm.learnt_psi_variance(), error_after);
  EXPECT_NEAR(before, 0.04, 0.015);
  EXPECT_NEAR(imm.learnt_psi_variance(), 0.04, 0.015);
  EXPECT_LT(error_after, 0.1);
  // A source that states psi's variance is corrected with (the margin times) that; the learnt one is left as it was.
  const double learnt = imm.learnt_psi_variance();
  imm.step(Vec3(4, 0, 0), 4 * c.x() + 30.0, true, 0.01);
  EXPECT_EQ(imm.learnt_psi_variance(), learnt);
}

TEST(ImmEstimator, AFilterThatIsLostStartsAgainRatherThanFollowItsOwnExtrapolation) {
  // Dead reckoning (the agents' odometry biased 2 mm a step) at a start phase of Upsilon the suite does not use,
  // 3.289 rad, seed 68, with (18): psi's bias grew with the drift from step 7 and the IMM read it as acceleration;
  // by step 24 psi's learnt variance was at its largest and the innovations 40 of its standard deviations, the
  // displacement estimate turned and grew to 1.7 m a step, and the centre went 15 m off with a covariance of
  // 1e-3 m^2. Mean AS error 11.8 m without the restart; 0.70 m with it (measured).
  Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/dead-reckoning.json");
  s.gains.estimator = EstimatorKind::imm;
  s.noise.seed = 68;
  const double as = test::run_closed_loop(s, s.steps, {}, 50, 3.28864).as_error_mean();
  std::printf("dead reckoning, seed 68, start phase 3.289 rad: mean AS %.3f m\n", as);
  EXPECT_LT(as, 1.5);
}

TEST(ImmEstimator, ASourceThatUnderstatesItsErrorIsNotFollowedAsManoeuvre) {
  // A camera's psi comes with its variance, and its errors are heavier than stated: at dusk and on small markers, on
  // steps with every range, 1 % of psi's errors were beyond 2.9-4.3 stated stds (2.6 for a normal error), and the
  // tracks standing in for targets not seen carry their error on from step to step (docs/decisions.md, "A stated
  // variance takes the margin too"). Here a group sways (the suite's sinusoid) and drifts; psi's error has twice the
  // std the source states (0.2 against 0.1 m^2) and keeps half of itself a step, and 40 % of steps measure nothing,
  // as at dusk. Taken at its word, the IMM followed the errors as manoeuvre: 1.17 of the Kalman filter's centre error
  // on these draws (at dusk on the suite, 1.15-1.21 of its AS error). With the margin it also takes on a variance it
  // learns: 0.95.
  double error[2] = {0.0, 0.0};
  for (int draw = 0; draw < 10; ++draw) {
    for (EstimatorKind kind : {EstimatorKind::kalman, EstimatorKind::imm}) {
      Gains g;
      g.estimator = kind;
      const std::unique_ptr<CenterEstimator> e = make_estimator(g, Vec3(0, 0, 0.5), Vec3::Zero());
      std::mt19937_64 random(100 + draw);
      std::normal_distribution<double> unit(0.0, 1.0);
      std::uniform_real_distribution<double> uniform(0.0, 1.0);
      const double keep = 0.5, stated_std = 0.1, error_std = 0.2;
      double psi_error = 0.0;
      for (int k = 0; k < 600; ++k) {
        const double sway = std::sin(2 * M_PI * 0.1 * k / 25.0);
        const Vec3 c(0.3 * sway + 0.005 * k, 0.2 * sway, 0.5);
        const double th = 0.13 * k;
        const Vec3 p12(4 * std::cos(th), 4 * std::sin(th), 0);
        psi_error = keep * psi_error + std::sqrt(1.0 - keep * keep) * error_std * unit(random);
        const bool measured = uniform(random) >= 0.4;
        const EstimatorStep r = e->step(p12, p12.dot(c) + psi_error, measured, stated_std * stated_std);
        if (k >= 100) error[kind == EstimatorKind::imm] += (r.center - c).head<2>().norm() / 5000;
      }
    }
  }
  std::printf("mean centre error, 10 draws: kalman %.4f m, imm %.4f m (%.3f)\n", error[0], error[1],
              error[1] / error[0]);
  EXPECT_LT(error[1], error[0]);
}

// Agents opposite each other about `c`, 2 m out, their line turned by the paper's rho pi a step (0.13 rad).
std::array<Vec3, 2> agents_about(const Vec3& c, int k) {
  const double th = 0.13 * k;
  const Vec3 u(2.0 * std::cos(th), 2.0 * std::sin(th), 0.0);
  return {c - u, c + u};
}

TEST(TargetImages, ExactRangesPutEachTargetAtItsOwnImage) {
  // Three targets walking (one straight across the agents' line, one turning, one still) and exact ranges: a
  // value given for a target is its own n^T s_j, to rounding, when its image is resolved, and within the interval
  // it claims otherwise; and most steps resolve every target.
  TargetImages images(3);
  const Vec3 c(1.0, 2.0, 0.5);
  std::size_t given = 0, exact = 0, steps_all_given = 0;
  for (int k = 0; k < 300; ++k) {
    const double t = 0.02 * k;
    const std::array<Vec3, 3> s{Vec3(c.x() - 1.0 + 0.01 * k, c.y() + 0.3, 0.5),
                                Vec3(c.x() + std::cos(t), c.y() + std::sin(t), 0.5), Vec3(c.x(), c.y() - 0.8, 0.5)};
    const std::array<Vec3, 2> x = agents_about(c, k);
    std::vector<double> l1(3), l2(3), var(3, 1e-4);
    for (std::size_t j = 0; j < 3; ++j) {
      l1[j] = (x[0] - s[j]).norm();
      l2[j] = (x[1] - s[j]).norm();
    }
    const TargetImages::Across& a = images.step(x[0], x[1], 0.5, l1, l2, {1, 1, 1}, var);
    ASSERT_NEAR(a.direction.norm(), 1.0, 1e-12);
    ASSERT_NEAR(a.direction.dot(x[0] - x[1]), 0.0, 1e-9);
    std::size_t this_step = 0;
    for (std::size_t j = 0; j < 3; ++j) {
      if (!a.valid[j]) continue;
      ++given;
      ++this_step;
      const double error = std::abs(a.value[j] - a.direction.dot(s[j]));
      if (error < 1e-9) ++exact;
      else EXPECT_LE(error, std::sqrt(a.variance[j])) << "k = " << k << ", target " << j;
    }
    if (k >= 3 && this_step == 3) ++steps_all_given;
  }
  std::printf("values given %zu, exact %zu; steps with every target %zu of 297\n", given, exact, steps_all_given);
  EXPECT_GT(exact, given * 9 / 10);
  EXPECT_GT(steps_all_given, 297u * 9 / 10);
}

TEST(TargetImages, NoLineOrNoHeightGivesNothingAndForgetsTheImages) {
  TargetImages images(1);
  const std::vector<double> l1{1.0}, l2{1.5}, var{1e-4};
  const TargetImages::Across& a = images.step(Vec3(0, 0, 1), Vec3(0, 0, 0), 0.5, l1, l2, {1}, var);
  EXPECT_EQ(a.direction.norm(), 0.0);
  EXPECT_FALSE(a.valid[0]);
  const TargetImages::Across& b = images.step(Vec3(0, 0, 0.5), Vec3(2, 0, 0.5), std::nan(""), l1, l2, {1}, var);
  EXPECT_FALSE(b.valid[0]);
  // Ranges that no point has (the circles do not meet): the one image on the line, never a NaN.
  const TargetImages::Across& c = images.step(Vec3(0, 0, 0.5), Vec3(2, 0, 0.5), 0.5, {0.1}, {0.1}, {1}, var);
  EXPECT_TRUE(std::isfinite(c.value[0]) && std::isfinite(c.variance[0]));
  EXPECT_FALSE(images.resolved(0));
}

TEST(ImmEstimator, AHeightTheAgentsNeverMeasureStaysBitForBit) {
  // With both agents at one height p12 has no z and psi says nothing of C_z: the estimate's height must stay what
  // it started at, exactly. It did not while the IMM mixed its models as a weighted sum (weights summing to 1 only
  // to rounding): the height moved by 1e-16, the agents followed it apart, p12 gained a z, and psi's noise walked
  // C_hat 0.8 m out of the plane on this scenario.
  Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/noise-0.02.json");
  s.gains.estimator = EstimatorKind::imm;
  const double start_z = s.center_estimate.z();
  double worst = 0.0;
  test::run_closed_loop(s, s.steps, [&](const Frame&, const StepResult& r) {
    worst = std::max(worst, std::abs(r.center_estimate.z() - start_z));
  });
  EXPECT_EQ(worst, 0.0);
}

TEST(ImmEstimator, TheTurnModelTakesOverInATurnAndGarbageLeavesAProbability) {
  Gains g;
  g.estimator = EstimatorKind::imm;
  ImmEstimator imm(g, Vec3(0, 0, 0.5), Vec3::Zero());
  KalmanEstimator kalman(g, Vec3(0, 0, 0.5), Vec3::Zero());
  Vec3 c(0, 0, 0.5), v(0.05, 0, 0);
  double straight = 0.0, turning = 0.0, imm_error = 0.0, kalman_error = 0.0, turn_rate = 0.0;
  for (int k = 0; k < 600; ++k) {
    if (k >= 300) v = Eigen::AngleAxisd(0.05, Vec3::UnitZ()) * v;  // a walker at 0.5 m/s turning round, 0.5 rad/s
    c += v;
    const double th = 0.13 * k;
    const Vec3 p12(4 * std::cos(th), 4 * std::sin(th), 0);
    const Vec3 from_imm = imm.step(p12, p12.dot(c), true).center, from_kalman = kalman.step(p12, p12.dot(c), true).center;
    const double mu = imm.mode_probabilities()[ImmEstimator::kCoordinatedTurn];
    if (k >= 200 && k < 300) straight += mu / 100;
    if (k >= 400 && k < 500) {
      turning += mu / 100;
      turn_rate += imm.turn_rate() / 100;
      imm_error += (from_imm - c).norm() / 100;
      kalman_error += (from_kalman - c).norm() / 100;
    }
  }
  // Measured: 0.261 straight, 0.863 turning, omega 0.0486 rad a step; centre error in the turn 0.013 m (imm)
  // against 0.142 m (kalman).
  std::printf("coordinated-turn model's mean probability: straight %.3f, turning %.3f (turn rate %.4f rad a step); "
              "error in the turn: imm %.4f m, kalman %.4f m\n", straight, turning, turn_rate, imm_error, kalman_error);
  EXPECT_GT(turning, straight + 0.3);
  EXPECT_NEAR(turn_rate, 0.05, 0.005);
  EXPECT_LT(imm_error, 0.8 * kalman_error);
  // Non-finite or absurd input: the step is a prediction, the probabilities stay a distribution, nothing is NaN.
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (const auto& [p12, psi] : {std::pair{Vec3(nan, 0, 0), 1.0}, std::pair{Vec3(4, 0, 0), inf},
                                 std::pair{Vec3(4, 0, 0), 1e300}, std::pair{Vec3(1e300, 1e300, 0), 1.0},
                                 std::pair{Vec3(4, 0, 0), -1e300}}) {
    const EstimatorStep r = imm.step(p12, psi, true);
    ASSERT_TRUE(r.center.allFinite() && r.displacement.allFinite() && r.covariance.allFinite());
    double sum = 0.0;
    for (double mu : imm.mode_probabilities()) {
      EXPECT_GE(mu, 0.0);
      sum += mu;
    }
    EXPECT_NEAR(sum, 1.0, 1e-12);
  }
}

TEST(VerticalExcitation, MakesTheCentresHeightObservable) {
  // ALGORITHM.md §5: with both agents at one height the z error of the 3-D case stays at its start value.
  Scenario s = load_scenario(test::source_dir() + "/scenarios/paper-3d.json");
  s.steps = 400;
  const RunStatistics flat = test::run_closed_loop(s, s.steps);
  EXPECT_NEAR(flat.center_error_mean(), 0.2 / 3.0, 1e-3);  // s_3 is 0.2 m higher: C_z is off by 0.2 / 3 for ever
  const Scenario excited = load_scenario(test::source_dir() + "/scenarios/paper-3d-excited.json");
  for (EstimatorKind kind : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm}) {
    Scenario e = excited;
    e.steps = 400;
    e.gains.estimator = kind;
    double late_z = 0.0;
    test::run_closed_loop(e, e.steps, [&](const Frame&, const StepResult& r) {
      if (r.k >= 200) late_z = std::max(late_z, std::abs(r.center_error.z()));
    });
    EXPECT_LT(late_z, 1e-3) << choice_name(kind);
  }
}

}  // namespace
}  // namespace encircle
