#pragma once
// Recording a session's runs into a folder, one log per run: a new name each time (SOURCE-UTCSTAMP[-N].jsonl or
// .mcap, never an existing file), within the folder's quota (log_store.h) and a rate of new files, and stopped with the reason
// when its file is deleted, its folder removed, its disk full or the quota reached. The session says what to
// write; the recorder says whether it could.
#include "replay/log_format.h"
#include "replay/log_store.h"
#include "replay/run_log.h"

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

namespace encircle {

class Recorder {
 public:
  struct Options {
    std::filesystem::path dir;
    std::string folder = "the logs folder";  ///< how messages name `dir` to people
    LogQuota quota;
    double files_per_minute = 12;            ///< new files at most this often, with a burst of as many
  };
  explicit Recorder(Options options);

  /// A new file for a run of `source_name` (a file name; ".jsonl" or ".mcap" dropped) in `format`, its header
  /// first. Returns why it cannot (quota, rate, the folder): empty when it is recording.
  [[nodiscard]] std::string start(const std::string& source_name, const log_format::Header& header,
                                  RunLog::Format format = RunLog::Format::jsonl);
  /// One step, one event; false when the recording had to stop (reason()).
  [[nodiscard]] bool frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof);
  [[nodiscard]] bool event(std::int64_t k, const std::string& kind, const nlohmann::json& body);
  /// Flushed, still linked into its folder, within the quota and the free space; false when it had to stop.
  /// Called every 200 ms, and by frame() as soon as the quota is near.
  [[nodiscard]] bool check();
  void close();

  bool is_open() const { return writer_.is_open(); }
  std::string file_name() const { return writer_.path().filename().string(); }
  std::uint64_t lines() const { return writer_.lines(); }
  /// Why the last recording stopped, or why the last start failed.
  const std::string& reason() const { return reason_; }

 private:
  bool stop(std::string reason);

  Options options_;
  RunLog writer_;
  FolderUsage usage_;  ///< the folder when the current file was started
  double tokens_;
  std::chrono::steady_clock::time_point tokens_at_;
  std::string reason_;
};

}  // namespace encircle
