#include "server/step_history.h"

#include <algorithm>

namespace encircle {

namespace {
float value_or_none(double x) { return std::isfinite(x) ? static_cast<float>(x) : StepRow::kNone; }
}  // namespace

StepRow step_row(const Frame& frame, const StepResult& r, double estimate_difference) {
  StepRow row;
  row.k = r.k;
  row.t = r.t;
  row.as_error_norm = value_or_none(r.as_error.norm());
  row.agent_error_norms[0] = value_or_none(r.agent_errors[0].norm());
  row.agent_error_norms[1] = value_or_none(r.agent_errors[1].norm());
  row.radius = value_or_none(r.radius);
  row.radius_requirement = value_or_none(r.radius_requirement);
  row.clearance = value_or_none(r.clearance);  // +inf: no distance known
  row.center_error_norm = frame.has_truth ? value_or_none(r.center_error.norm()) : StepRow::kNone;
  row.estimate_difference = value_or_none(estimate_difference);
  row.flags = r.flags;
  return row;
}

StepHistory::StepHistory(std::size_t max_rows) : max_rows_(std::max<std::size_t>(max_rows, 4)) {}

void StepHistory::add(const StepRow& row) {
  if (!rows_.empty() && row.k <= rows_.back().k) return;
  if (rows_.size() >= max_rows_) {
    // Keep every second row of the older half: memory stays bounded, the recent past stays whole.
    const std::size_t half = rows_.size() / 2;
    std::size_t out = 0;
    for (std::size_t i = 0; i < half; i += 2) rows_[out++] = rows_[i];
    for (std::size_t i = half; i < rows_.size(); ++i) rows_[out++] = rows_[i];
    rows_.resize(out);
    thinned_ = true;
  }
  rows_.push_back(row);
}

std::size_t StepHistory::lower_bound(std::int64_t k) const {
  return std::lower_bound(rows_.begin(), rows_.end(), k, [](const StepRow& r, std::int64_t x) { return r.k < x; }) -
         rows_.begin();
}

}  // namespace encircle
