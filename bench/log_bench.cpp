// Opening (indexing) and seeking a log of 10^6 frames, beside the time to read the same file's bytes once
// (the floor any indexer pays) as the baseline; the same as an MCAP log; and its export to MCAP beside reading
// every frame of it. The log and its MCAP are written once into the system's temp folder.
#include "core/closed_loop.h"
#include "replay/mcap_log.h"
#include "replay/log_reader.h"
#include "replay/log_writer.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <random>
#include <unistd.h>

namespace encircle {
namespace {

std::size_t frames_wanted() {
  const char* v = std::getenv("ENCIRCLE_BENCH_FRAMES");
  return v ? std::strtoull(v, nullptr, 10) : 1'000'000;
}

const std::filesystem::path& big_log() {
  static const std::filesystem::path path = [] {
    const std::size_t n = frames_wanted();
    const auto p = std::filesystem::temp_directory_path() / ("encircle_bench_" + std::to_string(n) + ".jsonl");
    if (std::filesystem::exists(p)) return p;
    const auto partial = p.string() + ".partial";
    std::filesystem::remove(partial);
    Scenario s;
    s.agents = {Vec3(0, 3, 0.5), Vec3(0, 6, 0.5)};
    s.center_estimate = Vec3(0, 0, 0.5);
    for (int j = 0; j < 3; ++j) {
      TargetSpec t;
      t.start = Vec3(1 + j, 0, 0.5);
      t.motion.type = MotionSpec::Type::sinusoid;
      t.motion.amplitude = Vec3(0.3, 0.2, 0);
      t.motion.period = 20 + j;
      s.targets.push_back(t);
    }
    LogWriter w;
    if (!w.open(partial)) std::abort();
    log_format::Header h;
    h.gains = s.gains;
    h.targets = 3;
    h.setup = {s.center_estimate, s.target_weights()};
    if (!w.write(log_format::header(h))) std::abort();
    Simulator sim(s);
    ClosedLoop closed(s.gains, h.setup);
    for (std::size_t k = 0; k < n; ++k)
      closed.step(sim, [&](const Frame& f, const StepResult& r) {
        if (!w.write(log_format::frame(f, r, {}))) std::abort();
      });
    w.close();
    std::filesystem::rename(partial, p);
    return p;
  }();
  return path;
}

/// The same log as an MCAP log (export, zstd), written once beside it.
const std::filesystem::path& big_mcap() {
  static const std::filesystem::path path = [] {
    const auto p = std::filesystem::path(big_log()).replace_extension(".mcap");
    if (std::filesystem::exists(p)) return p;
    const auto partial = std::filesystem::path(p.string() + ".partial.mcap");
    std::filesystem::remove(partial);
    export_log(LogReader(big_log()), partial, mcap::Compression::zstd);
    std::filesystem::rename(partial, p);
    return p;
  }();
  return path;
}

void BM_ReadBytesOnce(benchmark::State& state) {  // baseline: every byte of the file read once
  const auto& path = big_log();
  std::vector<char> block(4u << 20);
  for (auto _ : state) {
    const int fd = ::open(path.c_str(), O_RDONLY);
    std::size_t total = 0;
    for (ssize_t n; (n = ::read(fd, block.data(), block.size())) > 0;) total += n;
    ::close(fd);
    benchmark::DoNotOptimize(total);
  }
  state.counters["bytes"] = static_cast<double>(std::filesystem::file_size(path));
}
BENCHMARK(BM_ReadBytesOnce)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_OpenAndIndex(benchmark::State& state) {
  const auto& path = big_log();
  for (auto _ : state) {
    LogReader r(path);
    benchmark::DoNotOptimize(r.frame_count());
  }
  state.counters["frames"] = static_cast<double>(LogReader(path).frame_count());
}
BENCHMARK(BM_OpenAndIndex)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_OpenAndIndexMcap(benchmark::State& state) {  // the same log in MCAP: every chunk decompressed once
  const auto& path = big_mcap();
  for (auto _ : state) {
    LogReader r(path);
    benchmark::DoNotOptimize(r.frame_count());
  }
  state.counters["bytes"] = static_cast<double>(std::filesystem::file_size(path));
}
BENCHMARK(BM_OpenAndIndexMcap)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_SeekRandomFrame(benchmark::State& state) {  // read and decode one frame anywhere in the log
  const LogReader r(state.range(0) ? big_mcap() : big_log());
  std::mt19937_64 rng(1);
  log_format::Record rec;
  for (auto _ : state) {
    r.read(rng() % r.frame_count(), rec);
    benchmark::DoNotOptimize(rec.result.radius);
  }
}
// 0: JSON lines; 1: MCAP (a random frame is in another chunk: one chunk decompressed per read).
BENCHMARK(BM_SeekRandomFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_ReadEveryFrame(benchmark::State& state) {  // the baseline of an export: every frame read and decoded
  const LogReader r(big_log());
  log_format::Record rec;
  for (auto _ : state)
    for (std::size_t i = 0; i < r.frame_count(); ++i) {
      r.read(i, rec);
      benchmark::DoNotOptimize(rec.result.radius);
    }
  state.counters["frames"] = static_cast<double>(r.frame_count());
}
BENCHMARK(BM_ReadEveryFrame)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_ExportMcap(benchmark::State& state) {  // `encircle export LOG --mcap OUT` (zstd): the read, and the topics
  const LogReader r(big_log());
  const auto out = std::filesystem::temp_directory_path() / "encircle_bench_export.mcap";
  std::uint64_t bytes = 0;
  for (auto _ : state) {
    std::filesystem::remove(out);
    benchmark::DoNotOptimize(export_log(r, out, mcap::Compression::zstd));
    bytes = std::filesystem::file_size(out);
  }
  std::filesystem::remove(out);
  state.counters["mcap_bytes"] = static_cast<double>(bytes);
}
BENCHMARK(BM_ExportMcap)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace encircle

BENCHMARK_MAIN();
