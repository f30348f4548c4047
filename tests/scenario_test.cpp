// Scenario files: every shipped one loads; every kind of mistake gets its own message naming the JSON path.
#include "json/json_read.h"
#include "sensors/tum.h"
#include "simulation_support.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

namespace encircle {
namespace {

const std::string kGood = R"({"steps": 10, "agents": [[0, 3, 0.5], [0, 6, 0.5]], "center_estimate": [0, 0, 0.5],
  "targets": [{"start": [1, 0, 0.5], "motion": {"type": "static"}},
              {"motion": {"type": "track", "points": [[0, 2, 0, 0.5], [100, 3, 1, 0.5]]}}]})";

std::string error_of(const std::string& text) {
  try {
    parse_scenario(json_read::parse(text, "s.json"), "s.json");
  } catch (const json_read::Error& e) {
    return e.what();
  }
  return "(no error)";
}

/// kGood with one substring replaced.
std::string with(const std::string& from, const std::string& to) {
  std::string s = kGood;
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

TEST(Scenario, EveryShippedScenarioLoadsAndRuns) {
  int count = 0;
  for (const auto& dir : {"/scenarios", "/scenarios/suite"}) {
    if (!std::filesystem::exists(test::source_dir() + dir)) continue;
    for (const auto& entry : std::filesystem::directory_iterator(test::source_dir() + dir)) {
      if (entry.path().extension() != ".json") continue;
      SCOPED_TRACE(entry.path().string());
      const Scenario s = load_scenario(entry.path());
      const RunStatistics st = test::run_closed_loop(s, std::min<std::int64_t>(s.steps, 400));
      EXPECT_TRUE(std::isfinite(st.as_error_max));
      ++count;
    }
  }
  EXPECT_GE(count, 6);
}

TEST(Scenario, DesignDocExampleParses) {
  const Scenario s = parse_scenario(nlohmann::json::parse(kGood));
  ASSERT_EQ(s.targets.size(), 2u);
  EXPECT_EQ(s.targets[1].motion.type, MotionSpec::Type::track);
  EXPECT_DOUBLE_EQ(s.dt, 0.1);
  EXPECT_EQ(s.target_weights(), (std::vector<double>{0.5, 0.5}));
}

TEST(Scenario, TrackInterpolatesLinearlyAndHoldsOutside) {
  Scenario s = parse_scenario(nlohmann::json::parse(kGood));
  TargetMotion m(s.targets[1], 0.1, 1);
  EXPECT_EIGEN_NEAR(m.advance_to(0), Vec3(2, 0, 0.5), 1e-15);
  for (int k = 1; k < 50; ++k) m.advance_to(k);
  EXPECT_EIGEN_NEAR(m.advance_to(50), Vec3(2.5, 0.5, 0.5), 1e-15);
  for (int k = 51; k < 200; ++k) m.advance_to(k);
  EXPECT_EIGEN_NEAR(m.advance_to(200), Vec3(3, 1, 0.5), 1e-15);
}

TEST(Scenario, TrajectoryFileTargetsFollowTheRecordedPoses) {
  // Issue 4's hybrid runs: a target flies a real recorded trajectory (TUM), path relative to the scenario file.
  const auto dir = test::temp_dir("trajectory_file");
  std::filesystem::create_directories(dir / "data");
  const std::string tum = test::source_dir() + "/tests/data/trajectories/freiburg1_xyz-groundtruth.txt";
  std::filesystem::copy_file(tum, dir / "data/fr1.txt");
  std::ofstream(dir / "hybrid.json") << R"({"steps": 200, "dt": 0.1, "agents": [[0, 3, 0.5], [0, 6, 0.5]],
    "center_estimate": [0, 0, 0.5], "targets": [
      {"motion": {"type": "trajectory_file", "path": "data/fr1.txt", "format": "tum", "time_offset": 1.5,
                  "scale": 2.0, "translate": [1, 2, 3]}},
      {"motion": {"type": "trajectory_file", "path": "data/fr1.txt", "planar": true, "height": 0.5}},
      {"start": [2, 0, 0.5]}]})";
  const Scenario s = load_scenario(dir / "hybrid.json");
  const Trajectory tr = load_tum(tum);
  Simulator sim(s);
  double worst = 0.0;
  for (int k = 0; k < 200; ++k) {
    const Frame& f = sim.frame();
    // Step k is at k dt after the file's first pose, plus the offset for the first target.
    const auto a = tr.at(k * 0.1 + 1.5, 1.0), b = tr.at(k * 0.1, 1.0);
    ASSERT_TRUE(a && b) << k;
    worst = std::max(worst, (f.targets_true[0] - (2.0 * *a + Vec3(1, 2, 3))).norm());
    worst = std::max(worst, (f.targets_true[1] - Vec3(b->x(), b->y(), 0.5)).norm());
    sim.apply({Vec3::Zero(), Vec3::Zero()});
  }
  EXPECT_LT(worst, 1e-9);
  // After the recording ends the target holds its last pose (track semantics).
  std::ofstream(dir / "long.json") << R"({"steps": 10, "dt": 10.0, "agents": [[0, 3, 0.5], [0, 6, 0.5]],
    "center_estimate": [0, 0, 0.5], "targets": [{"motion": {"type": "trajectory_file", "path": "data/fr1.txt"}}]})";
  Simulator held(load_scenario(dir / "long.json"));
  for (int k = 0; k < 5; ++k) held.apply({Vec3::Zero(), Vec3::Zero()});
  EXPECT_EIGEN_NEAR(held.frame().targets_true[0], tr.p.back(), 1e-12);

  auto error_in = [&](const std::string& motion) {
    std::ofstream(dir / "bad.json") << R"({"agents": [[0, 3, 0.5], [0, 6, 0.5]], "center_estimate": [0, 0, 0.5],
      "targets": [{"motion": )" + motion + "}]}";
    try {
      load_scenario(dir / "bad.json");
    } catch (const json_read::Error& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_NE(error_in(R"({"type": "trajectory_file", "path": "data/missing.txt"})").find("targets[0].motion.path: "),
            std::string::npos);
  EXPECT_NE(error_in(R"({"type": "trajectory_file", "path": "data/missing.txt"})").find("missing.txt: cannot read"),
            std::string::npos);
  EXPECT_NE(error_in(R"({"type": "trajectory_file", "path": "data/fr1.txt", "format": "csv"})")
                .find("targets[0].motion.format: unknown trajectory format \"csv\" (known: tum)"),
            std::string::npos);
  EXPECT_NE(error_in(R"({"type": "trajectory_file", "path": "data/fr1.txt", "height": 1})")
                .find("targets[0].motion.height: only with \"planar\": true"),
            std::string::npos);
  EXPECT_NE(error_in(R"({"type": "trajectory_file", "path": "data/fr1.txt", "scale": 0})").find("motion.scale: must not be 0"),
            std::string::npos);
  std::ofstream(dir / "data/broken.txt") << "1.0 0 0 0 0 0 0 1\n2.0 0 0 zero 0 0 0 1\n";
  EXPECT_NE(error_in(R"({"type": "trajectory_file", "path": "data/broken.txt"})").find("broken.txt:2: "), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(Scenario, HybridRunEncirclesARealDroneFlight) {
  // Issue 4: a target flying EuRoC V1_02 (planar), agents simulated in closed loop.
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/drone-v102.json");
  for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm}) {
    Scenario run = s;
    run.gains.estimator = e;
    const RunStatistics st = test::run_closed_loop(run, run.steps);
    std::printf("drone-v102 %-6s mean AS error %.3f m, max %.3f m, least clearance after settling %.3f m\n",
                choice_name(e).c_str(), st.as_error_mean(), st.as_error_max, st.clearance_min_settled);
    EXPECT_LT(st.as_error_mean(), 0.4);
    EXPECT_EQ(st.steps_under_b, 0);
  }
}

