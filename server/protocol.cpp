#include "server/protocol.h"

#include "json/gains_json.h"
#include "json/json_read.h"
#include "replay/log_format.h"

#include <boost/beast/zlib/deflate_stream.hpp>

#include <charconv>
#include <cmath>
#include <initializer_list>

namespace encircle::protocol {

using nlohmann::json;

namespace {

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

Parsed fail(json id, std::string reason) { return Parsed{std::nullopt, std::move(id), std::move(reason)}; }

const char* kTypes = "set_gains, control, select_source, list, auth, history";

struct SeriesName { const char* name; std::uint32_t bit; };
constexpr SeriesName kSeriesNames[] = {
    {"t", kSeriesT}, {"as_error_norm", kSeriesAsError}, {"agent_error_norms", kSeriesAgentErrors},
    {"radius", kSeriesRadius}, {"radius_requirement", kSeriesRadiusRequirement}, {"clearance", kSeriesClearance},
    {"center_error_norm", kSeriesCenterError}, {"estimate_difference", kSeriesEstimateDifference},
    {"flags", kSeriesFlags}};

std::string series_list() {
  std::string out;
  for (const auto& s : kSeriesNames) out += (out.empty() ? "" : ", ") + std::string(s.name);
  return out;
}

/// A whole step number from a command: an integer >= 0 (a float such as 1e300 is not one).
bool read_step(const json& j, std::int64_t& out) {
  if (j.is_number_unsigned()) {
    if (j.get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return false;
    out = static_cast<std::int64_t>(j.get<std::uint64_t>());
    return true;
  }
  if (j.is_number_integer() && j.get<std::int64_t>() >= 0) {
    out = j.get<std::int64_t>();
    return true;
  }
  return false;
}
const char* kActions = "play, pause, step, reset, speed, seek, loop, record";

/// The unknown-key rule of every file and message (json_read::Object), as a reason instead of a throw.
std::string unknown_key(const json& j, const std::string& path, std::initializer_list<const char*> allowed) {
  try {
    json_read::Object(j, path, allowed);
    return "";
  } catch (const json_read::Error& e) {
    return e.what();
  }
}

std::string parse_source(const json& j, SourceRef& out) {
  if (!j.is_object()) return "select_source needs \"source\", e.g. {\"kind\": \"scenario\", \"name\": \"paper-drift\"}";
  const std::string kind = j.contains("kind") && j["kind"].is_string() ? j["kind"].get<std::string>() : "";
  if (kind == "scenario") out.kind = SourceRef::Kind::scenario;
  else if (kind == "rig") out.kind = SourceRef::Kind::rig;
  else if (kind == "log") out.kind = SourceRef::Kind::log;
  else return "unknown source kind \"" + kind + "\" (available: scenario, log, rig)";
  const bool log = out.kind == SourceRef::Kind::log;
  if (auto e = log ? unknown_key(j, "source", {"kind", "name", "mode"}) : unknown_key(j, "source", {"kind", "name"}); !e.empty())
    return e;
  if (!j.contains("name") || !j["name"].is_string())
    return "a " + kind + " source needs \"name\": a file name in its folder" + (log ? "" : " without .json");
  out.name = j["name"];
  if (log && j.contains("mode")) {
    const json& mode = j["mode"];
    if (mode != "replay" && mode != "recorded_input") return "a log source's \"mode\" is \"replay\" or \"recorded_input\"";
    out.recorded_input = mode == "recorded_input";
  }
  return "";
}

json number_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

// ---- the series as columns, written by hand: a history of 10^5 steps is a few MB, and nlohmann would build a
// tree of a million values first ----

void put(std::string& out, float x) {
  if (!std::isfinite(x)) {
    out += "null";
    return;
  }
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::general, 6);
  out.append(buf, r.ptr);
}
void put(std::string& out, double x) {
  char buf[40];
  const auto r = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::general, 10);
  out.append(buf, r.ptr);
}
void put(std::string& out, std::int64_t x) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  out.append(buf, r.ptr);
}
void put(std::string& out, std::uint32_t x) { put(out, static_cast<std::int64_t>(x)); }

template <class Get>
void column(std::string& out, const char* name, const std::vector<StepRow>& rows, Get get) {
  out += ",\"";
  out += name;
  out += "\":[";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (i) out += ',';
    put(out, get(rows[i]));
  }
  out += ']';
}

void k_column(std::string& out, const std::vector<StepRow>& rows) {
  out += '[';
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (i) out += ',';
    put(out, rows[i].k);
  }
  out += ']';
}

