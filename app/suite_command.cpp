#include "app/suite_command.h"

#include "core/closed_loop.h"
#include "json/json_read.h"
#include "sensors/scenario.h"
#include "sensors/simulator.h"
#include "app/cli_args.h"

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

constexpr int kMaxSeeds = 100'000;
constexpr std::size_t kMaxScenarios = 10'000;
constexpr std::uintmax_t kMaxPartBytes = 256u << 20;
// Two AS errors closer than this are a tie: a millimetre is below the noise of any range sensor in scope.
constexpr double kTieMetres = 1e-3;

/// One run's figures: one CSV row of a part file.
struct RunRow {
  std::string scenario;
  std::string estimator;
  int seed_index = 0;
  std::uint64_t seed = 0;
  std::int64_t steps = 0;
  bool moving = false;  ///< the true centre moved more than 1 cm from its start during the run
  double as_error_mean = 0, as_error_max = 0, center_error_mean = 0;
  std::int64_t converged_from_step = -1;  ///< first step from which |e| < 0.5 held to the end; -1: never
  double clearance_min = 0;               ///< after settling
  std::int64_t steps_under_b = 0;         ///< after settling
  int radius_changes = 0;
  double ns_per_step = 0;
};

constexpr const char* kRunColumns =
    "scenario,estimator,seed_index,seed,steps,moving,as_error_mean,as_error_max,center_error_mean,"
    "converged_from_step,clearance_min,steps_under_b,radius_changes,ns_per_step";

std::string format_row(const RunRow& r) {
  char buf[512];
  std::snprintf(buf, sizeof buf, "%s,%s,%d,%llu,%lld,%d,%.9g,%.9g,%.9g,%lld,%.9g,%lld,%d,%.1f", r.scenario.c_str(),
                r.estimator.c_str(), r.seed_index, (unsigned long long)r.seed, (long long)r.steps, r.moving ? 1 : 0,
                r.as_error_mean, r.as_error_max, r.center_error_mean, (long long)r.converged_from_step,
                r.clearance_min, (long long)r.steps_under_b, r.radius_changes, r.ns_per_step);
  return buf;
}

/// Parses one row; returns the problem, or "" when fine.
std::string parse_row(const std::string& line, RunRow& r) {
  std::vector<std::string> f;
  std::stringstream ss(line);
  for (std::string cell; std::getline(ss, cell, ',');) f.push_back(cell);
  if (f.size() != 14) return "expected 14 comma-separated fields (" + std::string(kRunColumns) + "), got " + std::to_string(f.size());
  auto number = [&](std::size_t i, double& out) {
    try {
      std::size_t used = 0;
      out = std::stod(f[i], &used);
      return used == f[i].size() && std::isfinite(out);
    } catch (...) {
      return false;
    }
  };
  double v[12];
  for (std::size_t i = 2; i < 14; ++i)
    if (!number(i, v[i - 2])) return "field " + std::to_string(i + 1) + " '" + f[i] + "' is not a finite number";
  r.scenario = f[0];
  r.estimator = f[1];
  EstimatorKind kind;
  if (!parse_choice(r.estimator, kind)) return "unknown estimator '" + r.estimator + "'";
  r.seed_index = static_cast<int>(v[0]);
  r.seed = static_cast<std::uint64_t>(v[1]);
  r.steps = static_cast<std::int64_t>(v[2]);
  r.moving = v[3] != 0;
  r.as_error_mean = v[4];
  r.as_error_max = v[5];
  r.center_error_mean = v[6];
  r.converged_from_step = static_cast<std::int64_t>(v[7]);
  r.clearance_min = v[8];
  r.steps_under_b = static_cast<std::int64_t>(v[9]);
  r.radius_changes = static_cast<int>(v[10]);
  r.ns_per_step = v[11];
  if (v[0] < 0 || v[0] >= kMaxSeeds) return "seed_index out of range";
  return "";
}