// Issue 17: (18) trails each agent's point by |dUpsilon| / |beta| (0.29 m at the paper's gains); the feedforward
// controller steers to where the point will be. On every suite scenario with exact ranges and both estimators it
// must bring the agents closer to their points, leave the AS error as it was (the advance cancels in e_1 + e_2;
// the agents meet the group's turns 0.153 rad further round, hence the 5 % at one start phase: the next test
// averages over them), and keep b. On the smooth motions the agents sit on their points up to the centre
// estimate's own error, which with the Kalman filter is under a millimetre (3d-excited: 0.018 m, its tilt changing
// with the agents' height offsets, which the advance takes at this step's).
TEST(Scenario, TheFeedforwardControllerPutsTheAgentsOnTheirPoints) {
  const std::set<std::string> smooth = {"static", "circle", "drift", "m2", "m5", "m10", "spreading"};
  int scenarios = 0;
  for (const auto& entry : std::filesystem::directory_iterator(test::source_dir() + "/scenarios/suite")) {
    const std::string name = entry.path().stem().string();
    if (entry.path().extension() != ".json" || name.rfind("camera-", 0) == 0) continue;  // rendering: camera_loop_test
    ++scenarios;
    const Scenario s = load_scenario(entry.path().string());
    for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm}) {
      RunStatistics by[2];
      for (ControllerKind c : {ControllerKind::paper, ControllerKind::feedforward}) {
        Scenario run = s;
        run.gains.estimator = e;
        run.gains.controller = c;
        by[static_cast<int>(c)] = test::run_closed_loop(run, run.steps);
      }
      const RunStatistics &paper = by[0], &ff = by[1];
      std::printf("%-24s %-6s mean |e_i| %.4f -> %.4f m (centre error %.4f m), mean AS %.4f -> %.4f m\n", name.c_str(),
                  choice_name(e).c_str(), paper.agent_error_mean(), ff.agent_error_mean(), ff.center_error_mean(),
                  paper.as_error_mean(), ff.as_error_mean());
      const std::string what = name + " with " + choice_name(e);
      EXPECT_LT(ff.agent_error_mean(), paper.agent_error_mean()) << what;
      EXPECT_LE(ff.as_error_mean(), 1.05 * paper.as_error_mean() + 1e-3) << what;
      EXPECT_EQ(ff.steps_under_b, 0) << what;
      if (smooth.count(name)) {
        EXPECT_LT(paper.agent_error_mean(), 0.5) << what;  // today's trailing error is there to remove
        EXPECT_GT(paper.agent_error_mean(), 0.2) << what;
        EXPECT_LE(ff.agent_error_mean(), ff.center_error_mean() + 0.01) << what;
        if (e == EstimatorKind::kalman) {
          EXPECT_LE(ff.agent_error_mean(), 0.03) << what;
        }
      }
      if (name == "3d-excited") {
        EXPECT_LE(ff.agent_error_mean(), 0.03) << what;
      }
    }
  }
  EXPECT_GE(scenarios, 19);
}