/// ,"<series>":[...] for each of `fields`; agent_error_norms is two columns, one per agent.
void series_columns(std::string& out, const std::vector<StepRow>& rows, std::uint32_t fields) {
  if (fields & kSeriesT) column(out, "t", rows, [](const StepRow& r) { return r.t; });
  if (fields & kSeriesAsError) column(out, "as_error_norm", rows, [](const StepRow& r) { return r.as_error_norm; });
  if (fields & kSeriesAgentErrors) {
    out += ",\"agent_error_norms\":[";
    for (int a = 0; a < 2; ++a) {
      out += a ? ",[" : "[";
      for (std::size_t i = 0; i < rows.size(); ++i) {
        if (i) out += ',';
        put(out, rows[i].agent_error_norms[a]);
      }
      out += ']';
    }
    out += ']';
  }
  if (fields & kSeriesRadius) column(out, "radius", rows, [](const StepRow& r) { return r.radius; });
  if (fields & kSeriesRadiusRequirement)
    column(out, "radius_requirement", rows, [](const StepRow& r) { return r.radius_requirement; });
  if (fields & kSeriesClearance) column(out, "clearance", rows, [](const StepRow& r) { return r.clearance; });
  if (fields & kSeriesCenterError) column(out, "center_error_norm", rows, [](const StepRow& r) { return r.center_error_norm; });
  if (fields & kSeriesEstimateDifference)
    column(out, "estimate_difference", rows, [](const StepRow& r) { return r.estimate_difference; });
  if (fields & kSeriesFlags) column(out, "flags", rows, [](const StepRow& r) { return r.flags; });
}

/// {"<series>": [...], ...}
void series_object(std::string& out, const std::vector<StepRow>& rows, std::uint32_t fields) {
  const std::size_t start = out.size();
  series_columns(out, rows, fields);
  if (out.size() > start) out[start] = '{';  // the first column's comma
  else out += '{';
  out += '}';
}

}  // namespace

const char* kind_name(SourceRef::Kind k) {
  switch (k) {
    case SourceRef::Kind::scenario: return "scenario";
    case SourceRef::Kind::rig: return "rig";
    case SourceRef::Kind::log: return "log";
  }
  return "scenario";
}

