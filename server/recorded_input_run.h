#pragma once
// Recorded range input: a log's measurements fed to the loop again, open loop, with the gains set now, beside what
// the recording computed at the same frame (replay/recorded_source.h).
#include "replay/log_reader.h"
#include "replay/recorded_source.h"
#include "server/computed_run.h"

namespace encircle {

class RecordedInputRun final : public ComputedRun {
 public:
  /// Throws LogError when the log's first frame does not decode.
  RecordedInputRun(std::shared_ptr<const LogReader> log, const Gains& gains, StepObserver observer);

  const char* mode() const override { return "recorded_input"; }
  std::unique_ptr<Run> restart(const Gains& gains, StepObserver observer) override;
  std::optional<log_format::Header> recording_header() const override;
  void describe(protocol::StateView& v) const override;
  std::string warning() const override { return log_->warning(); }

 private:
  std::string seek_refusal(const std::string& action) const override;
  void on_step() override;
  double estimate_difference() const override;

  std::shared_ptr<const LogReader> log_;
  RecordedSource* recorded_;   ///< source_, as what it is
  StepResult recorded_result_;  ///< what the recording computed at the frame on screen
};

/// hello's "source" object of a log, replayed or as recorded input.
nlohmann::json log_source(const LogReader& log, bool recorded_input);

}  // namespace encircle
