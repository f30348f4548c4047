#include "replay/log_format.h"

#include "json/json_read.h"
#include "sensors/scenario.h"

#include <chrono>
#include <cmath>
#include <ctime>

namespace encircle::log_format {

using nlohmann::json;
using json_read::Error;

json vec(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

namespace {

json pair(const std::array<Vec3, 2>& a) { return json::array({vec(a[0]), vec(a[1])}); }
json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json matrix(const Mat3& m) { return json::array({vec(m.row(0)), vec(m.row(1)), vec(m.row(2))}); }

const std::pair<std::uint32_t, const char*> kFlagNames[] = {
    {kMeasurementUsed, "measurement_used"},   {kFwnnTrained, "fwnn_trained"},
    {kRadiusHeld, "radius_held"},             {kAgent1Saturated, "agent1_saturated"},
    {kAgent2Saturated, "agent2_saturated"},   {kClearanceUnderB, "clearance_under_b"},
    {kFwnnStepConditionViolated, "fwnn_step_condition_violated"}, {kInputRejected, "input_rejected"},
    {kRangeFrozen, "range_frozen"},           {kRangeJump, "range_jump"},
    {kRadiusBound, "radius_bound"},           {kPartialRanges, "partial_ranges"},
    {kRadiusGuarded, "radius_guarded"},       {kClearanceNotAssured, "clearance_not_assured"},
    {kSteeredClear, "steered_clear"},         {kGeofenced, "geofenced"},
    {kRangeAgeCorrected, "range_age_corrected"},
    {kRangeOffTrack, "range_off_track"},
};

// Reading helpers: each names the JSON path of what it reads.
const json& field(const json& j, const char* key, const std::string& path) {
  if (!j.contains(key)) throw Error(path, std::string("missing \"") + key + "\"");
  return j[key];
}
std::string sub(const std::string& path, const char* key) { return json_read::child(path, key); }
double number_or_nan(const json& j, const std::string& path) {
  return j.is_null() ? std::numeric_limits<double>::quiet_NaN() : json_read::number(j, path);
}
std::array<Vec3, 2> read_pair(const json& j, const char* key, const std::string& path) {
  const json& a = json_read::array(field(j, key, path), sub(path, key), 2, 2);
  return {json_read::vec3(a[0], json_read::index(sub(path, key), 0)), json_read::vec3(a[1], json_read::index(sub(path, key), 1))};
}
Vec3 read_vec(const json& j, const char* key, const std::string& path) { return json_read::vec3(field(j, key, path), sub(path, key)); }

}  // namespace

std::vector<std::string> flag_names(std::uint32_t flags) {
  std::vector<std::string> out;
  for (const auto& [bit, name] : kFlagNames)
    if (flags & bit) out.emplace_back(name);
  return out;
}

std::uint32_t flag_bits(const std::vector<std::string>& names) {
  std::uint32_t bits = 0;
  for (const auto& n : names)
    for (const auto& [bit, name] : kFlagNames)
      if (n == name) bits |= bit;
  return bits;
}

std::string utc_now_iso8601() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

Line header(const Header& h) {
  Line j;
  j["type"] = "header";
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["program"] = h.program;
  j["created"] = h.created;
  j["source"] = h.source;
  j["scenario"] = h.scenario;
  j["gains"] = gains_to_json(h.gains);
  j["estimator"] = choice_name(h.gains.estimator);  // also in gains; here for a reader skimming the header
  j["targets"] = h.targets;
  j["dt"] = h.dt;
  j["setup"] = {{"center_estimate", vec(h.setup.center_estimate)}, {"target_weights", h.setup.target_weights}};
  return j;
}

Header simulation_header(const Scenario& s, std::uint64_t seed, const std::string& scenario_path) {
  Header h;
  h.program = std::string("encircle ") + ENCIRCLE_VERSION;
  h.created = utc_now_iso8601();
  h.source = {{"kind", "simulator"}, {"scenario", scenario_path}, {"seed", seed}};
  h.scenario = s.document;
  h.gains = s.gains;
  h.targets = s.targets.size();
  h.dt = s.dt;
  h.setup = {s.center_estimate, s.target_weights()};
  return h;
}

Header rig_header(const Rig& rig, const std::string& rig_path) {
  Header h;
  h.program = std::string("encircle ") + ENCIRCLE_VERSION;
  h.created = utc_now_iso8601();
  h.source = {{"kind", "rig"}, {"rig", rig_path}, {"type", rig.type == Rig::Type::camera ? "camera" : "pose_stream"},
              {"document", rig.document}};
  h.gains = rig.gains;
  h.targets = rig.target_bodies.size();
  h.dt = rig.dt;
  h.setup = {rig.center_estimate, std::vector<double>(h.targets, 1.0 / static_cast<double>(h.targets))};
  return h;
}

Header recorded_input_header(const Header& recorded, const std::string& log_path) {
  Header h;
  h.program = std::string("encircle ") + ENCIRCLE_VERSION;
  h.created = utc_now_iso8601();
  h.source = {{"kind", "recorded_input"}, {"log", log_path}};
  h.targets = recorded.targets;
  h.dt = recorded.dt;
  h.setup = recorded.setup;
  h.gains = recorded.gains;
  return h;
}

Line frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof) {
  const std::size_t m = f.target_count();
  json ranges = json::array();
  for (int i = 0; i < 2; ++i) {
    json row = json::array();
    for (std::size_t j = 0; j < m; ++j) row.push_back(f.range_ok(i, j) ? json(f.range(i, j)) : json(nullptr));
    ranges.push_back(std::move(row));
  }
  Line j;
  j["type"] = "frame";
  j["k"] = f.k;
  j["t"] = f.t;
  j["agents"] = pair(f.agents);
  j["displacements"] = pair(f.displacements);
  j["ranges"] = std::move(ranges);
  j["center_estimate"] = vec(r.center_estimate);
  j["displacement_prediction"] = vec(r.displacement_prediction);
  j["psi"] = number_or_null(r.psi);
  j["dpsi"] = number_or_null(r.displacement_output);
  j["radius"] = r.radius;
  j["radius_requirement"] = r.radius_requirement;
  j["upsilon"] = vec(r.upsilon);
  j["commands"] = pair(r.commands);
  j["errors_from_truth"] = r.errors_from_truth;
  j["as_error"] = vec(r.as_error);
  j["agent_errors"] = pair(r.agent_errors);
  j["clearance"] = number_or_null(r.clearance);
  j["covariance"] = matrix(r.covariance);
  j["flags"] = flag_names(r.flags);
  j["gains_outside_proof"] = gains_outside_proof;
  if (f.has_truth) {
    json targets = json::array();
    for (const Vec3& s : f.targets_true) targets.push_back(vec(s));
    j["agents_true"] = pair(f.agents_true);
    j["center_true"] = vec(f.center_true);
    j["center_displacement_true"] = vec(f.center_displacement_true);
    j["targets_true"] = std::move(targets);
    j["center_error"] = vec(r.center_error);
    j["displacement_error"] = vec(r.displacement_error);
  }
  if (f.detections.size() == 2 * m) {
    // A camera sensor's findings per range: seen, markers found, their mean reprojection error [px].
    json seen = json::array(), faces = json::array(), error = json::array();
    for (int i = 0; i < 2; ++i) {
      json s = json::array(), n = json::array(), e = json::array();
      for (std::size_t t = 0; t < m; ++t) {
        const RangeDetection& d = f.detections[i * m + t];
        s.push_back(d.seen != 0);
        n.push_back(d.faces);
        e.push_back(d.seen ? json(std::round(d.reprojection_error * 1000.0) / 1000.0) : json(nullptr));
      }
      seen.push_back(std::move(s));
      faces.push_back(std::move(n));
      error.push_back(std::move(e));
    }
    j["camera"] = {{"seen", std::move(seen)}, {"markers", std::move(faces)}, {"reprojection_px", std::move(error)}};
  }
  if (f.range_age != 0) j["range_age"] = f.range_age;
  if (f.range_age_spread != 0) j["range_age_spread"] = f.range_age_spread;
  return j;
}

Line event(std::int64_t k, const std::string& kind, const json& detail) {
  Line j;
  j["type"] = "event";
  j["k"] = k;
  j["event"] = kind;
  if (detail.is_object())
    for (const auto& [key, value] : detail.items())
      if (key != "type" && key != "k" && key != "event") j[key] = value;
  return j;
}

Header parse_header(const json& j) {
  const std::string p = "header";
  auto text = [&](const char* key) -> std::string {  // an optional string; any other type is named
    if (!j.contains(key)) return "";
    if (!j[key].is_string()) throw Error(sub(p, key), "expected a string, got " + json_read::type_name(j[key]));
    return j[key].get<std::string>();
  };
  if (!j.is_object() || !j.contains("type") || j["type"] != "header" || !j.contains("format") || j["format"] != kFormat)
    throw Error("", "not an encircle log: the first line is not {\"type\": \"header\", \"format\": \"encircle-log\", ...}");
  const json& version = field(j, "version", p);
  if (!version.is_number_integer()) throw Error(sub(p, "version"), "expected an integer");
  if (version.get<int>() > kVersion)
    throw Error(sub(p, "version"), "log format version " + version.dump() + " is newer than this program reads (" +
                                      std::to_string(kVersion) + "); use a newer encircle");
  Header h;
  h.program = text("program");
  h.created = text("created");
  h.source = j.value("source", json::object());
  h.scenario = j.value("scenario", json(nullptr));
  h.gains = parse_gains(field(j, "gains", p), sub(p, "gains"), Gains{});
  const json& targets = field(j, "targets", p);
  if (!targets.is_number_unsigned() || targets.get<std::size_t>() < 1 || targets.get<std::size_t>() > kMaxTargets)
    throw Error(sub(p, "targets"), "expected a target count 1.." + std::to_string(kMaxTargets));
  h.targets = targets.get<std::size_t>();
  h.dt = json_read::number(field(j, "dt", p), sub(p, "dt"));
  if (!(h.dt >= kMinStepSeconds && h.dt <= kMaxStepSeconds))
    throw Error(sub(p, "dt"), json_read::format_number(h.dt) + " s per step is outside [" +
                                  json_read::format_number(kMinStepSeconds) + ", " +
                                  json_read::format_number(kMaxStepSeconds) + "] s");
  const std::string sp = sub(p, "setup");
  const json& setup = field(j, "setup", p);
  h.setup.center_estimate = read_vec(setup, "center_estimate", sp);
  const json& w = json_read::array(field(setup, "target_weights", sp), sub(sp, "target_weights"), h.targets, h.targets);
  for (std::size_t i = 0; i < w.size(); ++i) h.setup.target_weights.push_back(json_read::number(w[i], json_read::index(sub(sp, "target_weights"), i)));
  return h;
}

void parse_frame(const json& j, std::size_t targets, Record& out) {
  const std::string p = "frame";
  Frame& f = out.frame;
  StepResult& r = out.result;
  const json& k = field(j, "k", p);
  if (!k.is_number_integer()) throw Error(sub(p, "k"), "expected an integer step");
  f.k = r.k = k.get<std::int64_t>();
  f.t = r.t = json_read::number(field(j, "t", p), sub(p, "t"));
  f.agents = read_pair(j, "agents", p);
  f.displacements = read_pair(j, "displacements", p);
  const json& ranges = json_read::array(field(j, "ranges", p), sub(p, "ranges"), 2, 2);
  f.ranges.resize(2 * targets);
  f.range_valid.resize(2 * targets);
  for (int i = 0; i < 2; ++i) {
    const std::string rp = json_read::index(sub(p, "ranges"), i);
    const json& row = ranges[i];
    if (!row.is_array() || row.size() != targets)
      throw Error(rp, "expected " + std::to_string(targets) + " ranges (the header's target count), got " +
                          (row.is_array() ? std::to_string(row.size()) : json_read::type_name(row)));
    for (std::size_t t = 0; t < targets; ++t) {
      const double v = number_or_nan(row[t], json_read::index(rp, t));
      f.ranges[i * targets + t] = v;
      f.range_valid[i * targets + t] = row[t].is_null() ? 0 : 1;
    }
  }
  r.center_estimate = read_vec(j, "center_estimate", p);
  r.displacement_prediction = read_vec(j, "displacement_prediction", p);
  r.psi = number_or_nan(field(j, "psi", p), sub(p, "psi"));
  r.displacement_output = number_or_nan(field(j, "dpsi", p), sub(p, "dpsi"));
  r.radius = json_read::number(field(j, "radius", p), sub(p, "radius"));
  r.radius_requirement = json_read::number(field(j, "radius_requirement", p), sub(p, "radius_requirement"));
  r.upsilon = read_vec(j, "upsilon", p);
  r.commands = read_pair(j, "commands", p);
  const json& from_truth = field(j, "errors_from_truth", p);
  if (!from_truth.is_boolean()) throw Error(sub(p, "errors_from_truth"), "expected true or false");
  r.errors_from_truth = from_truth.get<bool>();
  r.as_error = read_vec(j, "as_error", p);
  r.agent_errors = read_pair(j, "agent_errors", p);
  const json& clearance = field(j, "clearance", p);
  r.clearance = clearance.is_null() ? std::numeric_limits<double>::infinity() : json_read::number(clearance, sub(p, "clearance"));
  const json& cov = json_read::array(field(j, "covariance", p), sub(p, "covariance"), 3, 3);
  for (int row = 0; row < 3; ++row) r.covariance.row(row) = json_read::vec3(cov[row], json_read::index(sub(p, "covariance"), row));
  const json& flags = field(j, "flags", p);
  if (!flags.is_array()) throw Error(sub(p, "flags"), "expected an array of names");
  std::vector<std::string> names;
  for (const auto& n : flags)
    if (n.is_string()) names.push_back(n.get<std::string>());
  r.flags = flag_bits(names);
  out.gains_outside_proof.clear();
  for (const auto& n : j.value("gains_outside_proof", json::array()))
    if (n.is_string()) out.gains_outside_proof.push_back(n.get<std::string>());
  f.has_truth = j.contains("center_true");
  if (f.has_truth) {
    f.agents_true = read_pair(j, "agents_true", p);
    f.center_true = read_vec(j, "center_true", p);
    f.center_displacement_true = read_vec(j, "center_displacement_true", p);
    const json& ts = json_read::array(field(j, "targets_true", p), sub(p, "targets_true"), targets, targets);
    f.targets_true.resize(targets);
    for (std::size_t t = 0; t < targets; ++t) f.targets_true[t] = json_read::vec3(ts[t], json_read::index(sub(p, "targets_true"), t));
    r.center_error = read_vec(j, "center_error", p);
    r.displacement_error = read_vec(j, "displacement_error", p);
  } else {
    f.agents_true = {Vec3::Zero(), Vec3::Zero()};
    f.targets_true.clear();
    f.center_true = f.center_displacement_true = Vec3::Zero();
    r.center_error = r.displacement_error = Vec3::Zero();
  }
  f.range_age = 0;
  if (j.contains("range_age")) {
    const json& age = j["range_age"];
    if (!age.is_number_integer() || age.get<std::int64_t>() < 0 || age.get<std::int64_t>() > kMaxRangeAge)
      throw Error(sub(p, "range_age"), "expected the ranges' age in steps, 0.." + std::to_string(kMaxRangeAge));
    f.range_age = age.get<int>();
  }
  f.range_age_spread = 0;
  if (j.contains("range_age_spread")) {
    const json& spread = j["range_age_spread"];
    if (!spread.is_number_integer() || spread.get<std::int64_t>() < 0 || spread.get<std::int64_t>() > kMaxRangeAge)
      throw Error(sub(p, "range_age_spread"),
                  "expected how many steps either way range_age may be off, 0.." + std::to_string(kMaxRangeAge));
    f.range_age_spread = spread.get<int>();
  }
  f.detections.clear();
  if (j.contains("camera")) {
    const std::string cp = sub(p, "camera");
    const json& camera = j["camera"];
    if (!camera.is_object()) throw Error(cp, "expected an object with seen, markers and reprojection_px");
    f.detections.resize(2 * targets);
    for (const char* key : {"seen", "markers", "reprojection_px"}) {
      const json& rows = json_read::array(field(camera, key, cp), sub(cp, key), 2, 2);
      for (int i = 0; i < 2; ++i) {
        const std::string rp = json_read::index(sub(cp, key), i);
        const json& row = json_read::array(rows[i], rp, targets, targets);
        for (std::size_t t = 0; t < targets; ++t) {
          RangeDetection& d = f.detections[i * targets + t];
          const json& v = row[t];
          const std::string at = json_read::index(rp, t);
          if (key[0] == 's') {
            if (!v.is_boolean()) throw Error(at, "expected true or false");
            d.seen = v.get<bool>() ? 1 : 0;
          } else if (key[0] == 'm') {
            if (!v.is_number_integer() || v.get<std::int64_t>() < 0 || v.get<std::int64_t>() > 255)
              throw Error(at, "expected a count of markers in 0..255");
            d.faces = static_cast<std::uint8_t>(v.get<int>());
          } else {
            d.reprojection_error = v.is_null() ? 0.f : static_cast<float>(json_read::number(v, at));
          }
        }
      }
    }
  }
}

}  // namespace encircle::log_format
