// The composed loop against the paper's reported behaviour and the project's safety requirements.
#include "core/encirclement_loop.h"
#include "core/range_screen.h"
#include "core/target_tracks.h"
#include "simulation_support.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <deque>
#include <functional>
#include <fstream>

namespace encircle {
namespace {

const char* kStaticTargets = R"([{"start": [1, 0, 0.5], "motion": {"type": "static"}},
                                 {"start": [2, 0, 0.5], "motion": {"type": "static"}},
                                 {"start": [3, 0, 0.5], "motion": {"type": "static"}}])";

// Two smooth motions no faster than 0.02 m per step (dt = 0.1 s).
const char* kMovingTargets = R"([
  {"start": [1, 0, 0.5], "motion": {"type": "sinusoid", "amplitude": [0.3, 0.2, 0], "period": 25}},
  {"start": [2, 0, 0.5], "motion": {"type": "velocity", "velocity": [0.15, 0.1, 0]}},
  {"start": [3, 0, 0.5], "motion": {"type": "velocity", "velocity": [0.15, 0.1, 0]}}])";

TEST(Loop, StaticTargetsWithKnownDisplacementConvergeToMachinePrecision) {
  // The paper's comparison case: target displacements known (here zero, so the FWNN is switched off with
  // alpha = 0 and h_hat = 0 = h). The paper reports ~1e-14.
  Scenario s = test::paper_scenario_with(kStaticTargets, R"({"alpha": 0})");
  test::run_closed_loop(s, 300, [](const Frame& f, const StepResult& r) {
    if (r.k >= 10) {
      EXPECT_LT(r.center_error.norm(), 1e-9) << "k = " << r.k;
      EXPECT_LT((f.center_true - r.center_estimate).norm(), 1e-9);
    }
    if (r.k >= 50) {
      EXPECT_LT(r.as_error.norm(), 1e-6) << "k = " << r.k;
    }
  });
}

TEST(Loop, StaticTargetsWithThePapersFwnn) {
  // With the paper's FWNN the start transient (C_hat off by 2 m) leaks into the training residual and leaves a
  // spurious h_hat of ~5e-8 m/step that alpha eta^2 |p12|^2 ~ 1e-8 per step forgets only slowly: the errors
  // settle near 1e-7 instead of 1e-15. Pinned here so that a change shows.
  Scenario s = test::paper_scenario_with(kStaticTargets);
  const RunStatistics st = test::run_closed_loop(s, 300);
  EXPECT_LT(st.as_error_max, 1e-6);
  EXPECT_LT(st.center_error_max, 1e-6);
  EXPECT_EQ(st.steps_under_b, 0);
}

TEST(Loop, PaperCaseWithMovingTargetsKeepsAsErrorUnderHalfAMetreAndClearanceAboveB) {
  Scenario s = test::paper_scenario_with(kMovingTargets);
  double worst_h = 0.0;
  const RunStatistics st = test::run_closed_loop(s, 600, [&](const Frame& f, const StepResult& r) {
    worst_h = std::max(worst_h, f.center_displacement_true.norm());
    if (r.k >= 50) {
      EXPECT_LT(r.as_error.norm(), 0.5) << "k = " << r.k;  // the paper: AS error below 0.5
    }
    if (r.k >= 50 && r.center_error.norm() < 0.1) {
      EXPECT_GE(r.clearance, s.gains.b) << "k = " << r.k;
    }
  });
  EXPECT_LE(worst_h, 0.02 + 1e-12);
  std::printf("moving targets: mean |e| %.4f, max |e| %.4f after step 50; least clearance %.3f m (b = %.1f)\n",
              st.as_error_mean(), st.as_error_max, st.clearance_min_settled, s.gains.b);
}

TEST(Loop, AgentsEndOppositeEachOtherOnTheCircle) {  // Assumption 3: agent 1 at C - Upsilon, agent 2 at C + Upsilon
  Scenario s = test::paper_scenario_with(kStaticTargets, R"({"alpha": 0})");
  StepResult last;
  Frame last_frame;
  test::run_closed_loop(s, 200, [&](const Frame& f, const StepResult& r) { last = r; last_frame = f; });
  const Vec3 c = last_frame.center_true;
  const Vec3 a1 = last_frame.agents_true[0] - c, a2 = last_frame.agents_true[1] - c;
  EXPECT_NEAR(a1.dot(a2) / (a1.norm() * a2.norm()), -1.0, 1e-6);
  EXPECT_LT(last.agent_errors[0].norm(), 0.6);  // within one step of the turning Upsilon (rho pi r per step)
}

