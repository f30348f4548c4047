#include "foxglove/mcap_recording.h"

#include "replay/log_format.h"

namespace encircle::foxglove {

McapRecording::McapRecording(const std::filesystem::path& path, mcap::Compression compression, const SceneStyle& style,
                             const std::map<std::string, std::string>& metadata)
    : writer_(path, compression, "encircle " ENCIRCLE_VERSION), style_(style) {
  std::map<std::string, std::uint16_t> schema_ids;  // /agents and /targets share theirs
  const auto& all = topics();
  for (std::size_t i = 0; i < all.size(); ++i) {
    auto [it, added] = schema_ids.emplace(all[i].schema_name, 0);
    if (added) it->second = writer_.add_schema(all[i].schema_name, "jsonschema", all[i].schema);
    channel_[i] = writer_.add_channel(it->second, all[i].name, "json", metadata);
  }
}

void McapRecording::frame(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names) {
  const std::uint64_t at = nanoseconds(f.t);
  writer_.write(channel_[kState], at, state(f, r, flag_names));
  writer_.write(channel_[kScene], at, scene(f, r, style_));
  writer_.write(channel_[kAgents], at, agent_poses(f));
  writer_.write(channel_[kTargets], at, target_poses(f));
}

void McapRecording::event(std::int64_t k, double t, const std::string& kind, const nlohmann::json& detail) {
  writer_.write(channel_[kEvents], nanoseconds(t),
                foxglove::event(k, t, kind, detail).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

std::uint64_t export_log(const LogReader& log, const std::filesystem::path& out, mcap::Compression compression) {
  const log_format::Header& h = log.header();
  SceneStyle style;
  style.b = h.gains.b;
  const std::map<std::string, std::string> metadata = {
      {"program", "encircle " ENCIRCLE_VERSION}, {"log", log.path().filename().string()},
      {"source", h.source.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)}};
  McapRecording mcap(out, compression, style, metadata);
  try {
    log_format::Record rec;
    const auto& events = log.events();
    std::size_t next_event = 0;
    auto event = [&](double t) {
      const nlohmann::json e = log.read_event(next_event);
      mcap.event(events[next_event].k, t, e.value("kind", std::string("event")), e);
      ++next_event;
    };
    for (std::size_t n = 0; n < log.frame_count(); ++n) {
      log.read(n, rec);
      // The events before this frame's step, then the frame: the log's order.
      while (next_event < events.size() && events[next_event].k <= rec.frame.k) event(rec.frame.t);
      mcap.frame(rec.frame, rec.result, log_format::flag_names(rec.result.flags));
    }
    while (next_event < events.size()) event(static_cast<double>(events[next_event].k) * h.dt);
    mcap.close();
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(out, ignored);
    throw;
  }
  return mcap.message_count();
}

}  // namespace encircle::foxglove