// Issue 17, "AS error no worse than with (18)". With (18) each agent trails its point by the angle
// atan(rho pi / |beta|) (0.153 rad at the paper's gains); feedforward puts it on the point. Its run is (18)'s run
// started 0.153 rad further round the circle (students001 with the Kalman filter: 0.14920 m against (18)'s 0.14913
// m so started), and at any one start phase the two meet the group's turns at different places. On
// pedestrians-students001, whose seeds do not vary the run, feedforward's mean AS error is 1.037 of (18)'s at the
// paper's phase and 0.95-1.04 at others; on zara02 a window of start phases 0.2 rad wide triples it (0.029 -> 0.085
// m) with either controller, 0.15 rad apart (docs/decisions.md). Over start phases finer than that window, each
// with its own seed, the controller itself must not cost AS error.
TEST(Scenario, OverStartPhasesTheFeedforwardControllerCostsNoAsError) {
  constexpr int kPhases = 128;  // 0.049 rad apart
  int scenarios = 0;
  for (const std::string name : {"pedestrians-students001", "pedestrians-students003", "pedestrians-zara02", "sinusoid",
                                 "drone-v102", "random-walk", "dead-reckoning"}) {
    const Scenario s = load_scenario(test::source_dir() + "/scenarios/suite/" + name + ".json");
    ++scenarios;
    for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm}) {
      double sum[2] = {0.0, 0.0}, lowest = INFINITY, highest = 0.0;
      for (int p = 0; p < kPhases; ++p) {
        double as[2];
        for (ControllerKind c : {ControllerKind::paper, ControllerKind::feedforward}) {
          Scenario run = s;
          run.gains.estimator = e;
          run.gains.controller = c;
          run.noise.seed = static_cast<std::uint64_t>(1 + p);  // the same noise for both controllers
          as[static_cast<int>(c)] =
              test::run_closed_loop(run, run.steps, {}, 50, 2.0 * M_PI * p / kPhases).as_error_mean();
          sum[static_cast<int>(c)] += as[static_cast<int>(c)];
        }
        lowest = std::min(lowest, as[1] / as[0]);
        highest = std::max(highest, as[1] / as[0]);
      }
      const double paper = sum[0] / kPhases, ff = sum[1] / kPhases;
      std::printf("%-24s %-6s mean AS over %d start phases: (18) %.4f, feedforward %.4f m (%.3f; at one phase %.3f-%.3f)\n",
                  name.c_str(), choice_name(e).c_str(), kPhases, paper, ff, ff / paper, lowest, highest);
      EXPECT_LE(ff, 1.01 * paper) << name << " with " << choice_name(e);
    }
  }
  EXPECT_EQ(scenarios, 7);
}

