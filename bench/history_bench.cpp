// What a `history` answer costs the server (docs/protocol.md): 10^5 steps of a live run, held in memory, written as
// its parts of 5,000 steps with every series; and the same steps read from a log for a replay. Baseline in the
// same run: serialising the same rows with nlohmann-json as one would without the hand-written columns. Bytes on
// the wire are reported as counters.
#include "core/closed_loop.h"
#include "replay/log_format.h"
#include "replay/log_reader.h"
#include "replay/log_writer.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"
#include "server/protocol.h"
#include "server/replay_run.h"
#include "server/step_history.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>

namespace encircle {
namespace {

constexpr std::size_t kSteps = 100'000;

Scenario bench_scenario() {
  Scenario s = load_scenario(std::string(ENCIRCLE_SOURCE_DIR) + "/scenarios/paper.json");
  s.steps = static_cast<std::int64_t>(kSteps);
  return s;
}

/// 10^5 steps of the paper's scenario, as a run keeps them.
const std::vector<StepRow>& rows() {
  static const std::vector<StepRow> all = [] {
    const Scenario s = bench_scenario();
    Simulator sim(s, s.noise.seed);
    ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
    std::vector<StepRow> out;
    out.reserve(kSteps);
    for (std::size_t k = 0; k < kSteps; ++k)
      closed.step(sim, [&](const Frame& f, const StepResult& r) { out.push_back(step_row(f, r)); });
    return out;
  }();
  return all;
}

/// Writes the 10^5 steps as the parts of one answer with every series (each part compressed too, as the dashboard
/// asks with "compression": "deflate"); the bytes sent.
std::size_t whole_answer(bool deflate) {
  const auto& all = rows();
  std::vector<StepRow> part;
  std::size_t bytes = 0;
  for (std::size_t i = 0; i < all.size(); i += protocol::kHistoryRowsPerMessage) {
    part.assign(all.begin() + i, all.begin() + std::min(all.size(), i + protocol::kHistoryRowsPerMessage));
    std::string text = protocol::history(1, 1, part, protocol::kSeriesAll, i + part.size() == all.size());
    if (deflate) text = protocol::deflate_raw(text);
    bytes += text.size();
    benchmark::DoNotOptimize(text.data());
  }
  return bytes;
}

void BM_HistoryLive(benchmark::State& state) {
  rows();
  std::size_t bytes = 0;
  for (auto _ : state) bytes = whole_answer(false);
  state.counters["MB_on_the_wire"] = bytes / 1e6;
}
BENCHMARK(BM_HistoryLive)->Unit(benchmark::kMillisecond);

void BM_HistoryLiveDeflated(benchmark::State& state) {
  rows();
  std::size_t bytes = 0;
  for (auto _ : state) bytes = whole_answer(true);
  state.counters["MB_on_the_wire"] = bytes / 1e6;
}
BENCHMARK(BM_HistoryLiveDeflated)->Unit(benchmark::kMillisecond);

void BM_HistoryLiveNlohmannBaseline(benchmark::State& state) {
  // The same parts and series built as nlohmann-json trees (floats and nulls alike), then dumped.
  const auto& all = rows();
  std::size_t bytes = 0;
  auto value = [](float x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  for (auto _ : state) {
    bytes = 0;
    for (std::size_t i = 0; i < all.size(); i += protocol::kHistoryRowsPerMessage) {
      nlohmann::json k = nlohmann::json::array(), t = k, e = k, e1 = k, e2 = k, r = k, req = k, c = k, es = k, d = k, f = k;
      for (std::size_t j = i; j < std::min(all.size(), i + protocol::kHistoryRowsPerMessage); ++j) {
        const StepRow& row = all[j];
        k.push_back(row.k); t.push_back(row.t); e.push_back(value(row.as_error_norm));
        e1.push_back(value(row.agent_error_norms[0])); e2.push_back(value(row.agent_error_norms[1]));
        r.push_back(value(row.radius)); req.push_back(value(row.radius_requirement)); c.push_back(value(row.clearance));
        es.push_back(value(row.center_error_norm)); d.push_back(value(row.estimate_difference)); f.push_back(row.flags);
      }
      const nlohmann::json message = {{"type", "history"}, {"id", 1}, {"run", 1}, {"done", false}, {"k", k},
        {"series", {{"t", t}, {"as_error_norm", e}, {"agent_error_norms", {e1, e2}}, {"radius", r},
                    {"radius_requirement", req}, {"clearance", c}, {"center_error_norm", es},
                    {"estimate_difference", d}, {"flags", f}}}};
      const std::string text = message.dump();
      bytes += text.size();
      benchmark::DoNotOptimize(text.data());
    }
  }
  state.counters["MB_on_the_wire"] = bytes / 1e6;
}
BENCHMARK(BM_HistoryLiveNlohmannBaseline)->Unit(benchmark::kMillisecond);

/// A log of 10^4 frames of the paper's scenario, written once for the replay benchmarks.
std::shared_ptr<const LogReader> replay_log() {
  static const std::shared_ptr<const LogReader> log = []() -> std::shared_ptr<const LogReader> {
    const auto path = std::filesystem::temp_directory_path() / "encircle_history_bench.jsonl";
    std::filesystem::remove(path);
    Scenario s = bench_scenario();
    s.steps = 10'000;
    Simulator sim(s, s.noise.seed);
    ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
    LogWriter w;
    if (!w.open(path)) return nullptr;
    bool ok = w.write(log_format::header(log_format::simulation_header(s, s.noise.seed, "paper.json")));
    for (int k = 0; k < 10'000 && ok; ++k)
      closed.step(sim, [&](const Frame& f, const StepResult& r) { ok = w.write(log_format::frame(f, r, {})); });
    if (!ok || !w.flush()) return nullptr;
    auto reader = std::make_shared<const LogReader>(path);
    std::filesystem::remove(path);  // the reader holds it open
    return reader;
  }();
  return log;
}

std::size_t whole_history(const ReplayRun& run, std::vector<StepRow>& out) {
  out.clear();
  std::optional<std::int64_t> next = 0;
  while (next) next = run.history(*next, 1'000'000, protocol::kHistoryRowsPerMessage, Run::Clock::time_point::max(), out);
  return out.size();
}

/// A replay's first history: 10^4 frames decoded from the log (the cost grows with the frames).
void BM_HistoryReplay10kFirst(benchmark::State& state) {
  const auto log = replay_log();
  if (!log) return state.SkipWithError("cannot write the log");
  std::vector<StepRow> out;
  for (auto _ : state) {
    ReplayRun run(log, Pace{false, 1.0});
    benchmark::DoNotOptimize(whole_history(run, out));
  }
  state.counters["frames"] = static_cast<double>(out.size());
}
BENCHMARK(BM_HistoryReplay10kFirst)->Unit(benchmark::kMillisecond);

/// The same run asked again (a seek, a reconnect, a second page): the rows decoded the first time.
void BM_HistoryReplay10kAgain(benchmark::State& state) {
  const auto log = replay_log();
  if (!log) return state.SkipWithError("cannot write the log");
  std::vector<StepRow> out;
  ReplayRun run(log, Pace{false, 1.0});
  whole_history(run, out);
  for (auto _ : state) benchmark::DoNotOptimize(whole_history(run, out));
  state.counters["frames"] = static_cast<double>(out.size());
}
BENCHMARK(BM_HistoryReplay10kAgain)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace encircle

BENCHMARK_MAIN();