TEST(Loop, MissingRangesPredictOnlyAndHoldTheRadiusWithoutNaN) {
  Scenario s = test::paper_scenario_with(kMovingTargets);
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  StepResult before;
  for (int k = 0; k < 100; ++k) {
    before = loop.step(sim.frame());
    sim.apply(before.commands);
  }
  // Step 100: agent 1's ranges masked, NaN and negative: no target is ranged by both agents, a prediction step.
  Frame f = sim.frame();
  f.range_valid[0] = 0;
  f.ranges[1] = std::nan("");
  f.ranges[2] = -1.0;
  StepResult gap = loop.step(f);
  EXPECT_FALSE(gap.has(kMeasurementUsed));
  EXPECT_FALSE(gap.has(kFwnnTrained));
  EXPECT_TRUE(gap.has(kRadiusHeld));
  EXPECT_EQ(gap.radius, before.radius);
  EXPECT_EIGEN_NEAR(gap.center_estimate, Vec3(before.center_estimate + before.displacement_prediction), 1e-15);
  EXPECT_TRUE(std::isnan(gap.psi));
  EXPECT_TRUE(gap.commands[0].allFinite() && gap.commands[1].allFinite());
  sim.apply(gap.commands);
  // Step 101 measures again but has no psi(k-1): the estimator corrects, the FWNN waits one more step.
  const StepResult back = loop.step(sim.frame());
  EXPECT_TRUE(back.has(kMeasurementUsed));
  EXPECT_FALSE(back.has(kFwnnTrained));
  sim.apply(back.commands);
  EXPECT_TRUE(loop.step(sim.frame()).has(kFwnnTrained));
  // Every range missing for a long stretch: still finite, radius held, agents keep circling.
  for (int k = 0; k < 200; ++k) {
    Frame g = sim.frame();
    std::fill(g.range_valid.begin(), g.range_valid.end(), 0);
    const StepResult r = loop.step(g);
    ASSERT_TRUE(r.center_estimate.allFinite() && r.commands[0].allFinite() && r.commands[1].allFinite());
    ASSERT_TRUE(r.displacement_prediction.allFinite() && std::isfinite(r.radius));
    sim.apply(r.commands);
  }
}

TEST(Loop, NonFiniteAgentPositionsAreRejectedAndStateIsKept) {
  Scenario s = test::paper_scenario_with(kStaticTargets);
  Simulator sim(s);
  EncirclementLoop a(s.gains, {s.center_estimate, s.target_weights()});
  EncirclementLoop b(s.gains, {s.center_estimate, s.target_weights()});
  for (int k = 0; k < 30; ++k) {
    const StepResult r = a.step(sim.frame());
    b.step(sim.frame());
    if (k == 10) {
      Frame bad = sim.frame();
      bad.agents[0].x() = INFINITY;
      EXPECT_TRUE(b.step(bad).has(kInputRejected));
    }
    sim.apply(r.commands);
  }
  const StepResult ra = a.step(sim.frame()), rb = b.step(sim.frame());
  EXPECT_EQ(ra.center_estimate, rb.center_estimate);  // the rejected frame changed nothing
}

TEST(Loop, TenMillionPlanarStepsStayFiniteWithBoundedCovariance) {
  Scenario s = test::paper_scenario_with(kMovingTargets);
  s.targets[1].motion.velocity.setZero();
  s.targets[2].motion.velocity.setZero();
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  bool finite = true;
  double worst_center_error = 0.0;
  for (std::int64_t k = 0; k < 10'000'000; ++k) {
    const StepResult r = loop.step(sim.frame());
    finite = finite && r.center_estimate.allFinite() && r.commands[0].allFinite() && r.commands[1].allFinite() &&
             std::isfinite(r.radius) && r.displacement_prediction.allFinite();
    if (k > 100) worst_center_error = std::max(worst_center_error, r.center_error.head<2>().norm());
    if (!finite) {
      ADD_FAILURE() << "non-finite output at step " << k;
      break;
    }
    sim.apply(r.commands);
  }
  const Mat3& xi = loop.covariance();
  EXPECT_TRUE(xi.allFinite());
  EXPECT_EQ(xi, Mat3(xi.transpose()));
  Eigen::SelfAdjointEigenSolver<Mat3> eig(xi);
  EXPECT_GE(eig.eigenvalues().minCoeff(), s.gains.covariance_min * (1 - 1e-9));
  EXPECT_LE(eig.eigenvalues().maxCoeff(), s.gains.covariance_max * (1 + 1e-9));
  EXPECT_LT(worst_center_error, 0.05);  // no loss of accuracy in the excited plane (only the sinusoid moves)
}

TEST(Loop, GainsChangeTakesEffectOnTheNextStep) {
  Scenario s = test::paper_scenario_with(kStaticTargets);
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  StepResult r;
  for (int k = 0; k < 80; ++k) {
    r = loop.step(sim.frame());
    sim.apply(r.commands);
  }
  Gains g = s.gains;
  g.b = 1.5;
  loop.set_gains(g);
  r = loop.step(sim.frame());
  EXPECT_NEAR(r.radius - r.radius_requirement, 1.5, 0.1 + 1e-9);
}

TEST(Loop, IsDeterministicBitForBit) {
  Scenario s = test::paper_scenario_with(kMovingTargets);
  s.noise.range_sigma = 0.02;
  s.noise.dropout = 0.1;
  std::vector<Vec3> first, second;
  test::run_closed_loop(s, 300, [&](const Frame&, const StepResult& r) { first.push_back(r.center_estimate); });
  test::run_closed_loop(s, 300, [&](const Frame&, const StepResult& r) { second.push_back(r.center_estimate); });
  EXPECT_EQ(first, second);
}