/// What a suite is: the same fingerprint in every part means the parts can be joined.
struct SuiteSpec {
  int seeds = 20;
  std::int64_t settle = 50;
  std::vector<EstimatorKind> estimators{EstimatorKind::paper, EstimatorKind::kalman};
  struct Entry {
    std::string name, description, hash;
  };
  std::vector<Entry> scenarios;

  std::size_t run_count() const { return scenarios.size() * estimators.size() * seeds; }
  std::string fingerprint() const {
    std::string s = "seeds=" + std::to_string(seeds) + " settle=" + std::to_string(settle) + " estimators=";
    for (std::size_t i = 0; i < estimators.size(); ++i) s += (i ? "," : "") + choice_name(estimators[i]);
    s += " scenarios=";
    for (std::size_t i = 0; i < scenarios.size(); ++i) s += (i ? "," : "") + scenarios[i].name + "@" + scenarios[i].hash;
    return s;
  }
};

std::string fnv1a(const std::string& bytes) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ULL;
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", (unsigned long long)h);
  return buf;
}

RunRow run_one(const Scenario& s, const std::string& name, EstimatorKind estimator, int seed_index,
               std::int64_t settle) {
  Gains g = s.gains;
  g.estimator = estimator;
  RunRow row;
  row.scenario = name;
  row.estimator = choice_name(estimator);
  row.seed_index = seed_index;
  row.seed = s.noise.seed + static_cast<std::uint64_t>(seed_index);
  Simulator sim(s, row.seed);
  ClosedLoop closed(g, {s.center_estimate, s.target_weights()}, settle);
  std::optional<Vec3> center_start;
  // The time of a whole closed-loop step (the simulator's world included) over the steps: the table's ns/step.
  const auto t0 = std::chrono::steady_clock::now();
  for (std::int64_t k = 0; k < s.steps; ++k)
    closed.step(sim, [&](const Frame& f, const StepResult&) {
      // Moving: the true centre travels more than a centimetre from where it started.
      if (!center_start) center_start = f.center_true;
      if ((f.center_true - *center_start).norm() > 0.01) row.moving = true;
    });
  const std::chrono::nanoseconds in_loop = std::chrono::steady_clock::now() - t0;
  const RunStatistics& stats = closed.statistics();
  const EncirclementLoop& loop = closed.loop();
  row.steps = stats.steps;
  row.as_error_mean = stats.as_error_mean();
  row.as_error_max = stats.as_error_max;
  row.center_error_mean = stats.center_error_mean();
  row.converged_from_step = stats.first_converged_step;
  row.clearance_min = std::isfinite(stats.clearance_min_settled) ? stats.clearance_min_settled : 0.0;
  row.steps_under_b = stats.steps_under_b;
  row.radius_changes = loop.radius_changes();
  row.ns_per_step = stats.steps ? static_cast<double>(in_loop.count()) / stats.steps : 0.0;
  return row;
}

bool write_file_atomically(const fs::path& path, const std::string& text, std::string& error) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      error = "cannot write " + tmp.string();
      return false;
    }
    out << text;
    out.flush();
    if (!out) {
      error = "writing " + tmp.string() + " failed";
      return false;
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    error = "cannot move " + tmp.string() + " to " + path.string() + " (" + ec.message() + ")";
    return false;
  }
  return true;
}

// ---- the table ----

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// Figures of one scenario and estimator over its seeds.
struct Aggregate {
  std::size_t runs = 0;
  bool moving = false;
  double as_error_mean = 0, as_error_max = 0, center_error_mean = 0;
  double converged_median = -1;
  std::size_t never_converged = 0;
  double clearance_min = INFINITY;
  std::int64_t steps_under_b = 0;
  double radius_changes_mean = 0;
  double ns_per_step_median = 0;
};

