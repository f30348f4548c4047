#include "app/suite_command.h"

#include "app/cli_args.h"
#include "app/suite_parts.h"
#include "app/suite_report.h"
#include "core/closed_loop.h"
#include "json/json_read.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <thread>
#include <unistd.h>

namespace encircle {

namespace {

namespace fs = std::filesystem;

using namespace suite;

constexpr std::size_t kMaxScenarios = 10'000;

RunRow run_one(const Scenario& s, const std::string& name, EstimatorKind estimator, ControllerKind controller,
               int seed_index, std::int64_t settle) {
  Gains g = s.gains;
  g.estimator = estimator;
  g.controller = controller;
  RunRow row;
  row.scenario = name;
  row.estimator = choice_name(estimator);
  row.controller = choice_name(controller);
  row.seed_index = seed_index;
  row.seed = s.noise.seed + static_cast<std::uint64_t>(seed_index);
  Simulator sim(s, row.seed);
  ClosedLoop closed(g, {s.center_estimate, s.target_weights()}, settle);
  RangeStatistics ranges;
  std::optional<Vec3> center_start;
  // The time of a whole closed-loop step (the simulator's world included) over the steps: the table's ns/step.
  const auto t0 = std::chrono::steady_clock::now();
  for (std::int64_t k = 0; k < s.steps; ++k)
    closed.step(sim, [&](const Frame& f, const StepResult&) {
      // Moving: the true centre travels more than a centimetre from where it started.
      if (!center_start) center_start = f.center_true;
      if ((f.center_true - *center_start).norm() > 0.01) row.moving = true;
      ranges.add(f);
    });
  const std::chrono::nanoseconds in_loop = std::chrono::steady_clock::now() - t0;
  const RunStatistics& stats = closed.statistics();
  const EncirclementLoop& loop = closed.loop();
  row.steps = stats.steps;
  row.as_error_mean = stats.as_error_mean();
  row.as_error_max = stats.as_error_max;
  row.center_error_mean = stats.center_error_mean();
  row.agent_error_mean = stats.agent_error_mean();
  row.converged_from_step = stats.first_converged_step;
  row.clearance_min = std::isfinite(stats.clearance_min_settled) ? stats.clearance_min_settled : 0.0;
  row.steps_under_b = stats.steps_under_b;
  row.radius_changes = loop.radius_changes();
  row.ns_per_step = stats.steps ? static_cast<double>(in_loop.count()) / stats.steps : 0.0;
  row.missing_share = ranges.missing_share();
  const double median = ranges.relative_error_quantile(0.5), p95 = ranges.relative_error_quantile(0.95);
  row.range_error_median = std::isfinite(median) ? median : 0.0;
  row.range_error_p95 = std::isfinite(p95) ? p95 : 0.0;
  return row;
}



int merge(const std::vector<std::string>& args) {
  std::vector<std::string> files;
  std::string out;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--out") {
      if (i + 1 >= args.size()) {
        std::fprintf(stderr, "encircle suite merge: --out needs a value\n");
        return 2;
      }
      out = args[++i];
    } else if (args[i].rfind("--", 0) == 0) {
      std::fprintf(stderr, "encircle suite merge: unknown option '%s'\n", args[i].c_str());
      return 2;
    } else {
      files.push_back(args[i]);
    }
  }
  if (files.empty() || out.empty()) {
    std::fprintf(stderr, "encircle suite merge: usage: encircle suite merge PART... --out FILE.md\n");
    return 2;
  }
  SuiteSpec spec;
  std::vector<RunRow> rows;
  std::string error;
  if (!join_parts(files, spec, rows, error)) {
    std::fprintf(stderr, "encircle suite merge: %s\n", error.c_str());
    return 1;
  }
  return write_tables(out, spec, rows, "encircle suite merge") ? 0 : 1;
}

// ---- running ----

struct SuiteOptions {
  fs::path scenarios = "scenarios/suite";
  fs::path out;
  int seeds = 20;
  int threads = 0;
  std::int64_t settle = 50;
  int shard = 0, shards = 0;
  std::vector<EstimatorKind> estimators{EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm};
  std::vector<ControllerKind> controllers{ControllerKind::paper, ControllerKind::feedforward};
};

