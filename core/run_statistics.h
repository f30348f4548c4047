#pragma once
// Headline figures of a run, accumulated one StepResult at a time (the --summary of `encircle run`).
#include "core/types.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace encircle {

struct RunStatistics {
  std::int64_t settle_step = 50;  ///< errors count from this step on

  std::int64_t steps = 0;
  std::int64_t settled_steps = 0;
  double as_error_max = 0.0;      ///< max |e| after settling
  double as_error_sum = 0.0;
  double center_error_max = 0.0;  ///< max |e_s| after settling (truth only)
  double center_error_sum = 0.0;
  double clearance_min = std::numeric_limits<double>::infinity();  ///< over the whole run
  double clearance_min_settled = std::numeric_limits<double>::infinity();
  std::int64_t steps_under_b = 0;          ///< after settling
  std::int64_t saturated_steps = 0;
  std::int64_t measured_steps = 0;
  std::int64_t first_converged_step = -1;  ///< first step from which |e| < 0.5 held to the end
  bool errors_from_truth = false;

  void add(const StepResult& r) {
    ++steps;
    errors_from_truth = r.errors_from_truth;
    if (r.has(kMeasurementUsed)) ++measured_steps;
    if (r.has(kAgent1Saturated) || r.has(kAgent2Saturated)) ++saturated_steps;
    clearance_min = std::min(clearance_min, r.clearance);
    const double e = r.as_error.norm();
    if (e < 0.5) {
      if (first_converged_step < 0) first_converged_step = r.k;
    } else {
      first_converged_step = -1;
    }
    if (r.k < settle_step) return;
    ++settled_steps;
    as_error_max = std::max(as_error_max, e);
    as_error_sum += e;
    const double es = r.center_error.norm();
    center_error_max = std::max(center_error_max, es);
    center_error_sum += es;
    clearance_min_settled = std::min(clearance_min_settled, r.clearance);
    if (r.has(kClearanceUnderB)) ++steps_under_b;
  }
  double as_error_mean() const { return settled_steps ? as_error_sum / settled_steps : 0.0; }
  double center_error_mean() const { return settled_steps ? center_error_sum / settled_steps : 0.0; }
};

}  // namespace encircle
