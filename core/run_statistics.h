#pragma once
// Headline figures of a run, accumulated one StepResult at a time (the --summary of `encircle run`).
#include "core/types.h"

#include <algorithm>
#include <array>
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
  double agent_error_sum = 0.0;   ///< sum of (|e_1| + |e_2|) / 2 after settling: how far the agents are from their points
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
    agent_error_sum += 0.5 * (r.agent_errors[0].norm() + r.agent_errors[1].norm());
    clearance_min_settled = std::min(clearance_min_settled, r.clearance);
    if (r.has(kClearanceUnderB)) ++steps_under_b;
  }
  double as_error_mean() const { return settled_steps ? as_error_sum / settled_steps : 0.0; }
  double center_error_mean() const { return settled_steps ? center_error_sum / settled_steps : 0.0; }
  double agent_error_mean() const { return settled_steps ? agent_error_sum / settled_steps : 0.0; }
};

/// How measured ranges compare with the truth (simulated runs, rigs with a truth): the share missing, and quantiles
/// of the relative error |l_ij - |x_i - s_j|| / |x_i - s_j| from a histogram of 0.01 % bins up to 100 % (constant
/// memory at any run length; a quantile is exact to the bin). Ranges range_age steps old are compared with the
/// truth of their own step, the one the frame says they are of: a camera's latency is not counted as range error,
/// a wrong guess of it is.
struct RangeStatistics {
  static constexpr int kBins = 10'000;
  static constexpr double kBinWidth = 1e-4;
  std::int64_t measured = 0, missing = 0;
  std::array<std::int64_t, kBins + 1> histogram{};  ///< the last bin: 100 % and more

  void add(const Frame& f) {
    Truth& now = past_[static_cast<std::size_t>(f.k) % past_.size()];
    now.k = -1;
    if (!f.has_truth) return;
    now.k = f.k;
    now.agents = f.agents_true;
    now.targets.assign(f.targets_true.begin(), f.targets_true.end());  // the slot's capacity kept
    const std::int64_t then_k = f.k - f.range_age;
    const Truth& then = past_[static_cast<std::size_t>(std::max<std::int64_t>(then_k, 0)) % past_.size()];
    const bool then_known = f.range_age >= 0 && f.range_age <= kMaxRangeAge && then_k >= 0 && then.k == then_k;
    const std::size_t m = f.target_count();
    for (int i = 0; i < 2; ++i)
      for (std::size_t j = 0; j < m && j < f.targets_true.size(); ++j) {
        if (!f.range_ok(i, j)) {
          ++missing;
          continue;
        }
        if (!then_known || j >= then.targets.size()) continue;
        const double truth = (then.agents[static_cast<std::size_t>(i)] - then.targets[j]).norm();
        if (!(truth > 0)) continue;
        const double relative = std::abs(f.range(i, j) - truth) / truth;
        ++measured;
        ++histogram[static_cast<std::size_t>(std::min<double>(kBins, std::floor(relative / kBinWidth)))];
      }
  }
  double missing_share() const { return measured + missing ? double(missing) / double(measured + missing) : 0.0; }
  /// The q-quantile (0 < q < 1) of the relative error, at the upper edge of its bin; NaN with nothing measured.
  double relative_error_quantile(double q) const {
    if (measured == 0) return std::numeric_limits<double>::quiet_NaN();
    const auto wanted = static_cast<std::int64_t>(std::ceil(q * static_cast<double>(measured)));
    std::int64_t seen = 0;
    for (int b = 0; b <= kBins; ++b)
      if ((seen += histogram[static_cast<std::size_t>(b)]) >= std::max<std::int64_t>(wanted, 1)) return (b + 1) * kBinWidth;
    return (kBins + 1) * kBinWidth;
  }

 private:
  struct Truth {
    std::int64_t k = -1;  ///< the step this is the truth of; -1: none
    std::array<Vec3, 2> agents{Vec3::Zero(), Vec3::Zero()};
    std::vector<Vec3> targets;
  };
  std::array<Truth, kMaxRangeAge + 1> past_;
};

}  // namespace encircle