Parsed parse_command(std::string_view text) {
  if (text.size() > kMaxMessageBytes) return fail(nullptr, "message larger than " + std::to_string(kMaxMessageBytes) + " bytes");
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return fail(nullptr, "not valid JSON");
  if (!j.is_object()) return fail(nullptr, "a command must be a JSON object with a \"type\"");
  json id = j.contains("id") ? j["id"] : json(nullptr);
  if (!id.is_null() && !id.is_number_integer() && !id.is_number_unsigned() && !id.is_string())
    return fail(nullptr, "\"id\" must be an integer or a string");
  if (id.is_string() && id.get_ref<const std::string&>().size() > 64) return fail(nullptr, "\"id\" is longer than 64 characters");
  if (!j.contains("type") || !j["type"].is_string()) return fail(id, std::string("missing \"type\" (one of ") + kTypes + ")");
  if (id.is_null()) return fail(nullptr, "missing \"id\": every command carries one, and its ack or error echoes it");
  const std::string type = j["type"];
  Command c;
  c.id = id;
  if (type == "set_gains") {
    if (auto e = unknown_key(j, type, {"type", "id", "gains"}); !e.empty()) return fail(id, e);
    if (!j.contains("gains") || !j["gains"].is_object() || j["gains"].empty())
      return fail(id, "set_gains needs \"gains\": an object of {name: value}, e.g. {\"beta\": -0.7}");
    c.type = Command::Type::set_gains;
    c.gains = j["gains"];
  } else if (type == "control") {
    if (auto e = unknown_key(j, type, {"type", "id", "action", "value", "time", "format"}); !e.empty()) return fail(id, e);
    if (!j.contains("action") || !j["action"].is_string())
      return fail(id, std::string("control needs \"action\": one of ") + kActions);
    const std::string a = j["action"];
    c.type = Command::Type::control;
    if (a == "play") c.action = Command::Action::play;
    else if (a == "pause") c.action = Command::Action::pause;
    else if (a == "step") c.action = Command::Action::step;
    else if (a == "reset") c.action = Command::Action::reset;
    else if (a == "speed") {
      c.action = Command::Action::speed;
      const json& v = j.contains("value") ? j["value"] : json(nullptr);
      if (v == "max") {
        c.speed = 0.0;
      } else if (v.is_number() && std::isfinite(v.get<double>()) && v.get<double>() >= kMinSpeed &&
                 v.get<double>() <= kMaxSpeed) {
        c.speed = v.get<double>();
      } else {
        return fail(id, "speed needs \"value\": a number from 0.05 to 1000 (times real time) or \"max\"");
      }
    } else if (a == "seek") {
      c.action = Command::Action::seek;
      const json& v = j.contains("value") ? j["value"] : json(nullptr);
      const json& t = j.contains("time") ? j["time"] : json(nullptr);
      if (v.is_number_integer() && v.get<std::int64_t>() >= 0 && t.is_null()) {
        c.seek_step = v.get<std::int64_t>();
      } else if (v.is_null() && t.is_number() && std::isfinite(t.get<double>()) && t.get<double>() >= 0) {
        c.seek_time = t.get<double>();
      } else {
        return fail(id, "seek needs \"value\": a step K >= 0, or \"time\": seconds >= 0 (one of the two)");
      }
    } else if (a == "loop" || a == "record") {
      c.action = a == "loop" ? Command::Action::loop : Command::Action::record;
      if (!j.contains("value") || !j["value"].is_boolean()) return fail(id, a + " needs \"value\": true or false");
      c.on = j["value"].get<bool>();
      if (j.contains("format")) {
        const json& f = j["format"];
        if (a != "record" || !f.is_string() || (f != "jsonl" && f != "mcap"))
          return fail(id, "\"format\" belongs to the record action: \"jsonl\" or \"mcap\"");
        c.record_format = f.get<std::string>();
      }
    } else {
      return fail(id, "unknown action \"" + a + "\" (one of " + kActions + ")");
    }
    const bool takes_value = c.action == Command::Action::speed || c.action == Command::Action::seek ||
                             c.action == Command::Action::loop || c.action == Command::Action::record;
    if (!takes_value && j.contains("value")) return fail(id, "\"value\" does not belong to the " + a + " action");
    if (c.action != Command::Action::seek && j.contains("time")) return fail(id, "\"time\" belongs to the seek action only");
  } else if (type == "select_source") {
    if (auto e = unknown_key(j, type, {"type", "id", "source"}); !e.empty()) return fail(id, e);
    if (!j.contains("source"))
      return fail(id, "select_source needs \"source\", e.g. {\"kind\": \"scenario\", \"name\": \"paper-drift\"}");
    c.type = Command::Type::select_source;
    if (auto e = parse_source(j["source"], c.source); !e.empty()) return fail(id, e);
  } else if (type == "list") {
    if (auto e = unknown_key(j, type, {"type", "id"}); !e.empty()) return fail(id, e);
    c.type = Command::Type::list;
  } else if (type == "auth") {
    if (auto e = unknown_key(j, type, {"type", "id", "token"}); !e.empty()) return fail(id, e);
    if (!j.contains("token") || !j["token"].is_string()) return fail(id, "auth needs \"token\": a string");
    c.type = Command::Type::auth;
    c.token = j["token"];
  } else if (type == "history") {
    if (auto e = unknown_key(j, type, {"type", "id", "from", "to", "fields", "compression"}); !e.empty()) return fail(id, e);
    c.type = Command::Type::history;
    if (!j.contains("from") || !read_step(j["from"], c.history_from))
      return fail(id, "history needs \"from\": the first step wanted, an integer >= 0");
    if (j.contains("to") && (!read_step(j["to"], c.history_to) || c.history_to < c.history_from))
      return fail(id, "history \"to\" is the last step wanted, an integer >= \"from\" (leave it out for the newest)");
    if (j.contains("fields")) {
      const json& f = j["fields"];
      if (!f.is_array() || f.empty() || f.size() > std::size(kSeriesNames))
        return fail(id, "history \"fields\" is a list of series names: " + series_list());
      c.history_fields = 0;
      for (const json& name : f) {
        const SeriesName* found = nullptr;
        for (const auto& s : kSeriesNames)
          if (name.is_string() && name.get_ref<const std::string&>() == s.name) found = &s;
        if (!found)
          return fail(id, "history fields: unknown series " + dump(name).substr(0, 40) + " (available: " + series_list() + ")");
        c.history_fields |= found->bit;
      }
    }
    if (j.contains("compression")) {
      const json& z = j["compression"];
      if (!z.is_string() || (z != "deflate" && z != "none"))
        return fail(id, "history \"compression\" is \"deflate\" (each part a binary message, raw DEFLATE) or \"none\"");
      c.history_deflate = z == "deflate";
    }
  } else {
    return fail(id, "unknown type \"" + type + "\" (one of " + kTypes + ")");
  }
  return Parsed{std::move(c), id, ""};
}

