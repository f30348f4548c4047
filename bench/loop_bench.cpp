// One closed-loop step (estimator + radius + controller + simulated world) at several target counts, beside
// the simulated world alone as the baseline measured in the same run. Allocations are counted per step.
#include "core/center_estimator.h"
#include "core/encirclement_loop.h"
#include "core/target_images.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"

#include <benchmark/benchmark.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

namespace {
std::atomic<std::size_t> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
// g++ 12 cannot see that these frees pair with the malloc in operator new above.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace encircle {
namespace {

/// M targets spread over a 4 m disc around (2, 0), moving smoothly (sinusoids), as in the paper's set-up.
Scenario scenario_with(int m) {
  Scenario s;
  s.agents = {Vec3(0, 3, 0.5), Vec3(0, 6, 0.5)};
  s.center_estimate = Vec3(0, 0, 0.5);
  for (int j = 0; j < m; ++j) {
    TargetSpec t;
    const double a = 2.399963 * j, r = 2.0 * std::sqrt((j + 0.5) / m);  // sunflower layout
    t.start = Vec3(2 + r * std::cos(a), r * std::sin(a), 0.5);
    t.motion.type = MotionSpec::Type::sinusoid;
    t.motion.amplitude = Vec3(0.2, 0.1, 0.0);
    t.motion.period = 20.0 + j % 7;
    s.targets.push_back(t);
  }
  return s;
}

void BM_LoopStep(benchmark::State& state) {
  const Scenario s = scenario_with(static_cast<int>(state.range(0)));
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  for (int k = 0; k < 200; ++k) sim.apply(loop.step(sim.frame()).commands);  // past the start transient
  const std::size_t before = g_allocations.load();
  for (auto _ : state) {
    const StepResult r = loop.step(sim.frame());
    sim.apply(r.commands);
    benchmark::DoNotOptimize(r.center_estimate.data());
  }
  state.counters["allocs_per_step"] =
      benchmark::Counter(double(g_allocations.load() - before) / double(state.iterations()));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_LoopStep)->Arg(3)->Arg(10)->Arg(100)->Arg(1000);

void BM_WorldOnly(benchmark::State& state) {  // baseline: the simulator with the commands of a recorded step
  const Scenario s = scenario_with(static_cast<int>(state.range(0)));
  Simulator sim(s);
  const std::array<Vec3, 2> u = {Vec3(0.01, 0.02, 0), Vec3(-0.01, -0.02, 0)};
  for (auto _ : state) {
    sim.apply(u);
    benchmark::DoNotOptimize(sim.frame().ranges.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_WorldOnly)->Arg(3)->Arg(10)->Arg(100)->Arg(1000);

void BM_LoopOnly(benchmark::State& state) {  // the estimate-control step alone, on a fixed recorded frame
  Scenario s = scenario_with(static_cast<int>(state.range(0)));
  // One frame over and over is what a frozen sensor looks like: with the freeze screen on, every range would be
  // missing after 3 repeats and this would time the cheaper predict-only step.
  s.gains.frozen_range_steps = 0;
  Simulator sim(s);
  EncirclementLoop loop(s.gains, {s.center_estimate, s.target_weights()});
  for (int k = 0; k < 200; ++k) sim.apply(loop.step(sim.frame()).commands);
  const Frame f = sim.frame();
  for (auto _ : state) {
    const StepResult r = loop.step(f);
    benchmark::DoNotOptimize(r.center_estimate.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_LoopOnly)->Arg(3)->Arg(10)->Arg(100)->Arg(1000);

// One estimator step alone, each estimator on the same measurements (a centre moving on a circle, p12 turning as
// the agents' line does): the Kalman filter is the baseline of the IMM, measured in the same run.
void BM_EstimatorStep(benchmark::State& state) {
  Gains g;
  g.estimator = static_cast<EstimatorKind>(state.range(0));
  state.SetLabel(choice_name(g.estimator));
  const auto estimator = make_estimator(g, Vec3(0, 0, 0.5), Vec3::Zero());
  std::int64_t k = 0;
  const std::size_t before = g_allocations.load();
  for (auto _ : state) {
    const double th = 0.13 * static_cast<double>(k), phase = 0.01 * static_cast<double>(k++);
    const Vec3 p12(4 * std::cos(th), 4 * std::sin(th), 0), c(2 + std::cos(phase), std::sin(phase), 0.5);
    benchmark::DoNotOptimize(estimator->step(p12, p12.dot(c), true).center.data());
  }
  state.counters["allocs_per_step"] =
      benchmark::Counter(double(g_allocations.load() - before) / double(state.iterations()));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EstimatorStep)->DenseRange(0, static_cast<int>(choice_names(EstimatorKind{}).size()) - 1);

// The centre across the agents' line alone (core/target_images.h): every target's two images, resolved, on the
// same layout as BM_LoopStep, with the agents opposite about the centre and their line turning 0.13 rad a step.
// BM_LoopStep/M, which includes it, is its baseline in the same run.
void BM_TargetImagesStep(benchmark::State& state) {
  const Scenario s = scenario_with(static_cast<int>(state.range(0)));
  const std::size_t m = s.targets.size();
  TargetImages images(m);
  std::vector<double> l1(m), l2(m), variance(m, 1e-4);
  const std::vector<std::uint8_t> ranged(m, 1);
  std::int64_t k = 0;
  for (auto _ : state) {
    const double th = 0.13 * static_cast<double>(k++);
    const Vec3 c(2, 0, 0.5), u(2.5 * std::cos(th), 2.5 * std::sin(th), 0);
    const Vec3 x1 = c - u, x2 = c + u;
    for (std::size_t j = 0; j < m; ++j) {
      l1[j] = (x1 - s.targets[j].start).norm();
      l2[j] = (x2 - s.targets[j].start).norm();
    }
    benchmark::DoNotOptimize(images.step(x1, x2, 0.5, l1, l2, ranged, variance).value.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_TargetImagesStep)->Arg(3)->Arg(10)->Arg(100)->Arg(1000);

}  // namespace
}  // namespace encircle

BENCHMARK_MAIN();
