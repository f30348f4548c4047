#include "app/suite_report.h"

#include "results_template.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <sstream>
#include <tuple>

namespace encircle::suite {

namespace fs = std::filesystem;

namespace {

// Two AS errors closer than this are a tie: a millimetre is below the noise of any range sensor in scope.
constexpr double kTieMetres = 1e-3;

/// The template with every {{name}} replaced by its text.
std::string fill(std::string text, const std::vector<std::pair<std::string, std::string>>& values) {
  for (const auto& [name, value] : values) {
    const std::string key = "{{" + name + "}}";
    for (std::size_t at = text.find(key); at != std::string::npos; at = text.find(key, at + value.size()))
      text.replace(at, key.size(), value);
  }
  return text;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// Figures of one scenario, estimator and controller over its seeds.
struct Aggregate {
  std::size_t runs = 0;
  bool moving = false;
  double as_error_mean = 0, as_error_max = 0, center_error_mean = 0, agent_error_mean = 0;
  double converged_median = -1;
  std::size_t never_converged = 0;
  double clearance_min = INFINITY;
  std::int64_t steps_under_b = 0;
  double radius_changes_mean = 0;
  double ns_per_step_median = 0;
  double missing_share_mean = 0, range_error_median = 0, range_error_p95 = 0;  ///< the last two: medians over runs
};

Aggregate aggregate(const std::vector<const RunRow*>& rows) {
  Aggregate a;
  std::vector<double> converged, ns, range_median, range_p95;
  for (const RunRow* r : rows) {
    ++a.runs;
    a.moving = a.moving || r->moving;
    a.as_error_mean += r->as_error_mean;
    a.as_error_max = std::max(a.as_error_max, r->as_error_max);
    a.center_error_mean += r->center_error_mean;
    a.agent_error_mean += r->agent_error_mean;
    if (r->converged_from_step >= 0)
      converged.push_back(static_cast<double>(r->converged_from_step));
    else
      ++a.never_converged;
    a.clearance_min = std::min(a.clearance_min, r->clearance_min);
    a.steps_under_b += r->steps_under_b;
    a.radius_changes_mean += r->radius_changes;
    ns.push_back(r->ns_per_step);
    a.missing_share_mean += r->missing_share;
    range_median.push_back(r->range_error_median);
    range_p95.push_back(r->range_error_p95);
  }
  if (a.runs) {
    a.as_error_mean /= a.runs;
    a.center_error_mean /= a.runs;
    a.agent_error_mean /= a.runs;
    a.radius_changes_mean /= a.runs;
    a.missing_share_mean /= a.runs;
    a.range_error_median = median(range_median);
    a.range_error_p95 = median(range_p95);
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

}  // namespace

Tables make_tables(const SuiteSpec& spec, const std::vector<RunRow>& rows, const std::string& how_made) {
  std::map<std::tuple<std::string, std::string, std::string>, std::vector<const RunRow*>> groups;
  for (const RunRow& r : rows) groups[{r.scenario, r.estimator, r.controller}].push_back(&r);
  auto agg_of = [&](const std::string& scenario, EstimatorKind e, ControllerKind c) -> std::optional<Aggregate> {
    auto it = groups.find({scenario, choice_name(e), choice_name(c)});
    if (it == groups.end()) return std::nullopt;
    return aggregate(it->second);
  };
  // The estimators are compared under one controller: the paper's when it ran, else the first.
  const bool has_paper_controller =
      std::find(spec.controllers.begin(), spec.controllers.end(), ControllerKind::paper) != spec.controllers.end();
  const ControllerKind base_controller =
      has_paper_controller || spec.controllers.empty() ? ControllerKind::paper : spec.controllers.front();

  std::ostringstream rows_md, csv;
  rows_md << "| scenario | estimator | controller | mean AS [m] | max AS [m] | mean centre err [m] | mean \\|e_i\\| [m] | "
             "converged from step | least clearance [m] | steps < b | radius changes | missing ranges | range err median | "
             "range err 95 % | ns/step |\n"
          << "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  csv << "scenario,estimator,controller,runs,moving,as_error_mean,as_error_max,center_error_mean,agent_error_mean,"
         "converged_median,never_converged,clearance_min,steps_under_b,radius_changes_mean,ns_per_step_median,"
         "missing_share_mean,range_error_median,range_error_p95\n";
  for (const auto& sc : spec.scenarios)
    for (EstimatorKind e : spec.estimators)
      for (ControllerKind c : spec.controllers) {
        const auto a = agg_of(sc.name, e, c);
        if (!a) continue;
        std::string conv = a->converged_median < 0 ? "never" : fmt("%.0f", a->converged_median);
        if (a->never_converged && a->converged_median >= 0) conv += " (" + std::to_string(a->never_converged) + " never)";
        rows_md << "| " << sc.name << " | " << choice_name(e) << " | " << choice_name(c) << " | " << metres(a->as_error_mean)
                << " | " << metres(a->as_error_max) << " | " << metres(a->center_error_mean) << " | "
                << metres(a->agent_error_mean) << " | " << conv << " | " << fmt("%.3f", a->clearance_min) << " | "
                << a->steps_under_b << " | " << fmt("%.1f", a->radius_changes_mean) << " | "
                << fmt("%.1f %%", 100 * a->missing_share_mean) << " | " << fmt("%.2f %%", 100 * a->range_error_median)
                << " | " << fmt("%.2f %%", 100 * a->range_error_p95) << " | " << fmt("%.0f", a->ns_per_step_median) << " |\n";
        csv << sc.name << "," << choice_name(e) << "," << choice_name(c) << "," << a->runs << "," << (a->moving ? 1 : 0)
            << "," << fmt("%.9g", a->as_error_mean) << "," << fmt("%.9g", a->as_error_max) << ","
            << fmt("%.9g", a->center_error_mean) << "," << fmt("%.9g", a->agent_error_mean) << ","
            << fmt("%.1f", a->converged_median) << "," << a->never_converged << "," << fmt("%.9g", a->clearance_min)
            << "," << a->steps_under_b << "," << fmt("%.3f", a->radius_changes_mean) << ","
            << fmt("%.1f", a->ns_per_step_median) << "," << fmt("%.6g", a->missing_share_mean) << ","
            << fmt("%.6g", a->range_error_median) << "," << fmt("%.6g", a->range_error_p95) << "\n";
      }

  // Each estimator beyond the paper's against the paper's, scenario by scenario.
  std::ostringstream comparisons;
  const bool has_paper = std::find(spec.estimators.begin(), spec.estimators.end(), EstimatorKind::paper) != spec.estimators.end();
  for (EstimatorKind e : spec.estimators) {
    if (e == EstimatorKind::paper || !has_paper) continue;
    const std::string name = choice_name(e);
    if (comparisons.tellp() > 0) comparisons << "\n";
    comparisons << "## " << name << " against paper\n\n"
       << "Ratio of mean AS errors (" << name << " / paper), both with the " << choice_name(base_controller)
       << " controller. A difference under " << kTieMetres * 1e3
       << " mm is a tie.\n\n| scenario | moving centre | paper [m] | " << name << " [m] | ratio | verdict |\n"
       << "|---|---|---:|---:|---:|---|\n";
    double sum_paper = 0, sum_new = 0;
    std::vector<std::string> worse, above_third;
    for (const auto& sc : spec.scenarios) {
      const auto p = agg_of(sc.name, EstimatorKind::paper, base_controller), n = agg_of(sc.name, e, base_controller);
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
      comparisons << "| " << sc.name << " | " << (p->moving ? "yes" : "no") << " | " << metres(p->as_error_mean) << " | "
         << metres(n->as_error_mean) << " | " << fmt("%.3f", ratio) << " | " << verdict << " |\n";
    }
    auto list = [](const std::vector<std::string>& v) {
      std::string s;
      for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
      return s.empty() ? std::string("none") : s;
    };
    comparisons << "\n- Moving-centre scenarios together: mean AS error " << name << " / paper = "
       << fmt("%.3f", sum_paper > 0 ? sum_new / sum_paper : 0.0) << " (goal: at most 0.333).\n"
       << "- Moving-centre scenarios where " << name << " is above a third of the paper's: " << list(above_third) << ".\n"
       << "- Scenarios where " << name << " is worse than the paper's by more than 10 % (and 1 mm): " << list(worse)
       << ".\n";
  }

  // Each controller beyond the paper's against (18), estimator by estimator: how far the agents are from their
  // points, and what that does to the AS error.
  for (ControllerKind c : spec.controllers) {
    if (c == ControllerKind::paper || !has_paper_controller) continue;
    const std::string name = choice_name(c);
    if (comparisons.tellp() > 0) comparisons << "\n";
    comparisons << "## the " << name << " controller against the paper's (18)\n\n"
       << "Mean |e_i| = (|e_1| + |e_2|) / 2, how far the agents are from their points on the circle, and the mean AS "
          "error, each with (18) and with " << name << ". The runs start Upsilon at the paper's phase, and an AS ratio "
          "away from 1 is as much where the agents met the group's turns as what steered them: averaged over 128 start "
          "phases the feedforward costs no AS error (docs/decisions.md, \"Where on the circle\").\n\n"
       << "| scenario | estimator | \\|e_i\\| (18) [m] | \\|e_i\\| " << name << " [m] | AS (18) [m] | AS " << name
       << " [m] | AS ratio |\n|---|---|---:|---:|---:|---:|---:|\n";
    double worst_ratio = 0;
    std::string worst;
    for (const auto& sc : spec.scenarios)
      for (EstimatorKind e : spec.estimators) {
        const auto p = agg_of(sc.name, e, ControllerKind::paper), n = agg_of(sc.name, e, c);
        if (!p || !n) continue;
        const double ratio = p->as_error_mean > 0 ? n->as_error_mean / p->as_error_mean : 1.0;
        if (std::fabs(n->as_error_mean - p->as_error_mean) >= kTieMetres && ratio > worst_ratio) {
          worst_ratio = ratio;
          worst = sc.name + " with " + choice_name(e);
        }
        comparisons << "| " << sc.name << " | " << choice_name(e) << " | " << metres(p->agent_error_mean) << " | "
           << metres(n->agent_error_mean) << " | " << metres(p->as_error_mean) << " | " << metres(n->as_error_mean)
           << " | " << fmt("%.3f", ratio) << " |\n";
      }
    comparisons << "\n- Largest AS ratio (" << name << " / (18)) beyond a 1 mm tie: "
       << (worst.empty() ? std::string("none") : fmt("%.3f", worst_ratio) + " (" + worst + ")") << ".\n";
  }

  std::ostringstream safety;
  for (EstimatorKind e : spec.estimators)
    for (ControllerKind c : spec.controllers) {
      std::int64_t under = 0;
      double least = INFINITY;
      std::string where;
      for (const auto& sc : spec.scenarios)
        if (const auto a = agg_of(sc.name, e, c)) {
          under += a->steps_under_b;
          least = std::min(least, a->clearance_min);
          if (a->steps_under_b) where += (where.empty() ? "" : ", ") + sc.name;
        }
      safety << "- " << choice_name(e) << " estimator, " << choice_name(c) << " controller: " << under << " steps"
             << (where.empty() ? "" : " (in " + where + ")") << "; least clearance " << fmt("%.3f", least) << " m.\n";
    }
  std::ostringstream scenarios;
  for (const auto& sc : spec.scenarios) scenarios << "- `" << sc.name << "`: " << sc.description << "\n";
  const std::string markdown = fill(kResultsTemplate, {{"how_made", how_made},
                                                       {"seeds", std::to_string(spec.seeds) + (spec.seeds == 1 ? " seed" : " seeds")},
                                                       {"settle", std::to_string(spec.settle)},
                                                       {"table", rows_md.str()},
                                                       {"comparisons", comparisons.str()},
                                                       {"safety", safety.str()},
                                                       {"scenarios", scenarios.str()}});
  return {markdown, csv.str()};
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


}  // namespace encircle::suite