TEST(Scenario, NoStartExcursionTheRadiusStaysNearTheSettledOneFromStep3) {
  // Issue 17: the radius lead once read the estimate's convergence (C_hat moving 2 m at k = 2) as target motion
  // and flew the agents out to 10 m for 20 steps. From step 3 to 49, r(k) within 1 m of the settled radius (the
  // median r over steps 50-99), with both estimators and both controllers, on the paper scenario and every
  // non-camera suite scenario. A step without any requirement (a dropout before the tracks know every target)
  // holds r as documented, and is not counted.
  std::vector<std::string> paths = {test::source_dir() + "/scenarios/paper.json"};
  for (const auto& entry : std::filesystem::directory_iterator(test::source_dir() + "/scenarios/suite"))
    if (entry.path().extension() == ".json" && entry.path().stem().string().rfind("camera-", 0) != 0)
      paths.push_back(entry.path().string());
  std::sort(paths.begin(), paths.end());
  double worst_seen = 0.0;
  for (const std::string& path : paths) {
    const Scenario s = load_scenario(path);
    for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm})
      for (ControllerKind c : {ControllerKind::paper, ControllerKind::feedforward}) {
        Scenario run = s;
        run.gains.estimator = e;
        run.gains.controller = c;
        std::vector<double> r;
        std::vector<bool> held;
        test::run_closed_loop(run, 100, [&](const Frame&, const StepResult& res) {
          r.push_back(res.radius);
          held.push_back(res.has(kRadiusHeld));
        });
        ASSERT_EQ(r.size(), 100u) << path;
        std::vector<double> late(r.begin() + 50, r.end());
        std::nth_element(late.begin(), late.begin() + 25, late.end());
        const double settled = late[25];
        const std::string what = path + " with " + choice_name(e) + " and " + choice_name(c);
        for (std::size_t k = 3; k < 50; ++k) {
          if (held[k]) continue;
          worst_seen = std::max(worst_seen, std::abs(r[k] - settled));
          EXPECT_LE(std::abs(r[k] - settled), 1.0) << what << ": r(" << k << ") = " << r[k] << ", settled " << settled;
        }
      }
  }
  std::printf("largest |r(k) - settled| over steps 3-49: %.2f m\n", worst_seen);
  EXPECT_GE(paths.size(), 20u);
}

