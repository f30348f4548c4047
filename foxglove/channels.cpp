#include "foxglove/channels.h"

#include <cmath>

namespace encircle::foxglove {

using nlohmann::json;

namespace {

// The schemas, written here from the field lists of the Foxglove message reference (the tests check the messages
// against the official schemas of @foxglove/schemas). Foxglove picks a panel by the schema's name; the text tells
// other tools the fields.
json number() { return {{"type", "number"}}; }
json object(json properties) {
  json required = json::array();
  for (const auto& [k, v] : properties.items()) required.push_back(k);
  return {{"type", "object"}, {"properties", std::move(properties)}, {"required", required}};
}
json array_of(json items) { return {{"type", "array"}, {"items", std::move(items)}}; }
json time_schema() {
  return object({{"sec", {{"type", "integer"}, {"minimum", 0}}},
                 {"nsec", {{"type", "integer"}, {"minimum", 0}, {"maximum", 999999999}}}});
}
json vector3_schema() { return object({{"x", number()}, {"y", number()}, {"z", number()}}); }
json pose_schema() {
  return object({{"position", vector3_schema()},
                 {"orientation", object({{"x", number()}, {"y", number()}, {"z", number()}, {"w", number()}})}});
}
json color_schema() { return object({{"r", number()}, {"g", number()}, {"b", number()}, {"a", number()}}); }

std::string scene_update_schema() {
  const json sphere = object({{"pose", pose_schema()}, {"size", vector3_schema()}, {"color", color_schema()}});
  const json cylinder = object({{"pose", pose_schema()}, {"size", vector3_schema()}, {"bottom_scale", number()},
                                {"top_scale", number()}, {"color", color_schema()}});
  const json line = object({{"type", {{"type", "integer"}, {"enum", {0, 1, 2}}}}, {"pose", pose_schema()},
                            {"thickness", number()}, {"scale_invariant", {{"type", "boolean"}}},
                            {"points", array_of(vector3_schema())}, {"color", color_schema()},
                            {"colors", array_of(color_schema())}, {"indices", array_of({{"type", "integer"}})}});
  json entity = object({{"timestamp", time_schema()}, {"frame_id", {{"type", "string"}}}, {"id", {{"type", "string"}}},
                        {"lifetime", time_schema()}, {"frame_locked", {{"type", "boolean"}}},
                        {"metadata", array_of(object({{"key", {{"type", "string"}}}, {"value", {{"type", "string"}}}}))},
                        {"arrows", {{"type", "array"}}}, {"cubes", {{"type", "array"}}}, {"spheres", array_of(sphere)},
                        {"cylinders", array_of(cylinder)}, {"lines", array_of(line)}, {"triangles", {{"type", "array"}}},
                        {"texts", {{"type", "array"}}}, {"models", {{"type", "array"}}}});
  const json deletion = object({{"timestamp", time_schema()}, {"type", {{"type", "integer"}, {"enum", {0, 1}}}},
                                {"id", {{"type", "string"}}}});
  json s = object({{"deletions", array_of(deletion)}, {"entities", array_of(entity)}});
  s["title"] = "foxglove.SceneUpdate";
  return s.dump();
}

std::string poses_schema() {
  json s = object({{"timestamp", time_schema()}, {"frame_id", {{"type", "string"}}}, {"poses", array_of(pose_schema())}});
  s["title"] = "foxglove.PosesInFrame";
  return s.dump();
}

std::string state_schema() {
  const json nullable = {{"type", {"number", "null"}}};
  json s = object({{"k", {{"type", "integer"}}}, {"t", number()}, {"radius", number()}, {"radius_requirement", number()},
                   {"as_error_norm", number()}, {"agent_error_norms", array_of(number())},
                   {"center_error_norm", nullable}, {"clearance", nullable}, {"psi", nullable},
                   {"center_estimate", vector3_schema()}, {"displacement_prediction", vector3_schema()},
                   {"upsilon", vector3_schema()}, {"agents", array_of(vector3_schema())},
                   {"commands", array_of(vector3_schema())}, {"ranges", array_of(nullable)},
                   {"errors_from_truth", {{"type", "boolean"}}}, {"flags", array_of({{"type", "string"}})}});
  s["title"] = "encircle.State";
  s["description"] = "One step of encircle's loop (docs/foxglove.md): lengths in metres, t in seconds";
  return s.dump();
}

std::string event_schema() {
  json s = object({{"k", {{"type", "integer"}}}, {"t", number()}, {"kind", {{"type", "string"}}}, {"detail", {{"type", "object"}}}});
  s["title"] = "encircle.Event";
  return s.dump();
}

json vec(const Vec3& v) { return {{"x", v.x()}, {"y", v.y()}, {"z", v.z()}}; }
/// What a scene draws, to 0.1 mm: a drawing needs no more, and 17 digits a coordinate made the scene most of a file.
double drawn(double x) { return std::isfinite(x) ? std::round(x * 1e4) / 1e4 : 0.0; }
json drawn(const Vec3& v) { return {{"x", drawn(v.x())}, {"y", drawn(v.y())}, {"z", drawn(v.z())}}; }
json or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }
json pose(const Vec3& p) { return {{"position", drawn(p)}, {"orientation", {{"x", 0}, {"y", 0}, {"z", 0}, {"w", 1}}}}; }
json color(double r, double g, double b, double a = 1.0) { return {{"r", r}, {"g", g}, {"b", b}, {"a", a}}; }

json entity(const json& stamp, const std::string& id) {
  return {{"timestamp", stamp}, {"frame_id", "world"}, {"id", id}, {"lifetime", time(0)}, {"frame_locked", false},
          {"metadata", json::array()}, {"arrows", json::array()}, {"cubes", json::array()}, {"spheres", json::array()},
          {"cylinders", json::array()}, {"lines", json::array()}, {"triangles", json::array()}, {"texts", json::array()},
          {"models", json::array()}};
}
json sphere(const Vec3& at, double diameter, const json& c) {
  return {{"pose", pose(at)}, {"size", {{"x", diameter}, {"y", diameter}, {"z", diameter}}}, {"color", c}};
}
json line(int type, json points, double thickness, const json& c) {
  return {{"type", type}, {"pose", pose(Vec3::Zero())}, {"thickness", thickness}, {"scale_invariant", false},
          {"points", std::move(points)}, {"color", c}, {"colors", json::array()}, {"indices", json::array()}};
}

// The dashboard's colours: agent 1 blue, agent 2 red, targets grey, the estimate orange, the truth green.
const json kAgent[2] = {color(0.12, 0.42, 0.85), color(0.84, 0.19, 0.16)};
const json kTarget = color(0.34, 0.38, 0.42);
const json kEstimate = color(0.85, 0.45, 0.05);
const json kTruth = color(0.13, 0.55, 0.24);

}  // namespace