std::optional<SuiteOptions> parse(const std::vector<std::string>& args) {
  SuiteOptions o;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (i + 1 >= args.size()) {
      std::fprintf(stderr, "encircle suite: %s\n", a.rfind("--", 0) == 0 ? (a + " needs a value").c_str()
                                                                         : ("unexpected '" + a + "'").c_str());
      return std::nullopt;
    }
    const std::string v = args[++i];
    std::int64_t n = 0;
    if (a == "--scenarios") {
      o.scenarios = v;
    } else if (a == "--out") {
      o.out = v;
    } else if (a == "--seeds") {
      if (!parse_integer(v, 1, kMaxSeeds, n)) {
        std::fprintf(stderr, "encircle suite: --seeds '%s' is not an integer in 1..%d\n", v.c_str(), kMaxSeeds);
        return std::nullopt;
      }
      o.seeds = static_cast<int>(n);
    } else if (a == "--threads") {
      if (!parse_integer(v, 1, 1024, n)) {
        std::fprintf(stderr, "encircle suite: --threads '%s' is not an integer in 1..1024\n", v.c_str());
        return std::nullopt;
      }
      o.threads = static_cast<int>(n);
    } else if (a == "--settle") {
      if (!parse_integer(v, 0, kMaxSteps, n)) {
        std::fprintf(stderr, "encircle suite: --settle '%s' is not a non-negative integer\n", v.c_str());
        return std::nullopt;
      }
      o.settle = n;
    } else if (a == "--shard") {
      if (std::sscanf(v.c_str(), "%d/%d", &o.shard, &o.shards) != 2 || o.shards < 1 || o.shards > 100000 ||
          o.shard < 1 || o.shard > o.shards || v.find_first_not_of("0123456789/") != std::string::npos) {
        std::fprintf(stderr, "encircle suite: --shard '%s' is not I/N with 1 <= I <= N\n", v.c_str());
        return std::nullopt;
      }
    } else if (a == "--estimators" || a == "--controllers") {
      std::string unknown;
      const bool estimators = a == "--estimators";
      const bool known = estimators ? parse_choice_list(v, o.estimators, unknown, true)
                                    : parse_choice_list(v, o.controllers, unknown, true);
      if (!known) {
        std::fprintf(stderr, "encircle suite: unknown %s '%s' (known: %s)\n", estimators ? "estimator" : "controller",
                     unknown.c_str(), (estimators ? choice_list(EstimatorKind{}) : choice_list(ControllerKind{})).c_str());
        return std::nullopt;
      }
      if (estimators ? o.estimators.empty() : o.controllers.empty()) {
        std::fprintf(stderr, "encircle suite: %s needs at least one name\n", a.c_str());
        return std::nullopt;
      }
    } else {
      std::fprintf(stderr, "encircle suite: unknown option '%s' (see encircle suite --help)\n", a.c_str());
      return std::nullopt;
    }
  }
  if (o.out.empty()) {
    std::fprintf(stderr, "encircle suite: --out FILE is required (see encircle suite --help)\n");
    return std::nullopt;
  }
  return o;
}

void show_progress(std::size_t done, std::size_t total, double seconds) {
  constexpr int kWidth = 30;
  const int filled = total ? static_cast<int>(kWidth * done / total) : kWidth;
  const double left = done ? seconds * (total - done) / done : 0.0;
  std::fprintf(stderr, "\r[%.*s%*s] %zu/%zu runs  %.0f s left   ", filled, "##############################",
               kWidth - filled, "", done, total, left);
}

}  // namespace

void print_suite_help(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle suite [--scenarios DIR] [--seeds N] [--estimators LIST] [--controllers LIST]\n"
               "                      [--threads N] [--settle K] [--shard I/N] --out FILE\n"
               "       encircle suite merge PART... --out FILE.md\n"
               "Runs every scenario (*.json) of DIR for every estimator, controller and N seeds (seed = the scenario's\n"
               "noise.seed + 0..N-1) and writes the comparison table FILE (markdown) and FILE's .csv beside it.\n"
               "  --scenarios DIR    default scenarios/suite\n"
               "  --seeds N          default 20\n"
               "  --estimators LIST  comma-separated, default paper,kalman,imm\n"
               "  --controllers LIST comma-separated, default paper,feedforward\n"
               "  --threads N        parallel runs, default: every core\n"
               "  --settle K         errors count from step K on (default 50)\n"
               "  --shard I/N        run only every N-th run from the I-th and write FILE as a part (CSV);\n"
               "                     join the parts with `encircle suite merge`\n");
}