TEST(Scenario, EachMistakeGetsItsOwnMessageWithThePath) {
  struct Case { std::string text, expected; };
  const std::vector<Case> cases = {
      {"{\"steps\": 10,\n  \"agents\": [}", "s.json: not valid JSON at line 2, column 14"},
      {"[1, 2]", "s.json: expected an object, got an array"},
      {with("\"steps\": 10", "\"stpes\": 10"), "s.json: stpes: unknown key (allowed here: name, description, steps"},
      {with("\"steps\": 10", "\"steps\": \"ten\""), "s.json: steps: expected an integer, got a string"},
      {with("\"steps\": 10", "\"steps\": 0"), "s.json: steps: 0 is outside 1..100000000"},
      {with("\"steps\": 10", "\"steps\": 2.5"), "s.json: steps: expected an integer, got a number with a fraction"},
      {with("[[0, 3, 0.5], [0, 6, 0.5]]", "[[0, 3, 0.5]]"), "s.json: agents: expected 2..2 entries, got 1"},
      {with("[0, 6, 0.5]]", "[0, 6]]"), "s.json: agents[1]: expected [x, y, z], got an array of 2"},
      {with("[0, 6, 0.5]]", "[0, 3, 0.5]]"), "s.json: agents: the two agents start at the same point"},
      {with("\"center_estimate\": [0, 0, 0.5],", ""), "s.json: missing required key \"center_estimate\""},
      {with("[1, 0, 0.5]", "[1, null, 0.5]"), "s.json: targets[0].start[1]: expected a number, got null"},
      {with("\"static\"", "\"teleport\""), "s.json: targets[0].motion.type: unknown motion \"teleport\""},
      {with("{\"type\": \"static\"}", "{\"type\": \"static\", \"speed\": 1}"),
       "s.json: targets[0].motion.speed: unknown key (allowed here: type)"},
      {with("[100, 3, 1, 0.5]", "[100, 3, 1]"), "s.json: targets[1].motion.points[1]: expected [k, x, y, z]"},
      {with("[100, 3, 1, 0.5]", "[0, 3, 1, 0.5]"),
       "s.json: targets[1].motion.points[1]: step k = 0 must be greater than the previous point's"},
      {with("{\"motion\": {\"type\": \"track\"", "{\"start\": [0, 0, 0], \"motion\": {\"type\": \"track\""),
       "s.json: targets[1].start: not allowed: a track or trajectory_file motion gives the position itself"},
      {with("\"targets\": [", "\"gains\": {\"beta\": 0.5}, \"targets\": ["),
       "s.json: gains.beta: beta = 0.5 makes |1 + beta| >= 1"},
      {with("\"targets\": [", "\"gains\": {\"bta\": -0.5}, \"targets\": ["), "s.json: gains.bta: unknown gain (known: estimator, controller, beta"},
      {with("\"targets\": [", "\"gains\": {\"rho\": 1.5}, \"targets\": ["), "s.json: gains.rho: rho = 1.5 is outside (0, 1)"},
      {with("\"targets\": [", "\"noise\": {\"dropout\": 2}, \"targets\": ["), "s.json: noise.dropout: 2 is outside [0, 1]"},
      {with("\"targets\": [", "\"gains\": {\"estimator\": \"magic\"}, \"targets\": ["),
       "s.json: gains.estimator: expected one of \"paper\", \"kalman\", \"imm\", got \"magic\""},
      {with("\"targets\": [", "\"targets\": [], \"x\": ["), "s.json: x: unknown key"},
  };
  for (const auto& c : cases) {
    const std::string got = error_of(c.text);
    EXPECT_EQ(got.rfind(c.expected, 0), 0u) << "input:\n" << c.text << "\nexpected prefix: " << c.expected << "\ngot: " << got;
  }
}

TEST(Scenario, FileProblemsNameTheFile) {
  try {
    load_scenario("/nonexistent/paper.json");
    FAIL();
  } catch (const json_read::Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/paper.json: cannot read the scenario file"), std::string::npos);
  }
  const auto dir = std::filesystem::temp_directory_path() / "encircle_scenario_test";
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "empty.json") << "";
  EXPECT_THROW(load_scenario(dir / "empty.json"), json_read::Error);
  std::ofstream(dir / "binary.json") << std::string("\x00\xff\xfe garbage", 12);
  EXPECT_THROW(load_scenario(dir / "binary.json"), json_read::Error);
  {
    std::ofstream big(dir / "big.json");
    big << "{\"pad\": \"" << std::string(kMaxScenarioBytes, ' ') << "\"}";
  }
  try {
    load_scenario(dir / "big.json");
    FAIL();
  } catch (const json_read::Error& e) {
    EXPECT_NE(std::string(e.what()).find("big.json: the scenario file is 16777227 bytes; the limit is 16777216"),
              std::string::npos) << e.what();
  }
  std::filesystem::remove(dir / "big.json");
}

