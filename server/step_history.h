#pragma once
// The plotted series of a run, one row per step: what the dashboard's plots draw, kept for the whole run so that a
// page that joins late, reconnects or seeks can draw every step (docs/protocol.md, "history"). Plain data; the wire
// form is built in protocol.cpp.
#include "core/types.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace encircle {

/// One step's plotted values. Single precision (7 significant digits) but for k and t: a row is 56 bytes, so a
/// full history of kMaxRows is about 56 MB.
struct StepRow {
  static constexpr float kNone = std::numeric_limits<float>::quiet_NaN();  ///< no value (null on the wire)
  std::int64_t k = 0;
  double t = 0.0;
  float as_error_norm = kNone;
  float agent_error_norms[2] = {kNone, kNone};
  float radius = kNone;
  float radius_requirement = kNone;
  float clearance = kNone;           ///< none when no distance to a target is known
  float center_error_norm = kNone;   ///< none without truth
  float estimate_difference = kNone; ///< recorded input: |C_hat now - C_hat recorded|; none otherwise
  std::uint32_t flags = 0;
};

/// The row of one step. `estimate_difference` only for recorded input.
StepRow step_row(const Frame& frame, const StepResult& result, double estimate_difference = std::nan(""));

/// Every step of a run, in order of k, bounded: at kMaxRows the older half is thinned to every second row, so the
/// newest quarter of the capacity is always complete and older stretches keep an ever coarser outline.
class StepHistory {
 public:
  static constexpr std::size_t kMaxRows = 1'000'000;
  explicit StepHistory(std::size_t max_rows = kMaxRows);

  /// Appends a row; a k at or below the last one's is ignored (a run's steps only go forward).
  void add(const StepRow& row);
  void clear() { rows_.clear(); }
  std::size_t size() const { return rows_.size(); }
  bool empty() const { return rows_.empty(); }
  const StepRow& operator[](std::size_t i) const { return rows_[i]; }
  /// The index of the first row with step >= k (size() when none).
  std::size_t lower_bound(std::int64_t k) const;
  /// Rows were dropped by thinning (some steps of the run are no longer held).
  bool thinned() const { return thinned_; }

 private:
  std::size_t max_rows_;
  std::vector<StepRow> rows_;
  bool thinned_ = false;
};

}  // namespace encircle