int suite_command(const std::vector<std::string>& args) {
  for (const auto& a : args)
    if (a == "--help" || a == "-h") {
      print_suite_help(stdout);
      return 0;
    }
  if (!args.empty() && args[0] == "merge") return merge({args.begin() + 1, args.end()});
  const auto opt = parse(args);
  if (!opt) return 2;

  std::vector<fs::path> files;
  std::error_code ec;
  for (fs::directory_iterator it(opt->scenarios, ec), end; !ec && it != end; it.increment(ec))
    if (it->path().extension() == ".json" && it->is_regular_file()) files.push_back(it->path());
  if (ec) {
    std::fprintf(stderr, "encircle suite: cannot list %s (%s)\n", opt->scenarios.c_str(), ec.message().c_str());
    return 1;
  }
  if (files.empty() || files.size() > kMaxScenarios) {
    std::fprintf(stderr, "encircle suite: %s holds %zu scenario files (*.json); expected 1..%zu\n",
                 opt->scenarios.c_str(), files.size(), kMaxScenarios);
    return 1;
  }
  std::sort(files.begin(), files.end());

  SuiteSpec spec;
  spec.seeds = opt->seeds;
  spec.settle = opt->settle;
  spec.estimators = opt->estimators;
  spec.controllers = opt->controllers;
  std::vector<Scenario> scenarios;
  for (const auto& f : files) {
    try {
      scenarios.push_back(load_scenario(f));
    } catch (const json_read::Error& e) {
      std::fprintf(stderr, "encircle suite: %s\n", e.what());
      return 1;
    }
    std::string name = f.stem().string(), description = scenarios.back().description;
    if (name.find_first_of(",@ \t") != std::string::npos) {
      std::fprintf(stderr, "encircle suite: %s: a suite scenario's file name may not hold ',', '@' or blanks\n", f.c_str());
      return 1;
    }
    std::replace(description.begin(), description.end(), '\n', ' ');
    spec.scenarios.push_back({name, description, fnv1a(scenarios.back().document.dump())});
  }

  struct Job {
    std::size_t scenario;
    EstimatorKind estimator;
    ControllerKind controller;
    int seed_index;
  };
  std::vector<Job> jobs;
  std::size_t index = 0;
  for (std::size_t s = 0; s < scenarios.size(); ++s)
    for (EstimatorKind e : spec.estimators)
      for (ControllerKind c : spec.controllers)
        for (int seed = 0; seed < spec.seeds; ++seed, ++index)
          if (opt->shards == 0 || static_cast<int>(index % opt->shards) == opt->shard - 1) jobs.push_back({s, e, c, seed});

  std::vector<RunRow> rows(jobs.size());
  std::atomic<std::size_t> next{0}, done{0};
  const int threads = std::max(1, std::min<int>(opt->threads > 0 ? opt->threads : std::thread::hardware_concurrency(),
                                                static_cast<int>(std::max<std::size_t>(1, jobs.size()))));
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t)
    workers.emplace_back([&] {
      for (std::size_t i; (i = next.fetch_add(1)) < jobs.size();) {
        const Job& j = jobs[i];
        rows[i] = run_one(scenarios[j.scenario], spec.scenarios[j.scenario].name, j.estimator, j.controller, j.seed_index,
                          spec.settle);
        done.fetch_add(1);
      }
    });
  const bool terminal = isatty(STDERR_FILENO);
  const auto start = std::chrono::steady_clock::now();
  while (terminal && done.load() < jobs.size()) {
    show_progress(done.load(), jobs.size(), std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  for (auto& w : workers) w.join();
  if (terminal) std::fprintf(stderr, "\r%80s\r", "");

  if (opt->shards) {
    std::string error;
    if (!write_file_atomically(opt->out, part_text(spec, opt->shard, opt->shards, rows), error)) {
      std::fprintf(stderr, "encircle suite: %s\n", error.c_str());
      return 1;
    }
    std::fprintf(stderr, "encircle suite: wrote part %d/%d (%zu of %zu runs) to %s\n", opt->shard, opt->shards,
                 rows.size(), spec.run_count(), opt->out.c_str());
    return 0;
  }
  return write_tables(opt->out, spec, rows, "encircle suite --seeds " + std::to_string(spec.seeds)) ? 0 : 1;
}

}  // namespace encircle
