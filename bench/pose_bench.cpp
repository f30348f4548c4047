// Pose-stream ingestion (issue 4's target: at least 10^5 poses per second): parse one JSON line and store it in
// its body's track, beside the JSON parse alone of the same line as the baseline measured in the same run.
#include "sensors/pose_stream.h"

#include <benchmark/benchmark.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

namespace {

std::vector<std::string> lines(int n) {
  std::vector<std::string> out;
  char buf[160];
  for (int i = 0; i < n; ++i) {
    const double t = 100.0 + 0.005 * i;
    std::snprintf(buf, sizeof buf, R"({"body": "%s", "t": %.3f, "p": [%.6f, %.6f, 0.95]})",
                  i % 3 == 0 ? "agent1" : i % 3 == 1 ? "agent2" : "target1", t, 0.1 * i, -0.05 * i);
    out.emplace_back(buf);
  }
  return out;
}

void JsonParseOnly(benchmark::State& state) {  // the baseline: what any JSON reader pays per line
  const auto input = lines(30000);
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(nlohmann::json::parse(input[i], nullptr, false));
    i = (i + 1) % input.size();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(JsonParseOnly);

void PoseIngest(benchmark::State& state) {
  const auto input = lines(30000);
  auto source = std::make_unique<encircle::PoseStreamSource>(encircle::PoseStreamConfig{});
  std::size_t i = 0;
  for (auto _ : state) {
    source->ingest(input[i]);
    if (++i == input.size()) {
      // The same times again would be duplicates: start a fresh stream, outside the timing.
      state.PauseTiming();
      source = std::make_unique<encircle::PoseStreamSource>(encircle::PoseStreamConfig{});
      i = 0;
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(PoseIngest);

}  // namespace

BENCHMARK_MAIN();
