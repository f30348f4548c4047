#pragma once
// A run written as a log as it goes, in the format its file name asks for: JSON lines (LogWriter), or MCAP
// (McapLog: the same lines on /log, beside the Foxglove topics) for a name ending in ".mcap". Used by recordings
// and `encircle run --out`. A crash loses at most the last flush interval in either; an existing file is never
// overwritten; a write error (disk full, permissions, the file deleted) stops the log and is kept for the caller
// to report, it never throws into the loop.
#include "replay/log_format.h"
#include "replay/log_writer.h"
#include "replay/mcap_log.h"

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace encircle {

class RunLog {
 public:
  enum class Format { jsonl, mcap };
  /// ".mcap" is MCAP; anything else (".jsonl", "-" for stdout) JSON lines.
  static Format format_of(const std::filesystem::path& path);
  static const char* extension(Format f) { return f == Format::mcap ? ".mcap" : ".jsonl"; }

  RunLog() = default;
  ~RunLog();
  RunLog(const RunLog&) = delete;
  RunLog& operator=(const RunLog&) = delete;

  /// Creates `path` (fails if it exists) and writes the header; false with error() on failure.
  [[nodiscard]] bool open(const std::filesystem::path& path, const log_format::Header& header);
  /// One step, one event; false once the log has stopped on an error.
  [[nodiscard]] bool frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof);
  [[nodiscard]] bool event(std::int64_t k, const std::string& kind, const nlohmann::json& body);
  /// Hands what is written to the file and checks the file is still there; false, with error(), when the log had
  /// to stop.
  [[nodiscard]] bool flush();
  /// Finishes the file (an MCAP log: its summary and footer); a failure is kept in error().
  void close();

  bool is_open() const { return jsonl_.is_open() || mcap_ != nullptr; }
  const std::string& error() const { return format_ == Format::mcap ? error_ : jsonl_.error(); }
  std::uint64_t lines() const { return lines_; }
  std::uint64_t bytes() const { return mcap_ ? mcap_->bytes() : jsonl_.bytes(); }
  const std::filesystem::path& path() const { return path_; }

  std::chrono::milliseconds flush_interval{200};

 private:
  bool fail(const std::string& what);
  bool maybe_flush();

  std::filesystem::path path_;
  Format format_ = Format::jsonl;  ///< of the file open now, or last
  LogWriter jsonl_;
  std::unique_ptr<McapLog> mcap_;
  double dt_ = 0.1;
  double t_ = 0;  ///< the newest frame's time: an MCAP event's
  std::uint64_t lines_ = 0;  ///< of the file open now, or last
  std::string error_;
  std::chrono::steady_clock::time_point last_flush_{};
};

}  // namespace encircle
