#include "replay/mcap_log.h"

#include "replay/log_reader.h"

namespace encircle {

namespace {

// Only the line's kind is promised here; the fields of each kind are docs/log-format.md's.
constexpr const char* kLogSchema = R"({"title": "encircle.LogLine", "description": "One line of an encircle log (docs/log-format.md): the header, a frame or an event, as in the JSON-lines file.", "type": "object", "properties": {"type": {"enum": ["header", "frame", "event"]}}, "required": ["type"]})";

}  // namespace

McapLog::McapLog(const std::filesystem::path& path, mcap::Compression compression, const log_format::Header& header,
                 std::string_view header_line, const std::map<std::string, std::string>& metadata)
    : writer_(path, compression, "encircle " ENCIRCLE_VERSION) {
  style_.b = header.gains.b;
  // In chunks of its own: a replay indexes the log from them without decompressing the topics.
  log_channel_ = writer_.add_channel(writer_.add_schema(kLogSchemaName, "jsonschema", kLogSchema), kLogTopic, "json",
                                     metadata, true);
  std::map<std::string, std::uint16_t> schema_ids;  // /agents and /targets share theirs
  const auto& all = foxglove::topics();
  for (std::size_t i = 0; i < foxglove::kRecordedTopics; ++i) {
    auto [it, added] = schema_ids.emplace(all[i].schema_name, 0);
    if (added) it->second = writer_.add_schema(all[i].schema_name, "jsonschema", all[i].schema);
    channel_[i] = writer_.add_channel(it->second, all[i].name, "json", metadata);
  }
  writer_.write(log_channel_, 0, header_line);
}

void McapLog::frame(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names, std::string_view line) {
  const std::uint64_t at = foxglove::nanoseconds(f.t);
  writer_.write(log_channel_, at, line);
  writer_.write(channel_[foxglove::kState], at, foxglove::state(f, r, flag_names));
  writer_.write(channel_[foxglove::kScene], at, foxglove::scene(f, r, style_));
  writer_.write(channel_[foxglove::kAgents], at, foxglove::agent_poses(f));
  writer_.write(channel_[foxglove::kTargets], at, foxglove::target_poses(f));
}

void McapLog::event(std::int64_t k, double t, const nlohmann::json& line_json, std::string_view line) {
  const std::uint64_t at = foxglove::nanoseconds(t);
  const std::string kind = line_json.value("event", std::string("event"));
  if (kind == "gains" && line_json.contains("gains") && line_json["gains"].is_object()) {
    const nlohmann::json& gains = line_json["gains"];
    if (gains.contains("b") && gains["b"].is_number()) style_.b = gains["b"].get<double>();
  }
  writer_.write(log_channel_, at, line);
  writer_.write(channel_[foxglove::kEvents], at,
                foxglove::event(k, t, kind, line_json).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

std::uint64_t export_log(const LogReader& log, const std::filesystem::path& out, mcap::Compression compression) {
  const log_format::Header& h = log.header();
  const std::map<std::string, std::string> metadata = {
      {"program", "encircle " ENCIRCLE_VERSION}, {"log", log.path().filename().string()},
      {"source", h.source.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)}};
  McapLog mcap(out, compression, h, log.header_text(), metadata);
  try {
    // Frames and events merged back into the log's order by their line numbers; an event at the time of the frame
    // before it (or its step's, before the first frame).
    log_format::Record rec;
    std::string line;
    const auto& events = log.events();
    std::size_t next_event = 0;
    double t = 0;
    auto event = [&](double at) {
      const nlohmann::json e = log.read_event(next_event);
      mcap.event(events[next_event].k, at, e, log.event_text(next_event));
      ++next_event;
    };
    for (std::size_t n = 0; n < log.frame_count(); ++n) {
      while (next_event < events.size() && events[next_event].line < log.line_of(n))
        event(n == 0 ? static_cast<double>(events[next_event].k) * h.dt : t);
      log.read(n, rec, &line);
      t = rec.frame.t;
      mcap.frame(rec.frame, rec.result, log_format::flag_names(rec.result.flags), line);
    }
    while (next_event < events.size()) event(t);
    mcap.close();
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(out, ignored);
    throw;
  }
  return mcap.message_count();
}

}  // namespace encircle