TEST(Scenario, GainsOutsideProofsAreAcceptedButFlagged) {
  const Scenario s = parse_scenario(json_read::parse(with("\"targets\": [", "\"gains\": {\"beta\": -1.7, \"forgetting\": 0.7}, \"targets\": ["), ""));
  const auto problems = validate(s.gains);
  EXPECT_FALSE(has_errors(problems));
  ASSERT_EQ(problems.size(), 2u);
  EXPECT_EQ(problems[0].field, "beta");
  EXPECT_NE(problems[0].message.find("(-1.57735, -0.42265] (35)"), std::string::npos) << problems[0].message;
  EXPECT_EQ(problems[1].field, "forgetting");
}

TEST(Gains, ValidationReturnsEveryProblemAtOnce) {
  Gains g;
  g.rho = 2.0;
  g.b = -1.0;
  g.forgetting = 0.0;
  g.alpha = 0.5;  // outside 2/nu_bar but a legal number
  const auto problems = validate(g);
  std::vector<std::string> fields;
  for (const auto& p : problems) fields.push_back(p.field + (p.severity == GainProblem::Severity::error ? "!" : "?"));
  EXPECT_EQ(fields, (std::vector<std::string>{"rho!", "b!", "forgetting!", "alpha?"}));
  g = Gains{};
  g.beta = std::nan("");
  const auto nan = validate(g);
  ASSERT_EQ(nan.size(), 1u);
  EXPECT_EQ(nan[0].message, "beta must be a finite number");
  EXPECT_TRUE(validate(Gains{}).empty());  // the paper's gains are inside every proof
}

TEST(Gains, EveryNumberHasAHardRangeSoNoValueOverflowsOrVanishes) {
  // Once accepted without a word: b 1e308, max_step 1e308, covariance_max 1e308, kalman_measurement_noise 1e-320.
  auto refused = [](const char* field, double v) {
    Gains g;
    g.*std::get<double Gains::*>(find_gain_field(field)->member) = v;
    for (const auto& p : validate(g))
      if (p.field == field && p.severity == GainProblem::Severity::error) return true;
    return false;
  };
  EXPECT_TRUE(refused("b", 1e308));
  EXPECT_TRUE(refused("max_step", 1e308));
  EXPECT_TRUE(refused("covariance_max", 1e308));
  EXPECT_TRUE(refused("kalman_measurement_noise", 1e-320));
  for (const auto& f : gain_fields()) {
    if (!std::holds_alternative<double Gains::*>(f.member)) continue;
    EXPECT_TRUE(refused(f.name, 1e308)) << f.name;
    EXPECT_TRUE(refused(f.name, -1e308)) << f.name;
  }
  for (const char* positive : {"b", "max_step", "covariance_min", "nu_bar", "spread", "wavelet_scale", "radius_step",
                               "kalman_velocity_noise", "kalman_measurement_noise", "kalman_initial_center_std", "imm_acceleration_noise",
                               "imm_turn_rate_noise", "imm_switch_probability",
                               "forgetting", "information"})
    EXPECT_TRUE(refused(positive, 1e-320)) << positive << ": a denormal is no physical value";
}

TEST(Gains, JsonRoundTrip) {
  Gains g;
  g.beta = -0.7;
  g.displacement_output = DisplacementOutputMode::raw;
  g.rules = 3;
  g.conservative_mirror = false;
  EXPECT_EQ(parse_gains(gains_to_json(g), "gains", Gains{}), g);
  EXPECT_EQ(gains_to_json(g)["displacement_output"], "raw");
}

}  // namespace
}  // namespace encircle
