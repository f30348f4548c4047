// Issue 17: the clearance b on motions the suite has never seen. Random group motions (smooth, turning,
// accelerating, stop-and-go, random walks, sinusoids; groups that hold, spread, merge, rotate and jostle), each
// closed with both estimators and both controllers on exact ranges: a step closer than b to a target is a failure
// unless the loop flagged, on the step before, that no radius could assure b (`clearance_not_assured`).
#include "core/controller.h"
#include "simulation_support.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

namespace encircle {
namespace {

enum class Path { straight, turning, accelerating, stop_and_go, random_walk, sinusoid };
enum class Shape { rigid, spreading, merging, rotating, jostling };
const char* name_of(Path p) {
  static const char* names[] = {"straight", "turning", "accelerating", "stop-and-go", "random-walk", "sinusoid"};
  return names[static_cast<int>(p)];
}
const char* name_of(Shape s) {
  static const char* names[] = {"rigid", "spreading", "merging", "rotating", "jostling"};
  return names[static_cast<int>(s)];
}

struct Motion {
  Path path;
  Shape shape;
  double speed;         ///< the group's largest speed [m per step]
  double largest_step;  ///< any target's largest step [m]: the group's, the shape's and the jostling together
  Scenario scenario;
};

/// A random group motion of `steps` steps whose targets never step farther than `max_speed` (plus what the shape
/// adds: a spreading group's outer targets move faster than its centre).
Motion random_motion(std::uint64_t seed, std::int64_t steps, double max_speed) {
  std::mt19937_64 rng(seed);
  const auto uniform = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  const auto normal = [&](double s) { return std::normal_distribution<double>(0.0, s)(rng); };
  Motion m;
  m.path = static_cast<Path>(rng() % 6);
  m.shape = static_cast<Shape>(rng() % 5);
  m.speed = uniform(0.0, max_speed);
  const int targets = 2 + static_cast<int>(rng() % 5);
  const double spread = uniform(0.3, 1.5);  // every target starts at least 1 m from the agents
  std::vector<Eigen::Vector2d> offsets;
  for (int j = 0; j < targets; ++j) {
    const double a = uniform(0, 2 * M_PI), d = spread * std::sqrt(uniform(0, 1));
    offsets.emplace_back(d * std::cos(a), d * std::sin(a));
  }
  double heading = uniform(0, 2 * M_PI);
  const double turn = uniform(-0.06, 0.06);        // rad per step
  const double period = uniform(30, 300);          // steps
  const double go = uniform(10, 60), stop = uniform(5, 40);
  const double spin = uniform(-0.03, 0.03);        // the formation's rotation, rad per step
  const double scale_end = m.shape == Shape::spreading ? uniform(1.5, 3.0) : m.shape == Shape::merging ? uniform(0.1, 0.6) : 1.0;
  Eigen::Vector2d group(uniform(-0.5, 0.5), uniform(-0.5, 0.5)), velocity = Eigen::Vector2d::Zero();
  std::vector<Eigen::Vector2d> jostle(targets, Eigen::Vector2d::Zero());

  m.scenario.name = "random motion " + std::to_string(seed);
  m.scenario.steps = steps;
  m.scenario.targets.resize(static_cast<std::size_t>(targets));
  for (auto& t : m.scenario.targets) t.motion.type = MotionSpec::Type::track;
  for (std::int64_t k = 0; k <= steps; ++k) {
    const double kd = static_cast<double>(k), progress = kd / static_cast<double>(steps);
    for (int j = 0; j < targets; ++j) {
      Eigen::Vector2d o = offsets[static_cast<std::size_t>(j)] * (1.0 + (scale_end - 1.0) * progress);
      if (m.shape == Shape::rotating) o = Eigen::Rotation2Dd(spin * kd) * o;
      if (m.shape == Shape::jostling) {
        // Each target wanders about its place in the group, pulled back so the group stays a group.
        auto& w = jostle[static_cast<std::size_t>(j)];
        w = 0.95 * w + Eigen::Vector2d(normal(0.3 * m.speed + 0.005), normal(0.3 * m.speed + 0.005));
        o += w;
      }
      const Eigen::Vector2d p = group + o;
      m.scenario.targets[static_cast<std::size_t>(j)].motion.points.push_back({kd, Vec3(p.x(), p.y(), 0.5)});
    }
    switch (m.path) {
      case Path::straight: velocity = m.speed * Eigen::Vector2d(std::cos(heading), std::sin(heading)); break;
      case Path::turning:
        heading += turn;
        velocity = m.speed * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        break;
      case Path::accelerating:
        heading += 0.3 * turn;
        velocity = m.speed * progress * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        break;
      case Path::stop_and_go: {
        const bool moving = std::fmod(kd, go + stop) < go;
        if (!moving && std::fmod(kd + 1, go + stop) >= go) heading = uniform(0, 2 * M_PI);
        velocity = moving ? Eigen::Vector2d(m.speed * Eigen::Vector2d(std::cos(heading), std::sin(heading)))
                          : Eigen::Vector2d::Zero();
        break;
      }
      case Path::random_walk: {
        velocity = Eigen::Vector2d(normal(m.speed / 1.5), normal(m.speed / 1.5));
        if (velocity.norm() > m.speed) velocity *= m.speed / velocity.norm();
        break;
      }
      case Path::sinusoid:
        velocity = m.speed * std::cos(2 * M_PI * kd / period) * Eigen::Vector2d(std::cos(heading), std::sin(heading));
        break;
    }
    group += velocity;
  }
  m.largest_step = 0.0;
  for (const auto& t : m.scenario.targets)
    for (std::size_t i = 1; i < t.motion.points.size(); ++i)
      m.largest_step = std::max(m.largest_step, (t.motion.points[i].p - t.motion.points[i - 1].p).norm());
  return m;
}

TEST(Safety, NoStepCloserThanBOnTenThousandRandomMotionsUnlessFlagged) {
  // Ten thousand motions, each run with the three estimators and both controllers (60 000 runs); the sanitizer builds
  // run a sample (they are 10-30 times slower, and prove memory, not the rule).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  int motions = 200;  // x 3 estimators x 2 controllers: 404 s under ASan at 400 (CI 2026-12-21)
#else
  int motions = 10'000;
#endif
  const std::int64_t steps = 200;
  struct Tally { std::int64_t steps = 0, under_b = 0, under_b_unflagged = 0, flagged = 0; double least = INFINITY; };
  std::map<std::string, Tally> by_family;
  Tally all;
  for (int seed = 1; seed <= motions; ++seed) {
    const Motion motion = random_motion(static_cast<std::uint64_t>(seed), steps, 0.15);
    for (EstimatorKind e : {EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm})
      for (ControllerKind c : {ControllerKind::paper, ControllerKind::feedforward}) {
        Scenario s = motion.scenario;
        s.gains.estimator = e;
        s.gains.controller = c;
        s.gains.target_max_step = motion.largest_step;  // the targets' speed limit, told (Assumption 1)
        Tally& family = by_family[std::string(name_of(motion.path)) + "/" + name_of(motion.shape)];
        bool flagged_before = false;
        test::run_closed_loop(s, steps, [&](const Frame&, const StepResult& r) {
          for (Tally* t : {&family, &all}) {
            ++t->steps;
            t->least = std::min(t->least, r.clearance);
            if (r.has(kClearanceUnderB)) ++t->under_b;
            if (r.has(kClearanceUnderB) && !flagged_before) ++t->under_b_unflagged;
          }
          if (r.has(kClearanceUnderB) && !flagged_before && all.under_b_unflagged <= 20)
            ADD_FAILURE() << "motion " << seed << " (" << name_of(motion.path) << ", " << name_of(motion.shape)
                          << ", " << motion.speed << " m per step) with " << choice_name(e) << " and "
                          << choice_name(c) << ": step " << r.k << " at " << r.clearance << " m from a target";
          flagged_before = r.has(kClearanceNotAssured);
          if (flagged_before) {
            ++family.flagged;
            ++all.flagged;
          }
        });
      }
  }
  for (const auto& [family, t] : by_family)
    std::printf("%-26s %8lld steps, %5lld under b (%lld unflagged), %5lld flagged, least clearance %.3f m\n",
                family.c_str(), static_cast<long long>(t.steps), static_cast<long long>(t.under_b),
                static_cast<long long>(t.under_b_unflagged), static_cast<long long>(t.flagged), t.least);
  std::printf("all: %lld steps, %lld under b, %lld unflagged, %lld flagged, least %.3f m\n",
              static_cast<long long>(all.steps), static_cast<long long>(all.under_b),
              static_cast<long long>(all.under_b_unflagged), static_cast<long long>(all.flagged), all.least);
  EXPECT_EQ(all.under_b_unflagged, 0);
  // The flag is for what no rule can do, not a way out: on these motions (every target slower than the agents by
  // a factor of ten and more) it is all but never needed. Measured: 3 flagged steps in 8 million.
  EXPECT_LE(all.flagged * 100'000, all.steps);
}

TEST(Safety, TargetsFasterThanTheAgentsAreFlaggedNotClaimed) {
  // Assumption 1 broken: a target runs through the circle at 0.5 m a step, the agents may fly 0.3. Every step
  // closer than b was flagged on the step before, and it did get that close (the flag is not decoration).
  Scenario s = test::paper_scenario_with(R"([
      {"start": [0, 0, 0.5], "motion": {"type": "static"}},
      {"start": [1, 0, 0.5], "motion": {"type": "static"}},
      {"start": [-6, 1.0, 0.5], "motion": {"type": "velocity", "velocity": [5.0, 0, 0]}}])",
                                         R"({"max_step": 0.3, "target_max_step": 0.5})");
  int under_b = 0, flagged = 0;
  bool flagged_before = false;
  test::run_closed_loop(s, 60, [&](const Frame&, const StepResult& r) {
    if (r.has(kClearanceUnderB)) {
      ++under_b;
      EXPECT_TRUE(flagged_before) << "step " << r.k << " at " << r.clearance << " m, not flagged the step before";
    }
    flagged_before = r.has(kClearanceNotAssured);
    flagged += flagged_before;
  });
  std::printf("%d steps under b, %d flagged\n", under_b, flagged);
  EXPECT_GT(under_b, 0);
  EXPECT_GT(flagged, 0);
}

TEST(Safety, BothAgentsStartingOnOneSideGoRoundTheGroupNotThroughIt) {
  // The paper's start: agent 1 at (0, 3) has its point on the far side of the group, and (18) at the speed limit
  // flies it through the targets. Told the targets' speed, the loop steers it round them.
  Scenario s = test::paper_scenario_with(R"([
      {"start": [0, 0.8, 0.5], "motion": {"type": "static"}},
      {"start": [0.3, 1.4, 0.5], "motion": {"type": "static"}},
      {"start": [-0.4, -0.3, 0.5], "motion": {"type": "static"}}])", R"({"target_max_step": 0.05})");
  double least = INFINITY;
  int steered = 0;
  const RunStatistics stats = test::run_closed_loop(s, 200, [&](const Frame&, const StepResult& r) {
    least = std::min(least, r.clearance);
    steered += r.has(kSteeredClear);
    EXPECT_FALSE(r.has(kClearanceNotAssured)) << "step " << r.k;
  });
  EXPECT_GE(least, s.gains.b);
  EXPECT_GT(steered, 0);
  EXPECT_LT(stats.as_error_mean(), 0.1);  // and the encirclement is reached all the same
  // Without the steering, agent 1 passes within 0.3 m of a target at step 1: the same run of (18) alone.
  Simulator sim(s);
  const Frame& f0 = sim.frame();
  const Commands alone = dasc(f0.agents, s.center_estimate, preset_trajectory(3.0, s.gains.rho, 0, f0.agents[0], s.center_estimate),
                              Vec3::Zero(), Vec3::Zero(), s.gains.beta, s.gains.max_step);
  double least_alone = INFINITY;
  for (const Vec3& t : f0.targets_true) least_alone = std::min(least_alone, (f0.agents[0] + alone.u[0] - t).norm());
  std::printf("least clearance %.3f m with %d steered steps; (18) alone %.3f m at step 1\n", least, steered, least_alone);
  EXPECT_LT(least_alone, s.gains.b);
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

TEST(Safety, TheAgentsNeverLeaveTheGeofenceAndTheLoopSaysWhenItBinds) {
  // A group walking out of a 10 m x 12 m room: the circle would carry the agents through the wall at x = 5; the
  // commands stop at it, flagged, and any step closer than b that the wall forces is flagged the step before.
  const std::string targets = R"([
      {"start": [0, 0, 0.5], "motion": {"type": "velocity", "velocity": [0.3, 0, 0]}},
      {"start": [0.5, 0.5, 0.5], "motion": {"type": "velocity", "velocity": [0.3, 0, 0]}}])";
  const auto run = [&](const std::string& gains, double& x_max, int& fenced) {
    x_max = -INFINITY;
    fenced = 0;
    bool flagged_before = false;
    test::run_closed_loop(test::paper_scenario_with(targets, gains), 250, [&](const Frame& f, const StepResult& r) {
      for (const Vec3& x : f.agents_true) x_max = std::max(x_max, x.x());
      for (const Vec3& x : f.agents_true) EXPECT_TRUE(x.y() >= -5 - 1e-9 && x.y() <= 7 + 1e-9) << "step " << r.k;
      if (r.has(kClearanceUnderB)) {
        EXPECT_TRUE(flagged_before) << "step " << r.k << " under b, not flagged";
      }
      flagged_before = r.has(kClearanceNotAssured);
      fenced += r.has(kGeofenced);
    });
  };
  double free_x = 0, fenced_x = 0;
  int free_flags = 0, fence_flags = 0;
  run(R"({"target_max_step": 0.05})", free_x, free_flags);
  run(R"({"target_max_step": 0.05, "geofence_x_min": -5, "geofence_x_max": 5, "geofence_y_min": -5,
          "geofence_y_max": 7})", fenced_x, fence_flags);
  std::printf("farthest x: %.2f m free, %.2f m fenced (%d steps cut at the fence)\n", free_x, fenced_x, fence_flags);
  EXPECT_GT(free_x, 6.0);
  EXPECT_LE(fenced_x, 5.0 + 1e-9);
  EXPECT_EQ(free_flags, 0);
  EXPECT_GT(fence_flags, 0);
}