double command_cost(const Parsed& parsed) {
  if (!parsed.command) return 1.0;
  switch (parsed.command->type) {
    case Command::Type::list:
    case Command::Type::auth:
    case Command::Type::history: return 5.0;
    case Command::Type::select_source: return 10.0;
    case Command::Type::set_gains:
    case Command::Type::control: return 1.0;
  }
  return 1.0;
}

std::string action_name(const Command& c) {
  using A = Command::Action;
  switch (c.action) {
    case A::play: return "play";
    case A::pause: return "pause";
    case A::step: return "step";
    case A::reset: return "reset";
    case A::speed: return "speed";
    case A::seek: return "seek";
    case A::loop: return c.on ? "loop on" : "loop off";
    case A::record: return c.on ? "record start" : "record stop";
  }
  return "";
}

json gain_catalogue(const Gains& g) {
  json fields = json::array();
  for (const auto& f : gain_fields()) {
    json e = {{"name", f.name}, {"help", f.help}};
    std::visit(
        [&](auto member) {
          using T = std::remove_cvref_t<decltype(g.*member)>;
          if constexpr (std::is_same_v<T, double>) e["kind"] = "number";
          else if constexpr (std::is_same_v<T, int>) e["kind"] = "integer";
          else if constexpr (std::is_same_v<T, bool>) e["kind"] = "boolean";
          else { e["kind"] = "choice"; e["choices"] = choice_names(T{}); }
        },
        f.member);
    fields.push_back(std::move(e));
  }
  json ranges = json::array();
  for (const auto& r : proven_ranges(g))
    ranges.push_back({{"field", r.field}, {"low", r.low}, {"high", r.high}, {"low_open", r.low_open},
                      {"high_open", r.high_open}, {"text", r.text}});
  return {{"fields", fields}, {"proven_ranges", ranges}};
}

json problems(const std::vector<GainProblem>& list) {
  json out = json::array();
  for (const auto& p : list)
    out.push_back({{"field", p.field},
                   {"severity", p.severity == GainProblem::Severity::error ? "error" : "outside_proof"},
                   {"message", p.message}});
  return out;
}

json source(const SourceInfo& s) {
  json j = {{"kind", kind_name(s.kind)}, {"name", s.name}, {"targets", s.targets}, {"dt", s.dt}};
  switch (s.kind) {
    case SourceRef::Kind::scenario:
      j["description"] = s.description;
      j["steps"] = s.steps;
      j["detail"] = s.detail;
      if (s.cameras) j["cameras"] = true;
      break;
    case SourceRef::Kind::rig:
      j["description"] = s.description;
      j["type"] = s.rig_type;
      j["steps"] = s.steps;
      j["detail"] = s.detail;
      if (s.listen_port) j["listen_port"] = s.listen_port;
      if (s.cameras) j["cameras"] = true;
      break;
    case SourceRef::Kind::log:
      j["mode"] = s.recorded_input ? "recorded_input" : "replay";
      j["frames"] = s.steps;
      j["recorded_source"] = s.recorded_source;
      j["created"] = s.created;
      if (!s.warning.empty()) j["warning"] = s.warning;
      break;
  }
  return j;
}

json play(const PlayView& p) {
  json j = {{"playing", p.playing}, {"speed", p.speed}, {"finished", p.finished}, {"mode", p.mode},
            {"recording", p.recording}};
  if (p.loop) j["loop"] = *p.loop;
  j["t"] = p.t;
  if (p.time_range) j["time_range"] = {p.time_range->first, p.time_range->second};
  return j;
}

json hello(const HelloView& v) {
  return {{"type", "hello"},
          {"protocol", kVersion},
          {"program", std::string("encircle ") + ENCIRCLE_VERSION},
          {"source", *v.source},
          {"run", v.run},
          {"gains", gains_to_json(*v.gains)},
          {"gain_catalogue", gain_catalogue(*v.gains)},
          {"gains_outside_proof", *v.gains_outside_proof},
          {"sources", *v.sources},
          {"play", play(v.play)},
          {"can_record", true},
          {"record_format", v.record_format},
          {"limits", {{"max_message_bytes", kMaxMessageBytes}}}};
}

