#pragma once
// Writes a log as the run goes. A crash loses at most the last flush interval; an existing file is never
// overwritten; a write error (disk full, permissions) stops the recording and is kept for the caller to report,
// it never throws into the loop.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>

namespace encircle {

class LogWriter {
 public:
  LogWriter() = default;
  ~LogWriter();
  LogWriter(const LogWriter&) = delete;
  LogWriter& operator=(const LogWriter&) = delete;

  /// Creates `path` (fails if it exists). "-" writes to stdout. Returns false and sets error() on failure.
  [[nodiscard]] bool open(const std::filesystem::path& path);
  /// Appends one JSON line; false once the recording has stopped on an error.
  [[nodiscard]] bool write(const nlohmann::ordered_json& line);
  /// Hands what is buffered to the file and checks the file is still there (a recording into a deleted file or
  /// folder would grow on and be lost); false, with error(), when the recording had to stop.
  [[nodiscard]] bool flush();
  void close();

  bool is_open() const { return file_ != nullptr; }
  const std::string& error() const { return error_; }
  std::uint64_t lines() const { return lines_; }
  std::uint64_t bytes() const { return bytes_; }
  const std::filesystem::path& path() const { return path_; }

  std::chrono::milliseconds flush_interval{200};

 private:
  void fail(const std::string& what, bool with_errno = true);

  std::FILE* file_ = nullptr;
  bool owns_ = false;
  std::filesystem::path path_;
  std::string error_;
  std::uint64_t lines_ = 0;
  std::uint64_t bytes_ = 0;
  std::chrono::steady_clock::time_point last_flush_{};
};

}  // namespace encircle