TEST(Safety, AGeofenceThatHoldsNoRoomIsRefusedByName) {
  Gains g;
  g.geofence_x_min = 3;
  g.geofence_x_max = 3;
  const auto problems = validate(g);
  ASSERT_TRUE(has_errors(problems));
  EXPECT_EQ(problems[0].field, "geofence_x_max");
  EXPECT_NE(problems[0].message.find("geofence_x_min = 3"), std::string::npos) << problems[0].message;
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

TEST(Safety, AgentsOneAboveTheOtherPlaceNoTargetAndClaimNothing) {
  // With both agents over one point of the plane a target's ranges give a circle round it, not two images: the
  // guard cannot keep it clear, and says so, rather than skip it.
  Scenario s = test::scenario_from(R"({"agents": [[0, 3, 0.5], [0, 3, 2.5]], "center_estimate": [0, 0, 0.5],
      "targets": [{"start": [0, 0, 0.5]}], "gains": {"target_max_step": 0.05}})");
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  const StepResult& r = loop.step(sim.frame());
  EXPECT_TRUE(r.has(kClearanceNotAssured));
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

/// The simulator's frames with one target's ranges missing for both agents over the first `steps` steps: a camera
/// that has not found it yet.
class OneTargetUnseenAtFirst final : public LoopPort {
 public:
  OneTargetUnseenAtFirst(const Scenario& s, std::size_t target, std::int64_t steps) : sim_(s), target_(target), steps_(steps) {}
  const Frame& frame() const override {
    out_ = sim_.frame();
    const std::size_t m = out_.target_count();
    if (out_.k < steps_) out_.range_valid[target_] = out_.range_valid[m + target_] = 0;
    return out_;
  }
  void apply(const std::array<Vec3, 2>& u) override { sim_.apply(u); }

 private:
  Simulator sim_;
  std::size_t target_;
  std::int64_t steps_;
  mutable Frame out_;
};

TEST(Safety, ABlindStartKeepsClearOfTheTargetsItHasPlaced) {
  // The paper's start beside a group of three, the third target unseen for 30 steps: no radius requirement (a
  // target has no place), and before this rule nothing was guarded, so (18) flew the agents through the two
  // ranged (0.200 m from one). The guard keeps b from their mirror images all the same (1.130 m), and says it
  // assures nothing while the third has no place.
  Scenario s = test::paper_scenario_with(R"([
      {"start": [0, 0.8, 0.5], "motion": {"type": "static"}},
      {"start": [0.3, 1.4, 0.5], "motion": {"type": "static"}},
      {"start": [-2.4, -1.3, 0.5], "motion": {"type": "static"}}])", R"({"target_max_step": 0.05})");
  OneTargetUnseenAtFirst port(s, 2, 30);
  ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
  double least_placed = INFINITY;
  int blind = 0, steered = 0;
  for (std::int64_t k = 0; k < 200; ++k)
    closed.step(port, [&](const Frame& f, const StepResult& r) {
      for (std::size_t j = 0; j < 2; ++j)
        for (const Vec3& x : f.agents_true) least_placed = std::min(least_placed, (x - f.targets_true[j]).norm());
      if (r.k < 30) {
        blind += r.has(kRadiusHeld);
        steered += r.has(kSteeredClear);
        EXPECT_TRUE(r.has(kClearanceNotAssured)) << "step " << r.k;  // the third target has no place
      }
    });
  std::printf("blind for %d steps, %d steered; least distance to the two targets ranged %.3f m; mean AS %.3f m\n", blind,
              steered, least_placed, closed.statistics().as_error_mean());
  EXPECT_EQ(blind, 30);
  EXPECT_GT(steered, 0);
  EXPECT_GE(least_placed, s.gains.b);
  EXPECT_LT(closed.statistics().as_error_mean(), 0.1);
}

}  // namespace
}  // namespace encircle
