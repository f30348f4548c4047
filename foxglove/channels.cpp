#include "foxglove/channels.h"

#include <charconv>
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

std::string compressed_image_schema() {
  json s = object({{"timestamp", time_schema()}, {"frame_id", {{"type", "string"}}},
                   {"data", {{"type", "string"}, {"contentEncoding", "base64"}}}, {"format", {{"type", "string"}}}});
  s["title"] = "foxglove.CompressedImage";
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

// ---- messages, written as text: a scene is some 200 numbers, and nlohmann trees of them cost five times the
// reading of the log frame they come from ----

/// Appends JSON text. Numbers in their shortest exact form; a scene's coordinates to 0.1 mm (a drawing needs no
/// more, and 17 digits a coordinate made the scene most of a file); NaN and infinities as null.
struct Text {
  std::string out;
  Text& raw(std::string_view s) {
    out += s;
    return *this;
  }
  Text& num(double x) {
    if (!std::isfinite(x)) return raw("null");
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, x);
    out.append(buf, r.ptr);
    return *this;
  }
  Text& integer(std::int64_t x) {
    char buf[24];
    const auto r = std::to_chars(buf, buf + sizeof buf, x);
    out.append(buf, r.ptr);
    return *this;
  }
  Text& drawn(double x) { return num(std::isfinite(x) ? std::round(x * 1e4) / 1e4 : 0.0); }
  Text& vec(const Vec3& v) { return raw("{\"x\":").num(v.x()).raw(",\"y\":").num(v.y()).raw(",\"z\":").num(v.z()).raw("}"); }
  Text& point(const Vec3& v) {
    return raw("{\"x\":").drawn(v.x()).raw(",\"y\":").drawn(v.y()).raw(",\"z\":").drawn(v.z()).raw("}");
  }
  Text& pose(const Vec3& p) { return raw("{\"position\":").point(p).raw(",\"orientation\":{\"x\":0,\"y\":0,\"z\":0,\"w\":1}}"); }
  Text& time(double seconds) {
    const std::uint64_t ns = nanoseconds(seconds);
    return raw("{\"sec\":").integer(static_cast<std::int64_t>(ns / 1'000'000'000u))
        .raw(",\"nsec\":").integer(static_cast<std::int64_t>(ns % 1'000'000'000u)).raw("}");
  }
  Text& str(std::string_view s) {  // names of flags and entities: plain ASCII, nothing to escape
    return raw("\"").raw(s).raw("\"");
  }
};

struct Color {
  double r, g, b, a = 1.0;
};
void color(Text& t, const Color& c) {
  t.raw("{\"r\":").num(c.r).raw(",\"g\":").num(c.g).raw(",\"b\":").num(c.b).raw(",\"a\":").num(c.a).raw("}");
}

// The dashboard's colours: agent 1 blue, agent 2 red, targets grey, the estimate orange, the truth green.
constexpr Color kAgent[2] = {{0.12, 0.42, 0.85}, {0.84, 0.19, 0.16}};
constexpr Color kTarget = {0.34, 0.38, 0.42};
constexpr Color kDisc = {0.34, 0.38, 0.42, 0.12};
constexpr Color kEstimate = {0.85, 0.45, 0.05};
constexpr Color kTruth = {0.13, 0.55, 0.24};

void sphere(Text& t, const Vec3& at, double diameter, const Color& c) {
  t.raw("{\"pose\":").pose(at).raw(",\"size\":{\"x\":").num(diameter).raw(",\"y\":").num(diameter).raw(",\"z\":").num(diameter)
      .raw("},\"color\":");
  color(t, c);
  t.raw("}");
}

/// One SceneEntity: every field the schema requires; `spheres`, `cylinders` and `lines` filled by the callers.
template <class Spheres, class Cylinders, class Lines>
void entity(Text& t, const std::string& stamp, std::string_view id, Spheres spheres, Cylinders cylinders, Lines lines) {
  t.raw("{\"timestamp\":").raw(stamp).raw(",\"frame_id\":\"world\",\"id\":").str(id)
      .raw(",\"lifetime\":{\"sec\":0,\"nsec\":0},\"frame_locked\":false,\"metadata\":[],\"arrows\":[],\"cubes\":[],\"spheres\":[");
  spheres();
  t.raw("],\"cylinders\":[");
  cylinders();
  t.raw("],\"lines\":[");
  lines();
  t.raw("],\"triangles\":[],\"texts\":[],\"models\":[]}");
}

}  // namespace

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
      {"/agent1/image", "foxglove.CompressedImage", compressed_image_schema()},
      {"/agent2/image", "foxglove.CompressedImage", compressed_image_schema()},
  };
  return all;
}

std::string state(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names) {
  const auto& agents = f.has_truth ? f.agents_true : f.agents;
  Text t;
  t.out.reserve(900);
  t.raw("{\"k\":").integer(f.k).raw(",\"t\":").num(f.t).raw(",\"radius\":").num(r.radius)
      .raw(",\"radius_requirement\":").num(r.radius_requirement).raw(",\"as_error_norm\":").num(r.as_error.norm())
      .raw(",\"agent_error_norms\":[").num(r.agent_errors[0].norm()).raw(",").num(r.agent_errors[1].norm())
      .raw("],\"center_error_norm\":");
  if (f.has_truth) t.num(r.center_error.norm());
  else t.raw("null");
  t.raw(",\"clearance\":").num(r.clearance).raw(",\"psi\":").num(r.psi)
      .raw(",\"center_estimate\":").vec(r.center_estimate).raw(",\"displacement_prediction\":").vec(r.displacement_prediction)
      .raw(",\"upsilon\":").vec(r.upsilon).raw(",\"agents\":[").vec(agents[0]).raw(",").vec(agents[1])
      .raw("],\"commands\":[").vec(r.commands[0]).raw(",").vec(r.commands[1]).raw("],\"ranges\":[");
  for (int i = 0; i < 2; ++i)
    for (std::size_t j = 0; j < f.target_count(); ++j) {
      if (i || j) t.raw(",");
      if (f.range_ok(i, j)) t.num(f.range(i, j));
      else t.raw("null");
    }
  t.raw("],\"errors_from_truth\":").raw(r.errors_from_truth ? "true" : "false").raw(",\"flags\":[");
  for (std::size_t i = 0; i < flag_names.size(); ++i) (i ? t.raw(",") : t).str(flag_names[i]);
  t.raw("]}");
  return std::move(t.out);
}

std::string scene(const Frame& f, const StepResult& r, const SceneStyle& style) {
  Text stamp_text;
  stamp_text.time(f.t);
  const std::string& stamp = stamp_text.out;
  const auto& agents = f.has_truth ? f.agents_true : f.agents;
  Text t;
  t.out.reserve(8000);
  auto none = [] {};
  t.raw("{\"deletions\":[],\"entities\":[");
  for (int i = 0; i < 2; ++i) {
    if (i) t.raw(",");
    // Its point on the circle: agent 1 goes to C_hat - Upsilon, agent 2 to C_hat + Upsilon (18).
    const Vec3 point = i == 0 ? Vec3(r.center_estimate - r.upsilon) : Vec3(r.center_estimate + r.upsilon);
    Color hollow = kAgent[i];
    hollow.a = 0.35;
    entity(t, stamp, i == 0 ? "agent1" : "agent2", [&] {
      sphere(t, agents[i], 0.25, kAgent[i]);
      t.raw(",");
      sphere(t, point, 0.18, hollow);
    }, none, none);
  }
  t.raw(",");
  entity(t, stamp, "targets", [&] {
    for (std::size_t j = 0; j < f.targets_true.size(); ++j) {
      if (j) t.raw(",");
      sphere(t, f.targets_true[j], 0.2, kTarget);
    }
  }, [&] {  // each target's disc of radius b
    for (std::size_t j = 0; j < f.targets_true.size(); ++j) {
      t.raw(j ? ",{\"pose\":" : "{\"pose\":").pose(f.targets_true[j]).raw(",\"size\":{\"x\":").num(2 * style.b)
          .raw(",\"y\":").num(2 * style.b).raw(",\"z\":0.01},\"bottom_scale\":1,\"top_scale\":1,\"color\":");
      color(t, kDisc);
      t.raw("}");
    }
  }, none);
  t.raw(",");
  entity(t, stamp, "center", [&] {
    sphere(t, r.center_estimate, 0.12, kEstimate);
    if (f.has_truth) {
      t.raw(",");
      sphere(t, f.center_true, 0.12, kTruth);
    }
  }, none, [&] {  // the circle of radius r(k) about C_hat(k): a closed line, type 1
    t.raw("{\"type\":1,\"pose\":").pose(Vec3::Zero()).raw(",\"thickness\":0.03,\"scale_invariant\":false,\"points\":[");
    const std::size_t n = std::max<std::size_t>(style.circle_points, 64);
    for (std::size_t p = 0; p < n; ++p) {
      const double a = 2 * M_PI * static_cast<double>(p) / static_cast<double>(n);
      (p ? t.raw(",") : t).point(r.center_estimate + r.radius * Vec3(std::cos(a), std::sin(a), 0));
    }
    t.raw("],\"color\":");
    color(t, kEstimate);
    t.raw(",\"colors\":[],\"indices\":[]}");
  });
  t.raw("]}");
  return std::move(t.out);
}

namespace {
std::string poses(double seconds, const Vec3* first, std::size_t count) {
  Text t;
  t.raw("{\"timestamp\":").time(seconds).raw(",\"frame_id\":\"world\",\"poses\":[");
  for (std::size_t i = 0; i < count; ++i) (i ? t.raw(",") : t).pose(first[i]);
  t.raw("]}");
  return std::move(t.out);
}
}  // namespace

std::string agent_poses(const Frame& f) {
  const auto& agents = f.has_truth ? f.agents_true : f.agents;
  return poses(f.t, agents.data(), agents.size());
}

std::string target_poses(const Frame& f) { return poses(f.t, f.targets_true.data(), f.targets_true.size()); }

std::string compressed_image(double t, int agent, std::string_view jpeg) {
  static constexpr char kDigits[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  Text out;
  out.out.reserve(jpeg.size() * 4 / 3 + 120);
  out.raw("{\"timestamp\":").time(t).raw(",\"frame_id\":\"agent").integer(agent + 1).raw("_camera\",\"format\":\"jpeg\",\"data\":\"");
  // Base64 (RFC 4648): bytes fields are base64 strings in the JSON encoding.
  std::string& o = out.out;
  std::size_t i = 0;
  for (; i + 3 <= jpeg.size(); i += 3) {
    const std::uint32_t v = std::uint32_t(static_cast<unsigned char>(jpeg[i])) << 16 |
                            std::uint32_t(static_cast<unsigned char>(jpeg[i + 1])) << 8 | static_cast<unsigned char>(jpeg[i + 2]);
    for (int shift : {18, 12, 6, 0}) o += kDigits[(v >> shift) & 63];
  }
  if (i < jpeg.size()) {
    std::uint32_t v = std::uint32_t(static_cast<unsigned char>(jpeg[i])) << 16;
    if (i + 1 < jpeg.size()) v |= std::uint32_t(static_cast<unsigned char>(jpeg[i + 1])) << 8;
    o += kDigits[(v >> 18) & 63];
    o += kDigits[(v >> 12) & 63];
    o += i + 1 < jpeg.size() ? kDigits[(v >> 6) & 63] : '=';
    o += '=';
  }
  o += "\"}";
  return std::move(o);
}

json event(std::int64_t k, double t, const std::string& kind, const json& detail) {
  return {{"k", k}, {"t", t}, {"kind", kind}, {"detail", detail.is_object() ? detail : json::object()}};
}

}  // namespace encircle::foxglove