// A committed CSV of the paper scenario's first 300 steps; a behaviour change shows in review as a diff.
// Regenerate with ENCIRCLE_REGENERATE=1 after a deliberate change.
TEST(RangeScreen, CatchesFrozenAndJumpingRangesAndNeverLocksOut) {
  Gains g;  // frozen after 3 bit-identical repeats while moving; jumps beyond 1 m per step plus the agent's travel
  RangeScreen screen(g);
  Frame f;
  f.ranges = {5.0, 5.0};
  f.range_valid = {1, 1};
  f.displacements = {Vec3(0.1, 0, 0), Vec3::Zero()};  // agent 1 moves, agent 2 stands
  std::vector<std::uint8_t> usable;
  std::vector<std::uint32_t> flags;
  for (int k = 0; k < 6; ++k) flags.push_back(screen.screen(f, usable));
  // Agent 1's range repeats while it moves: frozen from the third repeat (the fourth step); agent 2's does not
  // count, it did not move.
  EXPECT_EQ(flags, (std::vector<std::uint32_t>{0, 0, 0, kRangeFrozen, kRangeFrozen, kRangeFrozen}));
  EXPECT_EQ(usable, (std::vector<std::uint8_t>{0, 1}));
  f.ranges[0] = 5.05;  // it changes: usable again
  EXPECT_EQ(screen.screen(f, usable), 0u);
  EXPECT_EQ(usable[0], 1);
  // An outlier: dropped once; the next value agrees with the last good one and passes.
  f.ranges[0] = 9.0;
  EXPECT_EQ(screen.screen(f, usable), kRangeJump);
  EXPECT_EQ(usable[0], 0);
  f.ranges[0] = 5.1;
  EXPECT_EQ(screen.screen(f, usable), 0u);
  // A real jump (a target that moved 3 m): dropped once, then the world's new value is accepted for good.
  f.ranges[0] = 8.1;
  EXPECT_EQ(screen.screen(f, usable), kRangeJump);
  f.ranges[0] = 8.15;
  EXPECT_EQ(screen.screen(f, usable), 0u);
  f.ranges[0] = 8.2;
  EXPECT_EQ(screen.screen(f, usable), 0u);
  // Off: nothing is judged.
  g.frozen_range_steps = 0;
  g.range_jump_limit = 0.0;
  RangeScreen off(g);
  for (int k = 0; k < 6; ++k) EXPECT_EQ(off.screen(f, usable), 0u);
}

TEST(Faults, InjectedFaultsAreCaughtFlaggedAndPredictedThrough) {
  const Scenario base = load_scenario(test::source_dir() + "/scenarios/faults.json");
  for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm}) {
    Scenario s = base;
    s.gains.estimator = e;
    std::vector<std::int64_t> frozen, jumps;
    std::int64_t predicted = 0;
    double after_jump = 0.0;
    const RunStatistics st = test::run_closed_loop(s, s.steps, [&](const Frame&, const StepResult& r) {
      ASSERT_TRUE(r.center_estimate.allFinite() && r.commands[0].allFinite() && r.commands[1].allFinite()) << r.k;
      if (r.has(kRangeFrozen)) {
        frozen.push_back(r.k);
        // A frozen range never reaches the estimator: its target is unranged; the others may measure the centre
        // through the targets' tracks (docs/decisions.md, "Partial ranges").
        EXPECT_TRUE(!r.has(kMeasurementUsed) || r.has(kPartialRanges)) << r.k;
      }
      if (r.has(kRangeJump)) jumps.push_back(r.k);
      predicted += !r.has(kMeasurementUsed);
      if (r.k >= 350 && r.k < 400) after_jump = std::max(after_jump, r.as_error.norm());
    });
    // Frozen from step 150 for 40 steps: caught from the third repeat on, on every step it was not also dropped.
    ASSERT_FALSE(frozen.empty());
    EXPECT_GE(frozen.front(), 153);
    EXPECT_LE(frozen.back(), 189);
    EXPECT_GE(frozen.size(), 25u);
    // Target 3 jumps 1.5 m at step 300: one step dropped, then the new distance is accepted.
    EXPECT_EQ(jumps, (std::vector<std::int64_t>{300}));
    std::printf("%-6s faults: %zu steps frozen (150-189 injected), jumps at %lld, %lld steps predicted only; mean AS "
                "error %.3f m, max over steps 350-399 %.3f m\n",
                choice_name(e).c_str(), frozen.size(), (long long)jumps.front(), (long long)predicted,
                st.as_error_mean(), after_jump);
    // Recovered after the jump (measured 2026-12-23, max over steps 350-399: paper 0.179, kalman 0.002, imm 0.018 m:
    // its manoeuvre models read the jump as one for a while).
    EXPECT_LT(after_jump, e == EstimatorKind::paper ? 0.5 : e == EstimatorKind::kalman ? 0.1 : 0.2);
  }
}