std::string hello_for(const json& hello, bool can_control, bool needs_token, const std::deque<json>& events) {
  json h = hello;
  h["can_control"] = can_control;
  h["needs_token"] = needs_token;
  h["events"] = json(events);
  return dump(h);
}

std::string ack(const json& id, const json& detail) {
  json j = {{"type", "ack"}, {"id", id}};
  for (const auto& [k, v] : detail.items()) j[k] = v;
  return dump(j);
}

std::string ack_with_json(const json& id, const std::string& key, const std::string& json_text) {
  return "{\"id\":" + dump(id) + "," + dump(key) + ":" + json_text + ",\"type\":\"ack\"}";
}

std::string control_ack(const json& id, const std::string& action, std::int64_t k, const PlayView& p,
                        std::optional<double> speed, std::optional<std::size_t> position) {
  json detail = {{"action", action}, {"k", k}, {"play", play(p)}};
  if (speed) detail["speed"] = *speed;
  if (position) detail["position"] = *position;
  return ack(id, detail);
}

std::string gains_ack(const json& id, std::int64_t applied_at_step, const Gains& gains, const std::vector<GainProblem>& list) {
  return ack(id, {{"applied_at_step", applied_at_step}, {"gains", gains_to_json(gains)}, {"problems", problems(list)}});
}

std::string source_ack(const json& id, const json& source, std::int64_t run) {
  return ack(id, {{"source", source}, {"run", run}});
}

std::string auth_ack(const json& id) { return ack(id, {{"can_control", true}}); }

std::string error(const json& id, const std::string& reason) {
  return dump({{"type", "error"}, {"id", id}, {"reason", reason}});
}

std::string event(const json& body) {
  json j = {{"type", "event"}};
  for (const auto& [k, v] : body.items()) j[k] = v;
  return dump(j);
}

json control_event(const std::string& action, std::int64_t k, std::uint64_t by, const PlayView& p, std::int64_t run) {
  return {{"event", "control"}, {"action", action}, {"k", k}, {"by", by}, {"play", play(p)}, {"run", run}};
}

json gains_event(std::int64_t k, const json& changed, const Gains& gains, const std::vector<GainProblem>& list,
                 std::uint64_t by) {
  return {{"event", "gains"}, {"k", k}, {"changed", changed}, {"gains", gains_to_json(gains)},
          {"problems", problems(list)}, {"by", by}};
}

json source_event(std::int64_t k, const json& source, std::int64_t run, std::uint64_t by) {
  return {{"event", "source"}, {"k", k}, {"source", source}, {"run", run}, {"by", by}};
}

json finished_event(std::int64_t k, std::int64_t run) { return {{"event", "finished"}, {"k", k}, {"run", run}}; }

json reset_event(std::int64_t run, const std::string& reason) {
  return {{"event", "reset"}, {"k", 0}, {"run", run}, {"reason", reason}};
}

json recording_started(std::int64_t k, const std::string& file) {
  return {{"event", "recording"}, {"k", k}, {"state", "started"}, {"file", file}};
}

json recording_stopped(std::int64_t k, const std::string& file, std::uint64_t lines, const std::string& reason) {
  json j = {{"event", "recording"}, {"k", k}, {"state", "stopped"}, {"file", file}, {"lines", lines}};
  if (!reason.empty()) j["reason"] = reason;
  return j;
}

json recording_failed(std::int64_t k, const std::string& reason) {
  return {{"event", "recording"}, {"k", k}, {"state", "failed"}, {"reason", reason}};
}

json warning_event(std::int64_t k, const std::string& message) { return {{"event", "warning"}, {"k", k}, {"message", message}}; }

json error_event(std::int64_t k, std::int64_t run, const std::string& message) {
  return {{"event", "error"}, {"k", k}, {"run", run}, {"message", message}};
}

