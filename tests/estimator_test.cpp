// Beyond the paper: the Kalman estimator on [C, h] against the paper's, and switching between them mid-run.
#include "core/kalman_estimator.h"
#include "simulation_support.h"

#include <Eigen/Eigenvalues>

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
  Scenario s = load_scenario(test::source_dir() + "/scenarios/paper-drift.json");
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  StepResult before;
  for (int k = 0; k < 150; ++k) sim.apply((before = loop.step(sim.frame())).commands);
  Gains g = s.gains;
  g.estimator = EstimatorKind::kalman;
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

TEST(VerticalExcitation, MakesTheCentresHeightObservable) {
  // ALGORITHM.md §5: with both agents at one height the z error of the 3-D case stays at its start value.
  Scenario s = load_scenario(test::source_dir() + "/scenarios/paper-3d.json");
  s.steps = 400;
  const RunStatistics flat = test::run_closed_loop(s, s.steps);
  EXPECT_NEAR(flat.center_error_mean(), 0.2 / 3.0, 1e-3);  // s_3 is 0.2 m higher: C_z is off by 0.2 / 3 for ever
  const Scenario excited = load_scenario(test::source_dir() + "/scenarios/paper-3d-excited.json");
  for (EstimatorKind kind : {EstimatorKind::paper, EstimatorKind::kalman}) {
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