json time(double seconds) {
  const std::uint64_t ns = nanoseconds(seconds);
  return {{"sec", ns / 1'000'000'000u}, {"nsec", ns % 1'000'000'000u}};
}

std::uint64_t nanoseconds(double seconds) {
  if (!(seconds > 0)) return 0;
  if (seconds > 1.8e10) return 18'000'000'000'000'000'000u;  // past 570 years: held, as a uint64 of ns must be
  return static_cast<std::uint64_t>(std::llround(seconds * 1e9));
}

const std::vector<Topic>& topics() {
  static const std::vector<Topic> all = {
      {"/state", "encircle.State", state_schema()},
      {"/scene", "foxglove.SceneUpdate", scene_update_schema()},
      {"/agents", "foxglove.PosesInFrame", poses_schema()},
      {"/targets", "foxglove.PosesInFrame", poses_schema()},
      {"/events", "encircle.Event", event_schema()},
  };
  return all;
}

json state(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names) {
  json ranges = json::array();
  for (int i = 0; i < 2; ++i)
    for (std::size_t j = 0; j < f.target_count(); ++j) ranges.push_back(f.range_ok(i, j) ? json(f.range(i, j)) : json(nullptr));
  const auto& agents = f.has_truth ? f.agents_true : f.agents;
  return {{"k", f.k},
          {"t", f.t},
          {"radius", r.radius},
          {"radius_requirement", r.radius_requirement},
          {"as_error_norm", r.as_error.norm()},
          {"agent_error_norms", {r.agent_errors[0].norm(), r.agent_errors[1].norm()}},
          {"center_error_norm", f.has_truth ? json(r.center_error.norm()) : json(nullptr)},
          {"clearance", or_null(r.clearance)},
          {"psi", or_null(r.psi)},
          {"center_estimate", vec(r.center_estimate)},
          {"displacement_prediction", vec(r.displacement_prediction)},
          {"upsilon", vec(r.upsilon)},
          {"agents", {vec(agents[0]), vec(agents[1])}},
          {"commands", {vec(r.commands[0]), vec(r.commands[1])}},
          {"ranges", std::move(ranges)},
          {"errors_from_truth", r.errors_from_truth},
          {"flags", flag_names}};
}

