#pragma once
// Recorded range input: a log's measurements (ranges, displacements, dead-reckoned positions, truth if it was
// recorded) fed to the loop again, open loop. The agents move as they did; the estimator, radius and the
// would-be commands are computed anew with whatever gains the loop has now.
#include "replay/log_reader.h"
#include "sensors/range_source.h"

#include <memory>

namespace encircle {

class RecordedSource final : public RangeSource {
 public:
  /// Throws LogError when the first frame does not decode.
  explicit RecordedSource(std::shared_ptr<const LogReader> log);

  const Frame& frame() const override { return record_.frame; }
  /// Moves to the next recorded frame; the commands are not flown (open loop). Stays on the last frame.
  void apply(const std::array<Vec3, 2>& commands) override;
  std::int64_t length() const override { return static_cast<std::int64_t>(log_->frame_count()); }
  std::string describe() const override;

  /// What the recording computed at the current frame, to set beside the recomputation.
  const log_format::Record& recorded() const { return record_; }
  const LogReader& log() const { return *log_; }

 private:
  std::shared_ptr<const LogReader> log_;
  std::size_t index_ = 0;
  log_format::Record record_;
};

}  // namespace encircle