Aggregate aggregate(const std::vector<const RunRow*>& rows) {
  Aggregate a;
  std::vector<double> converged, ns;
  for (const RunRow* r : rows) {
    ++a.runs;
    a.moving = a.moving || r->moving;
    a.as_error_mean += r->as_error_mean;
    a.as_error_max = std::max(a.as_error_max, r->as_error_max);
    a.center_error_mean += r->center_error_mean;
    if (r->converged_from_step >= 0)
      converged.push_back(static_cast<double>(r->converged_from_step));
    else
      ++a.never_converged;
    a.clearance_min = std::min(a.clearance_min, r->clearance_min);
    a.steps_under_b += r->steps_under_b;
    a.radius_changes_mean += r->radius_changes;
    ns.push_back(r->ns_per_step);
  }
  if (a.runs) {
    a.as_error_mean /= a.runs;
    a.center_error_mean /= a.runs;
    a.radius_changes_mean /= a.runs;
  }
  if (!converged.empty()) a.converged_median = median(converged);
  a.ns_per_step_median = median(ns);
  return a;
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string metres(double v) { return v < 1e-3 ? fmt("%.1e", v) : fmt("%.3f", v); }

struct Tables {
  std::string markdown, csv;
};

Tables make_tables(const SuiteSpec& spec, const std::vector<RunRow>& rows, const std::string& how_made) {
  std::map<std::pair<std::string, std::string>, std::vector<const RunRow*>> groups;
  for (const RunRow& r : rows) groups[{r.scenario, r.estimator}].push_back(&r);
  auto agg_of = [&](const std::string& scenario, EstimatorKind e) -> std::optional<Aggregate> {
    auto it = groups.find({scenario, choice_name(e)});
    if (it == groups.end()) return std::nullopt;
    return aggregate(it->second);
  };

  std::ostringstream md, csv;
  md << "# Results: the paper's estimator against the improved one\n\n"
     << "Generated by `" << how_made << "`; do not edit by hand. " << spec.seeds << " seed"
     << (spec.seeds == 1 ? "" : "s") << " per scenario and estimator, errors counted from step " << spec.settle
     << " on (after settling). The same figures as CSV: `" << "results.csv` beside this file.\n\n"
     << "Columns: mean and max AS error |x_1 + x_2 - 2C| after settling (mean over seeds of each run's mean; max "
        "over every run); mean centre error |C - C_hat|; the median step from which the AS error stayed below 0.5 "
        "m to the end (\"never\" counts runs where it did not); the least true distance from an agent to a target "
        "after settling; the steps after settling closer than b; radius changes per run; the loop's time per step "
        "(median over runs, measured around each step while the suite ran in parallel).\n\n"
     << "| scenario | estimator | mean AS [m] | max AS [m] | mean centre err [m] | converged from step | least "
        "clearance [m] | steps < b | radius changes | ns/step |\n"
     << "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  csv << "scenario,estimator,runs,moving,as_error_mean,as_error_max,center_error_mean,converged_median,"
         "never_converged,clearance_min,steps_under_b,radius_changes_mean,ns_per_step_median\n";
  for (const auto& sc : spec.scenarios)
    for (EstimatorKind e : spec.estimators) {
      const auto a = agg_of(sc.name, e);
      if (!a) continue;
      std::string conv = a->converged_median < 0 ? "never" : fmt("%.0f", a->converged_median);
      if (a->never_converged && a->converged_median >= 0) conv += " (" + std::to_string(a->never_converged) + " never)";
      md << "| " << sc.name << " | " << choice_name(e) << " | " << metres(a->as_error_mean) << " | "
         << metres(a->as_error_max) << " | " << metres(a->center_error_mean) << " | " << conv << " | "
         << fmt("%.3f", a->clearance_min) << " | " << a->steps_under_b << " | " << fmt("%.1f", a->radius_changes_mean)
         << " | " << fmt("%.0f", a->ns_per_step_median) << " |\n";
      csv << sc.name << "," << choice_name(e) << "," << a->runs << "," << (a->moving ? 1 : 0) << ","
          << fmt("%.9g", a->as_error_mean) << "," << fmt("%.9g", a->as_error_max) << ","
          << fmt("%.9g", a->center_error_mean) << "," << fmt("%.1f", a->converged_median) << "," << a->never_converged
          << "," << fmt("%.9g", a->clearance_min) << "," << a->steps_under_b << ","
          << fmt("%.3f", a->radius_changes_mean) << "," << fmt("%.1f", a->ns_per_step_median) << "\n";
    }

  // Each estimator beyond the paper's against the paper's, scenario by scenario.
  const bool has_paper = std::find(spec.estimators.begin(), spec.estimators.end(), EstimatorKind::paper) != spec.estimators.end();
  for (EstimatorKind e : spec.estimators) {
    if (e == EstimatorKind::paper || !has_paper) continue;
    const std::string name = choice_name(e);
    md << "\n## " << name << " against paper\n\n"
       << "Ratio of mean AS errors (" << name << " / paper). A difference under " << kTieMetres * 1e3
       << " mm is a tie.\n\n| scenario | moving centre | paper [m] | " << name << " [m] | ratio | verdict |\n"
       << "|---|---|---:|---:|---:|---|\n";
    double sum_paper = 0, sum_new = 0;
    std::vector<std::string> worse, above_third;
    for (const auto& sc : spec.scenarios) {
      const auto p = agg_of(sc.name, EstimatorKind::paper), n = agg_of(sc.name, e);
      if (!p || !n) continue;
      const double ratio = p->as_error_mean > 0 ? n->as_error_mean / p->as_error_mean : 1.0;
      std::string verdict;
      if (std::fabs(n->as_error_mean - p->as_error_mean) < kTieMetres) {
        verdict = "tie";
      } else if (ratio > 1.1) {
        verdict = "worse";
        worse.push_back(sc.name);
      } else {
        verdict = ratio <= 1.0 / 3.0 ? "better, at most a third" : ratio < 1.0 ? "better" : "within 10 %";
      }
      if (p->moving) {
        sum_paper += p->as_error_mean;
        sum_new += n->as_error_mean;
        if (ratio > 1.0 / 3.0 && verdict != "tie") above_third.push_back(sc.name);
      }
      md << "| " << sc.name << " | " << (p->moving ? "yes" : "no") << " | " << metres(p->as_error_mean) << " | "
         << metres(n->as_error_mean) << " | " << fmt("%.3f", ratio) << " | " << verdict << " |\n";
    }
    auto list = [](const std::vector<std::string>& v) {
      std::string s;
      for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
      return s.empty() ? std::string("none") : s;
    };
    md << "\n- Moving-centre scenarios together: mean AS error " << name << " / paper = "
       << fmt("%.3f", sum_paper > 0 ? sum_new / sum_paper : 0.0) << " (goal: at most 0.333).\n"
       << "- Moving-centre scenarios where " << name << " is above a third of the paper's: " << list(above_third) << ".\n"
       << "- Scenarios where " << name << " is worse than the paper's by more than 10 % (and 1 mm): " << list(worse)
       << ".\n";
  }

  md << "\n## Safety\n\nSteps after settling with an agent closer than b to a target (true distances), over every "
        "run:\n\n";
  for (EstimatorKind e : spec.estimators) {
    std::int64_t under = 0;
    double least = INFINITY;
    std::string where;
    for (const auto& sc : spec.scenarios)
      if (const auto a = agg_of(sc.name, e)) {
        under += a->steps_under_b;
        least = std::min(least, a->clearance_min);
        if (a->steps_under_b) where += (where.empty() ? "" : ", ") + sc.name;
      }
    md << "- " << choice_name(e) << ": " << under << " steps" << (where.empty() ? "" : " (in " + where + ")")
       << "; least clearance " << fmt("%.3f", least) << " m.\n";
  }

  md << "\n## The paper's own figures\n\n"
        "The paper gives its results as plots only. For its numerical simulation (the initial conditions and gains "
        "of `static`, `drift` and the other synthetic scenarios here; its targets' motion is not stated) the AS error stays below 0.5 m (its "
        "figure \"The AS error in the whole simulation process\"); with the targets' displacements known the "
        "centre estimation error reaches about 1e-14; for the 3-D case (`3d`) the estimator and controller "
        "\"still work well\". The flight experiment (Tello drones, ranges from SLAM poses at about 7 Hz) gives no "
        "numbers either.\n\n"
        "## Scenarios\n\n";
  for (const auto& sc : spec.scenarios) md << "- `" << sc.name << "`: " << sc.description << "\n";
  md << "\n## Regenerating, and spreading a sweep over machines\n\n"
        "One machine, every core: `build/encircle suite --seeds 20 --out docs/results.md` (the CSV is written "
        "beside it). `--shard I/N` runs every N-th run starting at the I-th and writes a part file; `encircle suite "
        "merge PART... --out FILE.md` checks that the parts come from the same suite (scenario files, seeds, "
        "estimators, settling) and that every shard is there once, then writes the table.\n\n"
        "A Slurm job array of 16:\n\n"
        "```sh\n"
        "#SBATCH --array=1-16\n"
        "build/encircle suite --seeds 200 --shard ${SLURM_ARRAY_TASK_ID}/16 --out parts/part-${SLURM_ARRAY_TASK_ID}.csv\n"
        "# when the array is done:\n"
        "build/encircle suite merge parts/part-*.csv --out docs/results.md\n"
        "```\n\n"
        "GNU parallel over ssh (each host has the repository and a build at the same path):\n\n"
        "```sh\n"
        "parallel -S host1,host2,host3 --wd /path/to/encircle \\\n"
        "  'build/encircle suite --seeds 200 --shard {}/12 --out parts/part-{}.csv' ::: $(seq 1 12)\n"
        "# copy parts/ back from the hosts (or use a shared file system), then:\n"
        "build/encircle suite merge parts/part-*.csv --out docs/results.md\n"
        "```\n";
  return {md.str(), csv.str()};
}

bool write_tables(const fs::path& out, const SuiteSpec& spec, const std::vector<RunRow>& rows,
                  const std::string& how_made) {
  const Tables t = make_tables(spec, rows, how_made);
  fs::path csv = out;
  csv.replace_extension(".csv");
  std::string error;
  if (!write_file_atomically(out, t.markdown, error) || !write_file_atomically(csv, t.csv, error)) {
    std::fprintf(stderr, "encircle suite: %s\n", error.c_str());
    return false;
  }
  std::fprintf(stderr, "encircle suite: wrote %s and %s (%zu runs)\n", out.c_str(), csv.c_str(), rows.size());
  return true;
}

// ---- part files ----

std::string part_text(const SuiteSpec& spec, int shard, int shards, const std::vector<RunRow>& rows) {
  std::ostringstream o;
  o << "# encircle suite part " << shard << "/" << shards << "\n# fingerprint " << spec.fingerprint() << "\n";
  for (const auto& sc : spec.scenarios) o << "# scenario " << sc.name << ": " << sc.description << "\n";
  o << kRunColumns << "\n";
  for (const RunRow& r : rows) o << format_row(r) << "\n";
  return o.str();
}

struct Part {
  int shard = 0, shards = 0;
  std::string fingerprint;
  std::map<std::string, std::string> descriptions;
  std::vector<RunRow> rows;
};

/// Reads a part file; the error names the file and line.
std::optional<Part> read_part(const fs::path& file, std::string& error) {
  const std::string name = file.string();
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (ec) {
    error = name + ": cannot read (" + ec.message() + ")";
    return std::nullopt;
  }
  if (size > kMaxPartBytes) {
    error = name + ": " + std::to_string(size) + " bytes; the limit for a part is " + std::to_string(kMaxPartBytes);
    return std::nullopt;
  }
  std::ifstream in(file, std::ios::binary);
  Part p;
  std::string line;
  int n = 0;
  bool columns = false;
  while (std::getline(in, line)) {
    ++n;
    auto fail = [&](const std::string& what) {
      error = name + ":" + std::to_string(n) + ": " + what;
      return std::nullopt;
    };
    if (n == 1) {
      if (std::sscanf(line.c_str(), "# encircle suite part %d/%d", &p.shard, &p.shards) != 2 || p.shards < 1 ||
          p.shard < 1 || p.shard > p.shards)
        return fail("not a suite part: expected '# encircle suite part I/N' with 1 <= I <= N");
    } else if (line.rfind("# fingerprint ", 0) == 0) {
      p.fingerprint = line.substr(14);
    } else if (line.rfind("# scenario ", 0) == 0) {
      const auto colon = line.find(": ", 11);
      if (colon == std::string::npos) return fail("expected '# scenario NAME: description'");
      p.descriptions[line.substr(11, colon - 11)] = line.substr(colon + 2);
    } else if (!columns) {
      if (line != kRunColumns) return fail("expected the column line '" + std::string(kRunColumns) + "'");
      columns = true;
    } else {
      RunRow r;
      const std::string problem = parse_row(line, r);
      if (!problem.empty()) return fail(problem);
      p.rows.push_back(r);
    }
  }
  if (p.fingerprint.empty()) {
    error = name + ": no '# fingerprint' line";
    return std::nullopt;
  }
  if (!columns) {
    error = name + ": no column line; the part is truncated";
    return std::nullopt;
  }
  return p;
}

/// Rebuilds the suite's description from a fingerprint line (the inverse of SuiteSpec::fingerprint).
std::optional<SuiteSpec> spec_from_fingerprint(const std::string& fp, const std::map<std::string, std::string>& desc) {
  SuiteSpec s;
  std::istringstream in(fp);
  std::string item;
  bool seen[4] = {false, false, false, false};
  while (in >> item) {
    const auto eq = item.find('=');
    if (eq == std::string::npos) return std::nullopt;
    const std::string key = item.substr(0, eq), value = item.substr(eq + 1);
    try {
      if (key == "seeds") {
        s.seeds = std::stoi(value);
        seen[0] = s.seeds >= 1 && s.seeds <= kMaxSeeds;
      } else if (key == "settle") {
        s.settle = std::stoll(value);
        seen[1] = true;
      } else if (key == "estimators") {
        s.estimators.clear();
        std::stringstream ss(value);
        for (std::string e; std::getline(ss, e, ',');) {
          EstimatorKind k;
          if (!parse_choice(e, k)) return std::nullopt;
          s.estimators.push_back(k);
        }
        seen[2] = !s.estimators.empty();
      } else if (key == "scenarios") {
        std::stringstream ss(value);
        for (std::string e; std::getline(ss, e, ',');) {
          const auto at = e.rfind('@');
          if (at == std::string::npos) return std::nullopt;
          const std::string name = e.substr(0, at);
          const auto d = desc.find(name);
          s.scenarios.push_back({name, d == desc.end() ? "" : d->second, e.substr(at + 1)});
        }
        seen[3] = !s.scenarios.empty();
      }
    } catch (...) {
      return std::nullopt;
    }
  }
  if (!(seen[0] && seen[1] && seen[2] && seen[3])) return std::nullopt;
  return s;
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
  std::vector<Part> parts;
  for (const auto& f : files) {
    std::string error;
    auto p = read_part(f, error);
    if (!p) {
      std::fprintf(stderr, "encircle suite merge: %s\n", error.c_str());
      return 1;
    }
    parts.push_back(std::move(*p));
  }
  const Part& first = parts.front();
  std::set<int> shards;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (parts[i].fingerprint != first.fingerprint || parts[i].shards != first.shards) {
      std::fprintf(stderr, "encircle suite merge: %s belongs to a different suite than %s (scenario files, seeds, "
                   "estimators, settling or shard count differ)\n", files[i].c_str(), files[0].c_str());
      return 1;
    }
    if (!shards.insert(parts[i].shard).second) {
      std::fprintf(stderr, "encircle suite merge: shard %d/%d is given twice (%s)\n", parts[i].shard, first.shards,
                   files[i].c_str());
      return 1;
    }
  }
  std::string missing;
  for (int s = 1; s <= first.shards; ++s)
    if (!shards.count(s)) missing += (missing.empty() ? "" : ", ") + std::to_string(s);
  if (!missing.empty()) {
    std::fprintf(stderr, "encircle suite merge: shard%s %s of %d missing\n", missing.find(',') == std::string::npos ? "" : "s",
                 missing.c_str(), first.shards);
    return 1;
  }
  const auto spec = spec_from_fingerprint(first.fingerprint, first.descriptions);
  if (!spec) {
    std::fprintf(stderr, "encircle suite merge: %s: the fingerprint line is malformed\n", files[0].c_str());
    return 1;
  }
  std::vector<RunRow> rows;
  std::set<std::tuple<std::string, std::string, int>> seen;
  for (std::size_t i = 0; i < parts.size(); ++i)
    for (const RunRow& r : parts[i].rows) {
      if (!seen.insert({r.scenario, r.estimator, r.seed_index}).second) {
        std::fprintf(stderr, "encircle suite merge: %s: run %s/%s/seed %d appears twice\n", files[i].c_str(),
                     r.scenario.c_str(), r.estimator.c_str(), r.seed_index);
        return 1;
      }
      rows.push_back(r);
    }
  if (rows.size() != spec->run_count()) {
    std::fprintf(stderr, "encircle suite merge: the parts hold %zu runs; the suite has %zu (a part is incomplete)\n",
                 rows.size(), spec->run_count());
    return 1;
  }
  return write_tables(out, *spec, rows, "encircle suite merge") ? 0 : 1;
}

