#pragma once
// A log as an MCAP file (docs/log-format.md, "MCAP logs"): every line of the log, in its order, as a message on
// /log (so that the file replays exactly as the JSON-lines log would, read back by LogReader), beside the topics
// of foxglove/channels.h (so that Foxglove, Lichtblick and PlotJuggler open it). Written by recordings
// (serve --record-format mcap), `encircle run --out FILE.mcap` and `encircle export --mcap`.
#include "foxglove/channels.h"
#include "mcap/mcap_writer.h"
#include "replay/log_format.h"

#include <filesystem>
#include <map>
#include <string_view>

namespace encircle {

class LogReader;

/// The topic of the log's own lines, and its schema's name.
constexpr const char* kLogTopic = "/log";
constexpr const char* kLogSchemaName = "encircle.LogLine";

class McapLog {
 public:
  /// Creates `path` (never overwriting; mcap::WriteError) with every topic's schema and channel, and the header
  /// line `header_line` (the text of log_format::header) as the first /log message. `metadata` goes on each
  /// channel (the program, the run's source).
  McapLog(const std::filesystem::path& path, mcap::Compression compression, const log_format::Header& header,
          std::string_view header_line, const std::map<std::string, std::string>& metadata);

  /// One step: `line` (its log line's text) on /log and the step's topics, at the frame's t.
  void frame(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names, std::string_view line);
  /// One event: `line` on /log and its /events message, at time `t`. A gains event's b is the scene's from then.
  void event(std::int64_t k, double t, const nlohmann::json& line_json, std::string_view line);

  /// Ends the open chunk (a crash after it loses nothing before it); the file says so when it was deleted.
  void flush() { writer_.flush(); }
  bool still_linked() const { return writer_.still_linked(); }
  /// Finishes the file (summary, indexes, footer); mcap::WriteError when a write fails.
  void close() { writer_.close(); }
  std::uint64_t message_count() const { return writer_.message_count(); }
  std::uint64_t bytes() const { return writer_.bytes(); }

 private:
  mcap::Writer writer_;
  foxglove::SceneStyle style_;
  std::uint16_t log_channel_ = 0;
  std::uint16_t channel_[foxglove::kRecordedTopics] = {};
};

/// `log` whole as MCAP at `out`: each line on /log, each frame's topics, each event on /events, in the log's
/// order; the message count. Throws LogError (a line that does not read, naming it) or mcap::WriteError; either
/// way an output left incomplete is removed.
std::uint64_t export_log(const LogReader& log, const std::filesystem::path& out, mcap::Compression compression);

}  // namespace encircle
