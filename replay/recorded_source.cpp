#include "replay/recorded_source.h"

namespace encircle {

RecordedSource::RecordedSource(std::shared_ptr<const LogReader> log) : log_(std::move(log)) { log_->read(0, record_); }

void RecordedSource::apply(const std::array<Vec3, 2>&) {
  if (index_ + 1 >= log_->frame_count()) return;
  log_->read(++index_, record_);
}

std::string RecordedSource::describe() const {
  return "recorded input: " + log_->path().filename().string() + ", " + std::to_string(log_->frame_count()) + " frames";
}

}  // namespace encircle
