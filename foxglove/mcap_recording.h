#pragma once
// A run as an MCAP file: the topics of channels.h, one message each per frame (the frame's t as log time) and
// one per event; written by `encircle export --mcap` (and, later, by recordings).
#include "foxglove/channels.h"
#include "mcap/mcap_writer.h"
#include "replay/log_reader.h"

#include <filesystem>
#include <map>

namespace encircle::foxglove {

class McapRecording {
 public:
  /// Creates `path` (never overwriting; mcap::WriteError) with every topic's schema and channel; `metadata` is
  /// put on each channel (the run's source, the program).
  McapRecording(const std::filesystem::path& path, mcap::Compression compression, const SceneStyle& style,
                const std::map<std::string, std::string>& metadata);

  void frame(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names);
  void event(std::int64_t k, double t, const std::string& kind, const nlohmann::json& detail);
  /// Finishes the file (summary, indexes, footer); mcap::WriteError when a write fails.
  void close() { writer_.close(); }
  std::uint64_t message_count() const { return writer_.message_count(); }

 private:
  mcap::Writer writer_;
  SceneStyle style_;
  std::uint16_t channel_[5] = {};
};

/// `log` whole as MCAP at `out`: each frame's topics, each event on /events in the log's order; the message
/// count. Throws LogError (a frame that does not decode, naming its line) or mcap::WriteError; either way an
/// output left incomplete is removed.
std::uint64_t export_log(const LogReader& log, const std::filesystem::path& out, mcap::Compression compression);

}  // namespace encircle::foxglove