// ---- running ----

struct SuiteOptions {
  fs::path scenarios = "scenarios/suite";
  fs::path out;
  int seeds = 20;
  int threads = 0;
  std::int64_t settle = 50;
  int shard = 0, shards = 0;
  std::vector<EstimatorKind> estimators{EstimatorKind::paper, EstimatorKind::kalman};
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
    } else if (a == "--estimators") {
      o.estimators.clear();
      std::stringstream ss(v);
      for (std::string e; std::getline(ss, e, ',');) {
        EstimatorKind k;
        if (!parse_choice(e, k)) {
          std::fprintf(stderr, "encircle suite: unknown estimator '%s' (known: paper, kalman)\n", e.c_str());
          return std::nullopt;
        }
        if (std::find(o.estimators.begin(), o.estimators.end(), k) == o.estimators.end()) o.estimators.push_back(k);
      }
      if (o.estimators.empty()) {
        std::fprintf(stderr, "encircle suite: --estimators needs at least one name\n");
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
               "usage: encircle suite [--scenarios DIR] [--seeds N] [--estimators LIST] [--threads N]\n"
               "                      [--settle K] [--shard I/N] --out FILE\n"
               "       encircle suite merge PART... --out FILE.md\n"
               "Runs every scenario (*.json) of DIR for every estimator and N seeds (seed = the scenario's\n"
               "noise.seed + 0..N-1) and writes the comparison table FILE (markdown) and FILE's .csv beside it.\n"
               "  --scenarios DIR    default scenarios/suite\n"
               "  --seeds N          default 20\n"
               "  --estimators LIST  comma-separated, default paper,kalman\n"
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
    int seed_index;
  };
  std::vector<Job> jobs;
  std::size_t index = 0;
  for (std::size_t s = 0; s < scenarios.size(); ++s)
    for (EstimatorKind e : spec.estimators)
      for (int seed = 0; seed < spec.seeds; ++seed, ++index)
        if (opt->shards == 0 || static_cast<int>(index % opt->shards) == opt->shard - 1) jobs.push_back({s, e, seed});

  std::vector<RunRow> rows(jobs.size());
  std::atomic<std::size_t> next{0}, done{0};
  const int threads = std::max(1, std::min<int>(opt->threads > 0 ? opt->threads : std::thread::hardware_concurrency(),
                                                static_cast<int>(std::max<std::size_t>(1, jobs.size()))));
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t)
    workers.emplace_back([&] {
      for (std::size_t i; (i = next.fetch_add(1)) < jobs.size();) {
        const Job& j = jobs[i];
        rows[i] = run_one(scenarios[j.scenario], spec.scenarios[j.scenario].name, j.estimator, j.seed_index, spec.settle);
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