json scene(const Frame& f, const StepResult& r, const SceneStyle& style) {
  const json stamp = time(f.t);
  const auto& agents = f.has_truth ? f.agents_true : f.agents;
  json entities = json::array();
  for (int i = 0; i < 2; ++i) {
    json e = entity(stamp, "agent" + std::to_string(i + 1));
    e["spheres"].push_back(sphere(agents[i], 0.25, kAgent[i]));
    // Its point on the circle: agent 1 goes to C_hat - Upsilon, agent 2 to C_hat + Upsilon (18).
    const Vec3 point = i == 0 ? Vec3(r.center_estimate - r.upsilon) : Vec3(r.center_estimate + r.upsilon);
    json hollow = kAgent[i];
    hollow["a"] = 0.35;
    e["spheres"].push_back(sphere(point, 0.18, hollow));
    entities.push_back(std::move(e));
  }
  json targets = entity(stamp, "targets");
  for (const Vec3& s : f.targets_true) {
    targets["spheres"].push_back(sphere(s, 0.2, kTarget));
    json disc = {{"pose", pose(s)}, {"size", {{"x", 2 * style.b}, {"y", 2 * style.b}, {"z", 0.01}}},
                 {"bottom_scale", 1}, {"top_scale", 1}, {"color", color(0.34, 0.38, 0.42, 0.12)}};
    targets["cylinders"].push_back(std::move(disc));
  }
  entities.push_back(std::move(targets));
  json centre = entity(stamp, "center");
  centre["spheres"].push_back(sphere(r.center_estimate, 0.12, kEstimate));
  if (f.has_truth) centre["spheres"].push_back(sphere(f.center_true, 0.12, kTruth));
  json circle = json::array();
  const std::size_t n = std::max<std::size_t>(style.circle_points, 64);
  for (std::size_t p = 0; p < n; ++p) {
    const double a = 2 * M_PI * static_cast<double>(p) / static_cast<double>(n);
    circle.push_back(drawn(Vec3(r.center_estimate + r.radius * Vec3(std::cos(a), std::sin(a), 0))));
  }
  centre["lines"].push_back(line(1, std::move(circle), 0.03, kEstimate));  // 1: a closed loop
  entities.push_back(std::move(centre));
  return {{"deletions", json::array()}, {"entities", std::move(entities)}};
}

json agent_poses(const Frame& f) {
  const auto& agents = f.has_truth ? f.agents_true : f.agents;
  return {{"timestamp", time(f.t)}, {"frame_id", "world"}, {"poses", {pose(agents[0]), pose(agents[1])}}};
}

json target_poses(const Frame& f) {
  json poses = json::array();
  for (const Vec3& s : f.targets_true) poses.push_back(pose(s));
  return {{"timestamp", time(f.t)}, {"frame_id", "world"}, {"poses", std::move(poses)}};
}

json event(std::int64_t k, double t, const std::string& kind, const json& detail) {
  return {{"k", k}, {"t", t}, {"kind", kind}, {"detail", detail.is_object() ? detail : json::object()}};
}

}  // namespace encircle::foxglove
