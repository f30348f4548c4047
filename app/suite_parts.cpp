#include "app/suite_parts.h"

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <tuple>

namespace encircle::suite {

namespace fs = std::filesystem;

namespace {

/// printf into a string, for the problems this file reports.
std::string format(const char* f, ...) {
  char buf[1024];
  va_list args;
  va_start(args, f);
  std::vsnprintf(buf, sizeof buf, f, args);
  va_end(args);
  return buf;
}

constexpr const char* kRunColumns =
    "scenario,estimator,controller,seed_index,seed,steps,moving,as_error_mean,as_error_max,center_error_mean,"
    "agent_error_mean,converged_from_step,clearance_min,steps_under_b,radius_changes,ns_per_step,missing_share,range_error_median,"
    "range_error_p95";

std::string format_row(const RunRow& r) {
  char buf[512];
  std::snprintf(buf, sizeof buf, "%s,%s,%s,%d,%llu,%lld,%d,%.9g,%.9g,%.9g,%.9g,%lld,%.9g,%lld,%d,%.1f,%.6g,%.6g,%.6g",
                r.scenario.c_str(), r.estimator.c_str(), r.controller.c_str(), r.seed_index, (unsigned long long)r.seed,
                (long long)r.steps, r.moving ? 1 : 0, r.as_error_mean, r.as_error_max, r.center_error_mean,
                r.agent_error_mean, (long long)r.converged_from_step,
                r.clearance_min, (long long)r.steps_under_b, r.radius_changes, r.ns_per_step, r.missing_share,
                r.range_error_median, r.range_error_p95);
  return buf;
}

/// Parses one row; returns the problem, or "" when fine.
std::string parse_row(const std::string& line, RunRow& r) {
  std::vector<std::string> f;
  std::stringstream ss(line);
  for (std::string cell; std::getline(ss, cell, ',');) f.push_back(cell);
  constexpr std::size_t kFields = 19, kNames = 3;  // scenario, estimator, controller; then numbers
  if (f.size() != kFields)
    return "expected " + std::to_string(kFields) + " comma-separated fields (" + std::string(kRunColumns) + "), got " +
           std::to_string(f.size());
  auto number = [&](std::size_t i, double& out) {
    try {
      std::size_t used = 0;
      out = std::stod(f[i], &used);
      return used == f[i].size() && std::isfinite(out);
    } catch (...) {
      return false;
    }
  };
  double v[kFields - kNames];
  for (std::size_t i = kNames; i < kFields; ++i)
    if (!number(i, v[i - kNames])) return "field " + std::to_string(i + 1) + " '" + f[i] + "' is not a finite number";
  r.scenario = f[0];
  r.estimator = f[1];
  r.controller = f[2];
  EstimatorKind kind;
  if (!parse_choice(r.estimator, kind)) return "unknown estimator '" + r.estimator + "'";
  ControllerKind controller;
  if (!parse_choice(r.controller, controller)) return "unknown controller '" + r.controller + "'";
  r.seed_index = static_cast<int>(v[0]);
  r.seed = static_cast<std::uint64_t>(v[1]);
  r.steps = static_cast<std::int64_t>(v[2]);
  r.moving = v[3] != 0;
  r.as_error_mean = v[4];
  r.as_error_max = v[5];
  r.center_error_mean = v[6];
  r.agent_error_mean = v[7];
  r.converged_from_step = static_cast<std::int64_t>(v[8]);
  r.clearance_min = v[9];
  r.steps_under_b = static_cast<std::int64_t>(v[10]);
  r.radius_changes = static_cast<int>(v[11]);
  r.ns_per_step = v[12];
  r.missing_share = v[13];
  r.range_error_median = v[14];
  r.range_error_p95 = v[15];
  if (v[0] < 0 || v[0] >= kMaxSeeds) return "seed_index out of range";
  return "";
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
  bool seen[5] = {false, false, false, false, false};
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
        std::string unknown;
        if (!parse_choice_list(value, s.estimators, unknown, false)) return std::nullopt;
        seen[2] = !s.estimators.empty();
      } else if (key == "controllers") {
        std::string unknown;
        if (!parse_choice_list(value, s.controllers, unknown, false)) return std::nullopt;
        seen[4] = !s.controllers.empty();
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
  if (!(seen[0] && seen[1] && seen[2] && seen[3] && seen[4])) return std::nullopt;
  return s;
}

}  // namespace

std::string SuiteSpec::fingerprint() const {
  std::string s = "seeds=" + std::to_string(seeds) + " settle=" + std::to_string(settle) + " estimators=";
  for (std::size_t i = 0; i < estimators.size(); ++i) s += (i ? "," : "") + choice_name(estimators[i]);
  s += " controllers=";
  for (std::size_t i = 0; i < controllers.size(); ++i) s += (i ? "," : "") + choice_name(controllers[i]);
  s += " scenarios=";
  for (std::size_t i = 0; i < scenarios.size(); ++i) s += (i ? "," : "") + scenarios[i].name + "@" + scenarios[i].hash;
  return s;
}
std::string fnv1a(const std::string& bytes) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ULL;
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", (unsigned long long)h);
  return buf;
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

std::string part_text(const SuiteSpec& spec, int shard, int shards, const std::vector<RunRow>& rows) {
  std::ostringstream o;
  o << "# encircle suite part " << shard << "/" << shards << "\n# fingerprint " << spec.fingerprint() << "\n";
  for (const auto& sc : spec.scenarios) o << "# scenario " << sc.name << ": " << sc.description << "\n";
  o << kRunColumns << "\n";
  for (const RunRow& r : rows) o << format_row(r) << "\n";
  return o.str();
}

bool join_parts(const std::vector<std::string>& files, SuiteSpec& spec, std::vector<RunRow>& rows, std::string& error) {
  if (files.empty()) {
    error = "no part files";
    return false;
  }
  std::vector<Part> parts;
  for (const auto& f : files) {
    auto p = read_part(f, error);
    if (!p) return false;
    parts.push_back(std::move(*p));
  }
  const Part& first = parts.front();
  std::set<int> shards;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (parts[i].fingerprint != first.fingerprint || parts[i].shards != first.shards) {
      error = format("%s belongs to a different suite than %s (scenario files, seeds, estimators, controllers, "
                     "settling or shard count differ)", files[i].c_str(), files[0].c_str());
      return false;
    }
    if (!shards.insert(parts[i].shard).second) {
      error = format("shard %d/%d is given twice (%s)", parts[i].shard, first.shards, files[i].c_str());
      return false;
    }
  }
  std::string missing;
  for (int s = 1; s <= first.shards; ++s)
    if (!shards.count(s)) missing += (missing.empty() ? "" : ", ") + std::to_string(s);
  if (!missing.empty()) {
    error = format("shard%s %s of %d missing", missing.find(',') == std::string::npos ? "" : "s",
                 missing.c_str(), first.shards);
    return false;
  }
  const auto parsed = spec_from_fingerprint(first.fingerprint, first.descriptions);
  if (!parsed) {
    error = format("%s: the fingerprint line is malformed", files[0].c_str());
    return false;
  }
  rows.clear();
  std::set<std::tuple<std::string, std::string, std::string, int>> seen;
  for (std::size_t i = 0; i < parts.size(); ++i)
    for (const RunRow& r : parts[i].rows) {
      if (!seen.insert({r.scenario, r.estimator, r.controller, r.seed_index}).second) {
        error = format("%s: run %s/%s/%s/seed %d appears twice", files[i].c_str(), r.scenario.c_str(),
                       r.estimator.c_str(), r.controller.c_str(), r.seed_index);
        return false;
      }
      rows.push_back(r);
    }
  if (rows.size() != parsed->run_count()) {
    error = format("the parts hold %zu runs; the suite has %zu (a part is incomplete)",
                 rows.size(), parsed->run_count());
    return false;
  }
  spec = *parsed;
  return true;
}


}  // namespace encircle::suite
