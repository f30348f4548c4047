#include "foxglove/mcap_recording.h"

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
  writer_.write(channel_[kState], at, state(f, r, flag_names).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
  writer_.write(channel_[kScene], at, scene(f, r, style_).dump());
  writer_.write(channel_[kAgents], at, agent_poses(f).dump());
  writer_.write(channel_[kTargets], at, target_poses(f).dump());
}

void McapRecording::event(std::int64_t k, double t, const std::string& kind, const nlohmann::json& detail) {
  writer_.write(channel_[kEvents], nanoseconds(t),
                foxglove::event(k, t, kind, detail).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

}  // namespace encircle::foxglove
