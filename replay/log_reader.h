#pragma once
// Reads a log, as JSON lines (LogWriter) or as MCAP (McapLog, the same lines on /log): indexes it once (where every
// frame is, found from each line's first bytes) and then reads any step directly (an MCAP log: through its chunk
// index, one chunk decompressed at a time). Problems name the file and the line.
#include "mcap/mcap_reader.h"
#include "replay/log_format.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace encircle {

/// what() is "FILE:LINE: problem" (or "FILE: problem").
class LogError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class LogReader {
 public:
  /// Opens and indexes; throws LogError when the file is not a readable log (not a log, a newer version, a
  /// malformed line other than a truncated last one, no frames).
  explicit LogReader(const std::filesystem::path& file);
  ~LogReader();
  LogReader(const LogReader&) = delete;
  LogReader& operator=(const LogReader&) = delete;

  const log_format::Header& header() const { return header_; }
  const nlohmann::json& header_json() const { return header_json_; }
  const std::filesystem::path& path() const { return path_; }

  std::size_t frame_count() const { return frames_.size(); }
  std::int64_t step_of(std::size_t index) const { return frames_[index].k; }
  /// Index of the first frame with step >= k (frame_count() when none).
  std::size_t index_of_step(std::int64_t k) const;

  /// The log's line number of frame `index` (an MCAP log: its number among the /log messages).
  std::size_t line_of(std::size_t index) const { return frames_[index].line; }
  /// Reads frame `index` (and, when `text` is given, its line as written); throws LogError naming the line when
  /// it does not decode.
  void read(std::size_t index, log_format::Record& out, std::string* text = nullptr) const;
  nlohmann::json read_json(std::size_t index) const;

  /// An event line, indexed like a frame; its body is read when asked for (events can be many).
  struct Event { std::int64_t k; std::size_t line; };
  const std::vector<Event>& events() const { return events_; }
  /// The event's line as JSON, and as written; throw LogError when it no longer reads.
  nlohmann::json read_event(std::size_t index) const;
  std::string event_text(std::size_t index) const;
  /// The header line as written.
  const std::string& header_text() const { return header_text_; }
  bool is_mcap() const { return mcap_ != nullptr; }
  /// The gains in force at step k: the header's, changed by every "gains" event up to and including k (the events
  /// are read once, when the log is indexed).
  Gains gains_at(std::int64_t k) const;

  /// What a log may hold, decided before it is held: a frame or event line beyond kMaxLineBytes, a header beyond
  /// kMaxHeaderBytes (a scenario document is a few kB) or more than kMaxEvents events are refused. Every frame
  /// costs 32 bytes of index, every gains event one Gains, whatever the line held.
  static constexpr std::size_t kMaxLineBytes = 1u << 20;
  static constexpr std::size_t kMaxHeaderBytes = 4u << 20;
  static constexpr std::size_t kMaxEvents = 100'000;

  /// Set when the last line was cut off (a recording that stopped mid-write); the rest reads normally.
  const std::string& warning() const { return warning_; }

  /// Decodes every frame once (an MCAP log: and checks every chunk of the file); throws LogError at the first bad
  /// one. For export and uploads.
  void validate_all() const;

 private:
  /// Where a line is: a byte offset and length in a JSON-lines file, or its place in mcap_lines_.
  struct FrameIndex { std::uint64_t offset; std::uint32_t length; std::size_t line; std::int64_t k; };
  std::string read_line(const FrameIndex& at) const;
  /// Classifies line `line` (1: the header) and indexes it; throws LogError.
  void index_line(std::string_view text, std::uint64_t start, std::size_t line);
  void index_mcap();
  std::vector<FrameIndex> event_lines_;                        ///< where each event is, for read_event
  std::vector<std::pair<std::int64_t, Gains>> gains_changes_;  ///< by step: the gains from that step on
  std::string where(std::size_t line) const;

  std::filesystem::path path_;
  int fd_ = -1;
  log_format::Header header_;
  nlohmann::json header_json_;
  std::string header_text_;
  std::unique_ptr<mcap::Reader> mcap_;            ///< an MCAP log's file
  std::vector<mcap::Reader::Message> mcap_lines_; ///< ... and where each of its /log messages is
  std::vector<FrameIndex> frames_;
  std::vector<Event> events_;
  std::string warning_;
};

}  // namespace encircle