TEST(Faults, TheScreenRejectsOutliersThatWouldOtherwiseLeadTheEstimateAstray) {
  // 2 % outliers of std 2 m on every range: the jump test drops most of them.
  Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/drift.json");
  s.noise.outlier_probability = 0.02;
  s.noise.outlier_sigma = 2.0;
  s.noise.seed = 3;
  for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm}) {
    Scenario on = s, off = s;
    on.gains.estimator = off.gains.estimator = e;
    off.gains.frozen_range_steps = 0;
    off.gains.range_jump_limit = 0.0;
    const double with = test::run_closed_loop(on, on.steps).as_error_mean();
    const double without = test::run_closed_loop(off, off.steps).as_error_mean();
    std::printf("%-6s 2%% outliers: mean AS error %.3f m with the screen, %.3f m without\n", choice_name(e).c_str(),
                with, without);
    EXPECT_LT(with, without) << choice_name(e);
  }
}

TEST(Regression, PaperScenarioFirst300StepsMatchTheCommittedCsv) {
  const std::string path = test::source_dir() + "/tests/data/paper_first_300_steps.csv";
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  std::vector<std::vector<double>> rows;
  test::run_closed_loop(s, 300, [&](const Frame& f, const StepResult& r) {
    std::vector<double> row = {double(r.k)};
    for (const auto& v : {f.agents[0], f.agents[1], r.center_estimate, r.displacement_prediction, r.as_error})
      row.insert(row.end(), v.data(), v.data() + 3);
    row.push_back(r.radius);
    rows.push_back(row);
  });
  const char* header = "k,x1,y1,z1,x2,y2,z2,chat_x,chat_y,chat_z,hhat_x,hhat_y,hhat_z,e_x,e_y,e_z,radius";
  if (std::getenv("ENCIRCLE_REGENERATE")) {
    std::ofstream out(path);
    out << header << "\n";
    out.precision(17);
    for (const auto& row : rows) {
      for (std::size_t i = 0; i < row.size(); ++i) out << (i ? "," : "") << row[i];
      out << "\n";
    }
    GTEST_SKIP() << "regenerated " << path;
  }
  std::ifstream in(path);
  ASSERT_TRUE(in) << "missing " << path;
  std::string line;
  std::getline(in, line);
  ASSERT_EQ(line, header);
  std::size_t n = 0;
  while (std::getline(in, line) && n < rows.size()) {
    std::stringstream ss(line);
    std::string cell;
    for (std::size_t i = 0; std::getline(ss, cell, ','); ++i)
      ASSERT_NEAR(std::stod(cell), rows[n][i], 1e-9) << "row k = " << n << ", column " << i;
    ++n;
  }
  EXPECT_EQ(n, rows.size());
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

/// The simulator's frames with ranges `delay(k)` steps old at step k, as a camera's are, marked `age` old (the
/// truth of the delay, or 0 to hide it from the loop), give or take `spread`; with a spread, as from a live rig,
/// step 0's ranges on time until the late ones arrive.
class LateRanges final : public LoopPort {
 public:
  LateRanges(const Scenario& s, std::function<int(std::int64_t)> delay, int age, int spread = 0)
      : sim_(s), delay_(std::move(delay)), age_(age), spread_(spread) {}
  const Frame& frame() const override {
    out_ = sim_.frame();
    past_.push_back({out_.ranges, out_.range_valid});
    if (past_.size() > kKept) past_.pop_front();
    const auto delay = static_cast<std::size_t>(delay_(out_.k));
    out_.range_age = age_;
    out_.range_age_spread = spread_;
    if (past_.size() <= delay) {
      if (spread_ > 0) {
        // A live rig's start: the world waited at step 0, so its images have arrived, and the source says so.
        out_.ranges = past_.front().first;
        out_.range_valid = past_.front().second;
        out_.range_age = static_cast<int>(out_.k);
      } else {
        std::fill(out_.range_valid.begin(), out_.range_valid.end(), 0);  // not arrived yet
      }
    } else {
      out_.ranges = past_[past_.size() - 1 - delay].first;
      out_.range_valid = past_[past_.size() - 1 - delay].second;
    }
    return out_;
  }
  void apply(const std::array<Vec3, 2>& u) override { sim_.apply(u); }

 private:
  static constexpr std::size_t kKept = 8;
  Simulator sim_;
  std::function<int(std::int64_t)> delay_;
  int age_, spread_;
  mutable Frame out_;
  mutable std::deque<std::pair<std::vector<double>, std::vector<std::uint8_t>>> past_;
};

RunStatistics run_late(const Scenario& s, std::function<int(std::int64_t)> delay, int age, int spread = 0,
                       int* corrected = nullptr) {
  LateRanges port(s, std::move(delay), age, spread);
  ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
  for (std::int64_t k = 0; k < 300; ++k)
    closed.step(port, [&](const Frame&, const StepResult& r) {
      if (corrected && r.has(kRangeAgeCorrected)) ++*corrected;
    });
  return closed.statistics();
}
RunStatistics run_late(const Scenario& s, int delay, int age, int spread = 0, int* corrected = nullptr) {
  return run_late(s, [delay](std::int64_t) { return delay; }, age, spread, corrected);
}

TEST(Loop, LateRangesPairedWithThePositionsOfTheirStepKeepTheEncirclement) {
  // docs/decisions.md, "Latency": ranges 3 steps old, as the stand-in's H.264 stream delivers them.
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  const RunStatistics exact = run_late(s, 0, 0), told = run_late(s, 3, 3), untold = run_late(s, 3, 0);
  std::printf("ranges 3 steps late: mean AS error %.4f m told, %.4f m untold; %.4f m on time; least clearance %.3f / %.3f m\n",
              told.as_error_mean(), untold.as_error_mean(), exact.as_error_mean(), told.clearance_min, untold.clearance_min);
  EXPECT_LT(told.as_error_mean(), exact.as_error_mean() + 0.1);
  EXPECT_GT(told.clearance_min, s.gains.b);
  // The reason for the rule (on camera ranges: metres). 0.053 m told against 0.135 m untold (0.238 m untold
  // before the radius rule read its samples at the present estimate: a smaller start circle).
  EXPECT_GT(untold.as_error_mean(), 2 * told.as_error_mean());
}

TEST(Loop, RangesOfAnUncertainStepArePairedWithTheStepThatFitsTheTargets) {
  // docs/decisions.md, "Latency": a live camera's age is a guess from seconds, and a loaded machine reads the
  // images a step later than the guess. Told 2 steps give or take one, ranges 3 steps old are paired with their
  // own step: where it is clear (the start, where the agents cross 2 m a step), and on the steps where no step
  // is clearly better (steady flight) at the offset the last clear choice found.
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  int corrected = 0, corrected_when_right = 0;
  const RunStatistics told = run_late(s, 3, 3), short_guess = run_late(s, 3, 2);
  const RunStatistics spread = run_late(s, 3, 2, 1, &corrected), right_with_spread = run_late(s, 3, 3, 1, &corrected_when_right);
  std::printf("ranges 3 steps late, told 2: mean AS error %.4f m; told 2 +- 1: %.4f m (%d steps paired with another "
              "age); told 3: %.4f m, told 3 +- 1: %.4f m (%d steps moved)\n",
              short_guess.as_error_mean(), spread.as_error_mean(), corrected, told.as_error_mean(),
              right_with_spread.as_error_mean(), corrected_when_right);
  EXPECT_GT(corrected, 250);
  // 2026-12-24: 0.053 m as told 3, against 0.29 m told 2. Before the offset was kept, the steps of steady flight
  // that no candidate clearly fits (the agents step 0.3 m, near the decisiveness margin) were paired at the stated
  // age: 1.04 m (0.53 m before a target seen again stopped counting as the radius's growth, RadiusRule).
  EXPECT_LT(spread.as_error_mean(), told.as_error_mean() + 0.01);
  EXPECT_LT(spread.as_error_mean(), 0.5 * short_guess.as_error_mean());
  EXPECT_EQ(corrected_when_right, 0);
  EXPECT_NEAR(right_with_spread.as_error_mean(), told.as_error_mean(), 0.01);  // a right guess is kept
}

TEST(Loop, ALagThatChangesIsFollowedAndOneThatJittersIsNotTakenForIt) {
  // The offset kept from the last clear choices (docs/decisions.md, "Latency"): a machine whose load eases reads
  // the images 3 steps late, then 2; one that is busy by turns reads them 2 or 3 steps late at random (8 draws).
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  const auto easing = [](std::int64_t k) { return k < 150 ? 3 : 2; };
  int corrected = 0;
  const RunStatistics easing_told = run_late(s, easing, 2), easing_spread = run_late(s, easing, 2, 1, &corrected);
  std::printf("lag 3 then 2, told 2: mean AS error %.4f m; told 2 +- 1: %.4f m (%d steps paired with another age)\n",
              easing_told.as_error_mean(), easing_spread.as_error_mean(), corrected);
  // 2026-12-24: 0.164 m against 0.241 m told 2 (0.271 m before the offset was kept).
  EXPECT_LT(easing_spread.as_error_mean(), easing_told.as_error_mean() - 0.05);
  std::vector<double> jittered;
  for (std::uint64_t draw = 0; draw < 8; ++draw) {
    const auto jitter = [draw](std::int64_t k) {
      std::uint64_t z = (static_cast<std::uint64_t>(k) + draw * 1000003ULL) * 0x9e3779b97f4a7c15ULL;
      z = (z ^ (z >> 31)) * 0xbf58476d1ce4e5b9ULL;
      return ((z ^ (z >> 29)) & 1) ? 2 : 3;
    };
    jittered.push_back(run_late(s, jitter, 2, 1).as_error_mean());
  }
  std::sort(jittered.begin(), jittered.end());
  const double median = 0.5 * (jittered[3] + jittered[4]);
  std::printf("lag 2 or 3 at random, told 2 +- 1, 8 draws: median mean AS error %.4f m, largest %.4f m\n", median,
              jittered.back());
  // 2026-12-24: median 0.247 m, largest 0.377 m; before the offset was kept, 0.281 m and 0.641 m. Kept from the last
  // clear choice alone (no agreement asked), 0.375 m and 0.514 m (measured before RadiusRule's change of that day):
  // a jittering lag's last clear offset is a coin toss.
  EXPECT_LT(median, 0.3);
  EXPECT_LT(jittered.back(), 0.45);
}

TEST(Loop, RangesOlderThanTheRunAreNotUsed) {
  // An age reaching before step 0 (or beyond the 16 steps kept) names positions the loop never had.
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  Simulator sim(s);
  Frame f = sim.frame();
  f.range_age = 1;
  EXPECT_FALSE(loop.step(f).has(kMeasurementUsed));  // step 0 with ranges of step -1
  f.k = 1;
  f.range_age = 1;
  EXPECT_TRUE(loop.step(f).has(kMeasurementUsed));
  f.k = 40;
  f.range_age = 20;  // beyond the 16 steps kept
  EXPECT_FALSE(loop.step(f).has(kMeasurementUsed));
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

/// The simulator's frames with one target unranged by both agents on every step, a different one each step (a
/// camera's occlusions, at their worst): no step has every range.
class OneTargetHidden final : public LoopPort {
 public:
  explicit OneTargetHidden(const Scenario& s) : sim_(s) {}
  const Frame& frame() const override {
    out_ = sim_.frame();
    const std::size_t m = out_.target_count(), hidden = static_cast<std::size_t>(out_.k) % m;
    out_.range_valid[hidden] = out_.range_valid[m + hidden] = 0;
    return out_;
  }
  void apply(const std::array<Vec3, 2>& u) override { sim_.apply(u); }

 private:
  Simulator sim_;
  mutable Frame out_;
};

TEST(Loop, StepsWithSomeTargetsUnrangedStillMeasureTheCentre) {
  // docs/decisions.md, "Partial ranges": before it, this run never corrected once (every step lacks a target).
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  const RunStatistics exact = test::run_closed_loop(s, 300);
  OneTargetHidden port(s);
  ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
  int measured = 0, partial = 0;
  for (std::int64_t k = 0; k < 300; ++k)
    closed.step(port, [&](const Frame&, const StepResult& r) {
      measured += r.has(kMeasurementUsed);
      partial += r.has(kPartialRanges);
    });
  const RunStatistics hidden = closed.statistics();
  std::printf("one target unranged each step: mean AS %.4f m (every range: %.4f m), %d of 300 steps corrected, least clearance %.3f m\n",
              hidden.as_error_mean(), exact.as_error_mean(), measured, hidden.clearance_min);
  // Every step but the blind start's first six (until the tracks have located the three targets), each of which
  // ranges a pair the step before did not: the paper's estimator differences psi (§2.3) and measures only a pair
  // ranged twice running (docs/decisions.md, "Partial ranges").
  EXPECT_EQ(measured, 294);
  EXPECT_EQ(partial, 294);
  EXPECT_LT(hidden.as_error_mean(), exact.as_error_mean() + 0.05);
  EXPECT_GT(hidden.clearance_min, s.gains.b);
}

TEST(Loop, ARangeFarOffItsTargetsTrackIsLeftOutOnceAndTakenBackIfItStays) {
  // docs/decisions.md, "A range far off its track": ranges from images, target 0 hidden on step 5 (the tracks
  // start). Agent 2's range of target 2 is 0.45 m long on step 120 alone, then from step 150 on for good (a biased
  // range); in a third run target 2 is seen 0.45 m off its place from step 150 on by both agents (it moved).
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  enum class Fault { none, outliers, moved };
  const auto run = [&](Fault fault) {
    Simulator sim(s);
    EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
    std::vector<StepResult> out;
    for (int k = 0; k < 160; ++k) {
      Frame f = sim.frame();
      const std::size_t m = f.target_count();
      f.detections.assign(2 * m, RangeDetection{1, 1, 0.3f});
      if (k == 5) f.range_valid[0] = f.range_valid[m] = 0;
      if (fault == Fault::outliers && (k == 120 || k >= 150)) f.ranges[m + 2] += 0.45;
      if (fault == Fault::moved && k >= 150)
        for (int i = 0; i < 2; ++i) f.ranges[i * m + 2] = (f.agents[i] - f.targets_true[2] - Vec3(0.45, 0, 0)).norm();
      out.push_back(loop.step(f));
      sim.apply(out.back().commands);
    }
    return out;
  };
  const std::vector<StepResult> clean = run(Fault::none), off = run(Fault::outliers), moved = run(Fault::moved);
  std::vector<std::int64_t> flagged;
  for (const StepResult& r : off) {
    if (r.has(kRangeOffTrack)) flagged.push_back(r.k);
    EXPECT_FALSE(r.has(kRangeJump)) << r.k;  // the range screen passes every one of them
  }
  for (const StepResult& r : clean) EXPECT_FALSE(r.has(kRangeOffTrack)) << r.k;
  ASSERT_FALSE(flagged.empty());
  EXPECT_EQ(flagged.front(), 120);
  // Left out, target 2 stands in by its track: step 120's requirement and centre are the clean run's but for
  // millimetres.
  std::printf("step 120: requirement %.4f m (clean %.4f), centre %.4f m from the clean run's\n",
              off[120].radius_requirement, clean[120].radius_requirement,
              (off[120].center_estimate - clean[120].center_estimate).norm());
  EXPECT_NEAR(off[120].radius_requirement, clean[120].radius_requirement, 0.02);
  EXPECT_LT((off[120].center_estimate - clean[120].center_estimate).norm(), 0.005);
  // Never twice running: the lasting offset is left out on step 150 and taken on 151; it stays off its track (the
  // other agent's range disagrees with it), so from then on it is taken every other step.
  ASSERT_GE(flagged.size(), 2u);
  EXPECT_EQ(flagged[1], 150);
  for (std::size_t i = 1; i < flagged.size(); ++i) EXPECT_GT(flagged[i], flagged[i - 1] + 1) << flagged[i];
  EXPECT_FALSE(off[151].has(kRangeOffTrack));
  EXPECT_GT(std::fabs(off[151].radius_requirement - clean[151].radius_requirement), 0.05);
  // A target that moved: its ranges agree with each other, the track follows them once taken, and within a few
  // steps none is off its track any more.
  std::vector<std::int64_t> moved_flagged;
  for (const StepResult& r : moved)
    if (r.has(kRangeOffTrack)) moved_flagged.push_back(r.k);
  ASSERT_FALSE(moved_flagged.empty());
  EXPECT_EQ(moved_flagged.front(), 150);
  EXPECT_LE(moved_flagged.back(), 154);
}

TEST(TargetTracks, ATargetRangedFromTurningDirectionsIsLocatedAndAHiddenOneIsLostInTime) {
  Gains g;
  TargetTracks tracks(g, 2, Vec3(0, 0, 0.5));
  const Vec3 s0(1.0, -0.5, 0.5), s1(-0.7, 0.8, 0.5);
  std::vector<double> psi(2), var(2, 0.01 * 0.01);
  std::vector<std::uint8_t> ranged{1, 1};
  for (int k = 0; k < 80; ++k) {
    const double a = 0.13 * k;  // p12 turning as the agents circle
    const Vec3 p12(4.0 * std::cos(a), 4.0 * std::sin(a), 0.0);
    psi = {p12.dot(s0), p12.dot(s1)};  // (8)
    ranged[1] = k < 20;                // target 1 hidden from step 20 on
    tracks.step(p12, psi, var, ranged);
    if (k == 19) {
      EXPECT_TRUE(tracks.all_located());
      EXPECT_LT((tracks.position(1) - s1).head<2>().norm(), 0.02);
    }
  }
  EXPECT_TRUE(tracks.located(0));
  EXPECT_LT((tracks.position(0) - s0).head<2>().norm(), 0.02);
  EXPECT_FALSE(tracks.located(1));  // 60 steps unseen (6 s at 10 Hz): its uncertainty has outgrown kLocatedStd
  EXPECT_GT(tracks.planar_std(1), TargetTracks::kLocatedStd);
}

TEST(TargetTracks, AHiddenTargetWalksOnBesideItsGroupAndAnUnseenGroupComesToRest) {
  // The coast (kalman_estimator.h) is for a group out of view: a target hidden behind another while the rest of
  // its group is ranged keeps its velocity, and only when no target is ranged do the tracks slow to rest.
  Gains g;
  TargetTracks tracks(g, 2, Vec3(0, 0, 0.5));
  const Vec3 s0(1.0, -0.5, 0.5), s1(-0.7, 0.8, 0.5), v(0.02, 0.01, 0.0);  // both walk v a step
  std::vector<double> psi(2), var(2, 0.01 * 0.01);
  std::vector<std::uint8_t> ranged(2);
  Vec3 seen_last;
  for (int k = 0; k < 130; ++k) {
    const double a = 0.13 * k;
    const Vec3 p12(4.0 * std::cos(a), 4.0 * std::sin(a), 0.0);
    psi = {p12.dot(s0 + k * v), p12.dot(s1 + k * v)};  // (8)
    ranged = {k < 70, k < 40};                          // target 1 hidden from 40, the group unseen from 70
    tracks.step(p12, psi, var, ranged);
    if (k == 69) {
      // 30 steps hidden: had its track coasted after 10 of them, it would lag its target by about 0.25 m.
      EXPECT_LT((tracks.position(1) - (s1 + k * v)).head<2>().norm(), 0.05);
      seen_last = tracks.position(0);
    }
  }
  // 60 steps with the group unseen: at constant velocity the track would walk 60 |v| = 1.34 m; it walks about
  // 10 + 9 steps' worth (0.43 m) and stops.
  const double walked = (tracks.position(0) - seen_last).head<2>().norm();
  EXPECT_GT(walked, 0.3);
  EXPECT_LT(walked, 0.5);
}

TEST(TargetTracks, ATargetOneAgentRangesAloneKeepsItsPlaceThroughATurn) {
  // A target ranged by both agents, then by agent 1 alone while it turns: its lone range corrects its track, which
  // would otherwise walk on at the velocity psi_j last gave it.
  Gains g;
  TargetTracks with_lone(g, 2, Vec3(0, 0, 0.5)), psi_only(g, 2, Vec3(0, 0, 0.5));
  const Vec3 s0(1.0, -0.5, 0.5);
  Vec3 s1(-0.7, 0.8, 0.5);
  std::vector<double> psi(2), var(2, 0.01 * 0.01);
  std::vector<std::uint8_t> ranged(2);
  TargetTracks::Besides besides;
  besides.lone.resize(2);
  besides.target_height = 0.5;
  for (int k = 0; k < 80; ++k) {
    s1 += k < 40 ? Vec3(0.02, 0.01, 0.0) : Vec3(-0.01, 0.02, 0.0);  // turns a right angle at step 40
    const double a = 0.13 * k;
    const Vec3 x1(2.0 * std::cos(a), 2.0 * std::sin(a), 0.5), x2 = -x1 + Vec3(0, 0, 1.0);
    const Vec3 p12 = x1 - x2;
    psi = {p12.dot(s0), p12.dot(s1)};  // (8)
    ranged = {1, k < 30};              // target 1 ranged by agent 1 alone from step 30 on
    besides.agents = {x1, x2};
    besides.lone[1] = ranged[1] ? TargetTracks::LoneRange{} : TargetTracks::LoneRange{0, (s1 - x1).norm(), 0.005 * 0.005};
    with_lone.step(p12, psi, var, ranged, besides);
    psi_only.step(p12, psi, var, ranged);
  }
  EXPECT_TRUE(with_lone.located(1));
  EXPECT_LT((with_lone.position(1) - s1).head<2>().norm(), 0.05);
  EXPECT_GT((psi_only.position(1) - s1).head<2>().norm(), 0.3);  // without it, the turn is missed
}

TEST(TargetTracks, AcrossTheLineATargetToldApartIsPlacedAtOnce) {
  // psi_j places a target along p12 only; where its images are told apart, its place across the line is measured
  // too, and one step places it where psi_j alone needs p12 to turn.
  Gains g;
  TargetTracks tracks(g, 1, Vec3(0, 0, 0.5));
  const Vec3 s(0.6, 0.9, 0.5), p12(4.0, 0.0, 0.0), n(0.0, 1.0, 0.0);
  TargetTracks::Besides besides;
  besides.across = {CentreProjection{n, n.dot(s), 0.01 * 0.01}};
  tracks.step(p12, {p12.dot(s)}, {0.01 * 0.01}, {1}, besides);
  EXPECT_LT((tracks.position(0) - s).head<2>().norm(), 0.02);
  EXPECT_TRUE(tracks.located(0));
}

TEST(Loop, ARadiusBeyondTheCamerasReachComesBackIn) {
  // docs/decisions.md, "A radius out of the camera's reach": paper.json with ranges from images, target 3 held at
  // its circle's centre. It walks 2.5 m out on steps 100-149 and runs back on steps 150-159: the circle widens to
  // take it and, once it is back, is held wide for the radius rule's hold (as the guard took it to the room's
  // bound at dusk). From step 160 on a range longer than the camera's reach is not seen, and out there the agents
  // range each target from one side only. The Kalman filter (it takes a track's spread where the
  // source states psi's variance).
  Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  s.gains.estimator = EstimatorKind::kalman;
  MotionSpec walk;
  walk.type = MotionSpec::Type::track;
  const Vec3 home(2.7, 0.0, 0.5), out(5.2, 0.0, 0.5);
  walk.points = {{0, home}, {100, home}, {150, out}, {160, home}};
  s.targets[2].motion = walk;
  constexpr double kReach = 3.0;  // [m]
  constexpr int kSteps = 400;
  const auto run = [&](bool reach_limited) {
    Simulator sim(s);
    EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
    std::vector<StepResult> out;
    for (int k = 0; k < kSteps; ++k) {
      Frame f = sim.frame();
      const std::size_t m = f.target_count();
      f.detections.assign(2 * m, RangeDetection{1, 1, 0.3f});
      if (k == 5) f.range_valid[0] = f.range_valid[m] = 0;  // target 1 hidden: the tracks start
      if (reach_limited && k >= 160)
        for (std::size_t i = 0; i < 2 * m; ++i)
          if (f.ranges[i] > kReach) f.range_valid[i] = 0;
      out.push_back(loop.step(f));
      sim.apply(out.back().commands);
    }
    return out;
  };
  const std::vector<StepResult> seen = run(false), reach = run(true);
  // Back within reach and measuring, and then the circle the clear run flies.
  std::int64_t back = -1;
  for (int k = 161; k < kSteps && back < 0; ++k)
    if (const StepResult& r = reach[static_cast<std::size_t>(k)]; r.has(kMeasurementUsed) && r.radius < kReach) back = k;
  double worst_as = 0.0, radius_gap = 0.0;
  for (int k = kSteps - 50; k < kSteps; ++k) {
    const std::size_t i = static_cast<std::size_t>(k);
    worst_as = std::max(worst_as, reach[i].as_error.norm());
    radius_gap = std::max(radius_gap, std::fabs(reach[i].radius - seen[i].radius));
  }
  std::printf("radius %.2f m at k = 160; measuring again within reach from k = %lld; last 50 steps: largest |AS| "
              "%.3f m, radius within %.2f m of the clear run's\n",
              reach[160].radius, static_cast<long long>(back), worst_as, radius_gap);
  ASSERT_GT(reach[160].radius, kReach + 0.5);  // out of reach: no target within it of both agents
  ASSERT_GE(back, 0) << "the radius stayed out of the camera's reach";
  EXPECT_LT(back, 300);
  EXPECT_LT(worst_as, 0.05);
  EXPECT_LE(radius_gap, 0.35);
  for (const StepResult& r : reach) EXPECT_GE(r.clearance, s.gains.b) << r.k;
}

}  // namespace
}  // namespace encircle
