#include "server/protocol.h"

#include "replay/log_format.h"
#include "sensors/scenario.h"

#include <cmath>

namespace encircle::protocol {

using nlohmann::json;

namespace {

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

Parsed fail(json id, std::string reason) { return Parsed{std::nullopt, std::move(id), std::move(reason)}; }

const char* kTypes = "set_gains, control, select_source, list, auth";
const char* kActions = "play, pause, step, reset, speed, seek, loop, record";

}  // namespace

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
  auto allow = [&](std::initializer_list<const char*> keys) -> std::string {
    for (const auto& [key, value] : j.items()) {
      bool ok = key == "type" || key == "id";
      for (const char* k : keys) ok = ok || key == k;
      if (!ok) return "unknown key \"" + key + "\" in " + type;
    }
    return "";
  };
  Command c;
  c.id = id;
  if (type == "set_gains") {
    if (auto e = allow({"gains"}); !e.empty()) return fail(id, e);
    if (!j.contains("gains") || !j["gains"].is_object() || j["gains"].empty())
      return fail(id, "set_gains needs \"gains\": an object of {name: value}, e.g. {\"beta\": -0.7}");
    c.type = Command::Type::set_gains;
    c.gains = j["gains"];
  } else if (type == "control") {
    if (auto e = allow({"action", "value", "time"}); !e.empty()) return fail(id, e);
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
    } else {
      return fail(id, "unknown action \"" + a + "\" (one of " + kActions + ")");
    }
    const bool takes_value = c.action == Command::Action::speed || c.action == Command::Action::seek ||
                             c.action == Command::Action::loop || c.action == Command::Action::record;
    if (!takes_value && j.contains("value")) return fail(id, "\"value\" does not belong to the " + a + " action");
    if (c.action != Command::Action::seek && j.contains("time")) return fail(id, "\"time\" belongs to the seek action only");
  } else if (type == "select_source") {
    if (auto e = allow({"source"}); !e.empty()) return fail(id, e);
    if (!j.contains("source") || !j["source"].is_object())
      return fail(id, "select_source needs \"source\", e.g. {\"kind\": \"scenario\", \"name\": \"paper-drift\"}");
    c.type = Command::Type::select_source;
    c.source = j["source"];
  } else if (type == "list") {
    if (auto e = allow({}); !e.empty()) return fail(id, e);
    c.type = Command::Type::list;
  } else if (type == "auth") {
    if (auto e = allow({"token"}); !e.empty()) return fail(id, e);
    if (!j.contains("token") || !j["token"].is_string()) return fail(id, "auth needs \"token\": a string");
    c.type = Command::Type::auth;
    c.token = j["token"];
  } else {
    return fail(id, "unknown type \"" + type + "\" (one of " + kTypes + ")");
  }
  return Parsed{std::move(c), id, ""};
}

double command_cost(const Parsed& parsed) {
  if (!parsed.command) return 1.0;
  switch (parsed.command->type) {
    case Command::Type::list:
    case Command::Type::auth: return 5.0;
    case Command::Type::select_source: return 10.0;
    case Command::Type::set_gains:
    case Command::Type::control: return 1.0;
  }
  return 1.0;
}

std::string ack(const json& id, const json& detail) {
  json j = {{"type", "ack"}, {"id", id}};
  for (const auto& [k, v] : detail.items()) j[k] = v;
  return dump(j);
}

std::string ack_with_json(const json& id, const std::string& key, const std::string& json_text) {
  return "{\"id\":" + dump(id) + "," + dump(key) + ":" + json_text + ",\"type\":\"ack\"}";
}

std::string error(const json& id, const std::string& reason) {
  return dump({{"type", "error"}, {"id", id}, {"reason", reason}});
}

std::string event(const json& body) {
  json j = {{"type", "event"}};
  for (const auto& [k, v] : body.items()) j[k] = v;
  return dump(j);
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

std::string state(const StateView& v) {
  using log_format::vec;
  json j = {{"type", "state"},     {"playing", v.playing}, {"finished", v.finished},
            {"speed", v.speed},    {"length", v.length},   {"server_time_us", v.server_time_us},
            {"recording", v.recording}, {"replay", v.replay}};
  j["gains"] = gains_to_json(*v.gains);
  j["gains_outside_proof"] = *v.gains_outside_proof;
  if (!v.source_status.is_null()) j["source_status"] = v.source_status;
  if (!v.frame) {
    j["k"] = nullptr;
    return dump(j);
  }
  const Frame& f = *v.frame;
  const StepResult& r = *v.result;
  auto norm_or_null = [](double x) { return std::isfinite(x) ? json(x) : json(nullptr); };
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
  j["clearance"] = norm_or_null(r.clearance);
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
  if (!v.recorded.is_null()) j["recorded"] = v.recorded;
  if (!v.sensor_faults.is_null()) j["sensor_faults"] = v.sensor_faults;
  return dump(j);
}

}  // namespace encircle::protocol