std::string state(const StateView& v) {
  using log_format::vec;
  json j = {{"type", "state"}, {"run", v.run}, {"playing", v.playing}, {"finished", v.finished}, {"speed", v.speed},
            {"length", v.length}, {"server_time_us", v.server_time_us}};
  j["recording"] = v.recording ? json{{"file", v.recording->file}, {"lines", v.recording->lines}} : json(nullptr);
  if (v.replay) {
    const auto& r = *v.replay;
    j["replay"] = {{"mode", r.mode}, {"log", r.log}, {"frames", r.frames}, {"position", r.position},
                   {"first_k", r.first_k}, {"last_k", r.last_k}};
    if (r.loop) j["replay"]["loop"] = *r.loop;
  } else {
    j["replay"] = nullptr;
  }
  j["gains"] = gains_to_json(*v.gains);
  j["gains_outside_proof"] = *v.gains_outside_proof;
  if (!v.source_status.is_null()) j["source_status"] = v.source_status;
  if (!v.frame) {
    j["k"] = nullptr;
    return dump(j);
  }
  const Frame& f = *v.frame;
  const StepResult& r = *v.result;
  j["k"] = r.k;
  j["t"] = r.t;
  j["agents"] = {vec(f.agents[0]), vec(f.agents[1])};
  j["center_estimate"] = vec(r.center_estimate);
  j["displacement_prediction"] = vec(r.displacement_prediction);
  j["radius"] = r.radius;
  j["radius_requirement"] = r.radius_requirement;
  j["upsilon"] = vec(r.upsilon);
  j["errors_from_truth"] = r.errors_from_truth;
  j["as_error"] = vec(r.as_error);
  j["as_error_norm"] = r.as_error.norm();
  j["agent_error_norms"] = {r.agent_errors[0].norm(), r.agent_errors[1].norm()};
  j["clearance"] = number_or_null(r.clearance);
  j["commands"] = {vec(r.commands[0]), vec(r.commands[1])};  // u_i(k) after saturation (18)
  json ranges = json::array();
  // Frame::range_ok indexes the validity flags like the ranges; a frame whose two disagree in size (which the loop
  // rejects) shows no range rather than read past the flags.
  const bool flags_match = f.range_valid.size() == f.ranges.size();
  for (int i = 0; i < 2; ++i) {
    json row = json::array();
    for (std::size_t t = 0; t < f.target_count(); ++t)
      row.push_back(flags_match && f.range_ok(i, t) ? json(f.range(i, t)) : json(nullptr));
    ranges.push_back(std::move(row));
  }
  j["ranges"] = std::move(ranges);  // l_ij(k) as measured; null: missing or unusable
  j["flags"] = log_format::flag_names(r.flags);
  if (f.has_truth) {
    json targets = json::array();
    for (const Vec3& s : f.targets_true) targets.push_back(vec(s));
    j["agents_true"] = {vec(f.agents_true[0]), vec(f.agents_true[1])};
    j["center_true"] = vec(f.center_true);
    j["targets_true"] = std::move(targets);
    j["center_error_norm"] = r.center_error.norm();
  } else {
    j["center_error_norm"] = nullptr;
  }
  if (v.recorded)
    j["recorded"] = {{"center_estimate", vec(v.recorded->center_estimate)}, {"radius", v.recorded->radius},
                     {"as_error_norm", v.recorded->as_error_norm}, {"estimate_difference", v.recorded->estimate_difference}};
  if (v.sensor_faults)
    j["sensor_faults"] = {{"range_frozen_steps", v.sensor_faults->frozen_steps},
                          {"range_jump_steps", v.sensor_faults->jump_steps},
                          {"range_off_track_steps", v.sensor_faults->off_track_steps}};
  std::string text = dump(j);
  if (v.steps) {
    // Spliced in as text: the columns are written by hand (above), and "steps" goes last.
    text.pop_back();
    text += ",\"steps\":{\"k\":";
    k_column(text, *v.steps);
    series_columns(text, *v.steps, kSeriesAll);
    text += "}}";
  }
  return text;
}

std::string sources_event(const std::string& entries_text) {
  return "{\"type\":\"event\",\"event\":\"sources\",\"sources\":" + entries_text + "}";
}

std::string history(const json& id, std::int64_t run, const std::vector<StepRow>& rows, std::uint32_t fields, bool done) {
  std::string out = "{\"type\":\"history\",\"id\":" + dump(id) + ",\"run\":";
  put(out, run);
  out += ",\"done\":";
  out += done ? "true" : "false";
  out += ",\"k\":";
  k_column(out, rows);
  out += ",\"series\":";
  series_object(out, rows, fields);
  out += '}';
  return out;
}

std::string deflate_raw(std::string_view text) {
  namespace zlib = boost::beast::zlib;
  zlib::deflate_stream stream;
  stream.reset(1, 15, 8, zlib::Strategy::normal);
  std::string out(stream.upper_bound(text.size()), '\0');
  zlib::z_params z;
  z.next_in = text.data();
  z.avail_in = text.size();
  z.next_out = out.data();
  z.avail_out = out.size();
  boost::system::error_code ec;
  stream.write(z, zlib::Flush::finish, ec);  // upper_bound() is room for all of it: one call finishes
  out.resize(z.total_out);
  return out;
}

}  // namespace encircle::protocol
