#include "sensors/rig.h"

#include "json/json_read.h"
#include "sensors/scenario.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <regex>
#include <set>
#include <sstream>

namespace encircle {

using json_read::Error;
using json_read::Object;
using nlohmann::json;

namespace {

std::string body_name(const json& j, const std::string& path) {
  static const std::regex ok("[A-Za-z0-9_.-]{1,64}");
  if (!j.is_string() || !std::regex_match(j.get<std::string>(), ok))
    throw Error(path, "a body name is 1-64 letters, digits, '_', '.' or '-'");
  return j;
}

/// A camera stream's URL: one OpenCV's FFmpeg back end reads, of a scheme that streams video (a file or a pipe
/// is not a stream, and "concat:" or "subfile:" would read files by another name).
bool stream_url_ok(const std::string& url, std::string& why) {
  static const std::regex form("(udp|rtp|rtsp|rtmp|http|https|tcp|srt)://[^\\s]{1,1000}");
  if (url.size() > 1024) return why = "a stream URL of " + std::to_string(url.size()) + " characters; the limit is 1024", false;
  if (!std::regex_match(url, form))
    return why = "\"" + url.substr(0, 80) + "\" is not a stream URL (udp://, rtp://, rtsp://, rtmp://, http://, https://, tcp:// or srt://)", false;
  return true;
}

CameraSpec parse_camera(const json& j, const std::string& path, const std::filesystem::path& base, std::size_t targets) {
  const Object o(j, path, {"agents", "dictionary", "marker_size", "marker_ids", "carrier_size", "displacements",
                                  "frame_timeout", "latency", "truth"});
  CameraSpec c;
  const json& agents = json_read::array(o.at("agents"), o.path("agents"), 2, 2);
  for (std::size_t i = 0; i < 2; ++i) {
    const std::string p = json_read::index(o.path("agents"), i);
    const Object a(agents[i], p, {"video", "device", "stream", "intrinsics"});
    if (int(a.has("video")) + int(a.has("device")) + int(a.has("stream")) != 1)
      throw Error(p, "give one of \"video\" (a file), \"device\" (an index) or \"stream\" (a URL)");
    if (a.has("stream")) {
      c.agents[i].stream = a.string("stream", "");
      std::string why;
      if (!stream_url_ok(c.agents[i].stream, why)) throw Error(a.path("stream"), why);
    } else if (a.has("video")) {
      const std::string v = a.string("video", "");
      if (v.empty()) throw Error(a.path("video"), "empty file name");
      c.agents[i].video = (base / v).string();
    } else {
      c.agents[i].device = static_cast<int>(a.integer("device", 0, 0, 63));
    }
    const std::string intrinsics = a.string("intrinsics", "");
    if (intrinsics.empty()) throw Error(p, "missing required key \"intrinsics\" (an OpenCV YAML file)");
    c.agents[i].intrinsics = base / intrinsics;
  }
  c.dictionary = o.string("dictionary", c.dictionary);
  c.marker_size = o.number_in("marker_size", c.marker_size, 0.01, 10.0);
  const json& ids = json_read::array(o.at("marker_ids"), o.path("marker_ids"), targets, targets);
  std::set<int> seen;
  auto marker_id = [&](const json& v_json, const std::string& p) {
    const double v = json_read::number(v_json, p);
    if (v != std::floor(v) || v < 0 || v > 1023) throw Error(p, "a marker id is an integer 0..1023");
    if (!seen.insert(static_cast<int>(v)).second) throw Error(p, "marker id " + std::to_string(int(v)) + " is used twice");
    return static_cast<int>(v);
  };
  for (std::size_t j = 0; j < ids.size(); ++j) {
    const std::string p = json_read::index(o.path("marker_ids"), j);
    std::vector<int> on_target;
    if (ids[j].is_array()) {  // a carrier's faces
      const json& faces = json_read::array(ids[j], p, 1, 6);
      for (std::size_t f = 0; f < faces.size(); ++f) on_target.push_back(marker_id(faces[f], json_read::index(p, f)));
    } else {
      on_target.push_back(marker_id(ids[j], p));
    }
    c.marker_ids.push_back(std::move(on_target));
  }
  c.carrier_size = o.number_in("carrier_size", 0.0, 0.0, 10.0);
  if (c.carrier_size > 0 && c.carrier_size < c.marker_size)
    throw Error(o.path("carrier_size"), "a carrier of " + json_read::format_number(c.carrier_size) +
                                            " m cannot hold a marker of " + json_read::format_number(c.marker_size) + " m");
  c.displacements = o.string("displacements", c.displacements);
  if (c.displacements != "commands" && c.displacements != "pose_stream")
    throw Error(o.path("displacements"), "\"" + c.displacements + "\" is not \"commands\" or \"pose_stream\"");
  c.frame_timeout = o.number_in("frame_timeout", c.frame_timeout, 0.01, 60.0);
  c.latency = o.number_in("latency", 0.0, 0.0, 5.0);
  c.truth = o.string("truth", "");
  if (!c.truth.empty() && c.truth != "pose_stream")
    throw Error(o.path("truth"), "\"" + c.truth.substr(0, 80) + "\" is not \"pose_stream\" (or leave it out: no truth)");
  // The truth measures the agents too: from the same stream, so that both are of one clock.
  if (!c.truth.empty() && c.displacements != "pose_stream")
    throw Error(o.path("truth"), "the targets' truth comes from the pose stream, so the agents must as well "
                                 "(\"displacements\": \"pose_stream\")");
  return c;
}

}  // namespace

std::string stream_host(const std::string& url) {
  const auto start = url.find("://");
  if (start == std::string::npos) return "";
  std::string authority = url.substr(start + 3, url.find_first_of("/?#", start + 3) - (start + 3));
  if (const auto at = authority.rfind('@'); at != std::string::npos) authority.erase(0, at + 1);
  if (!authority.empty() && authority[0] == '[') return authority.substr(1, authority.find(']') - 1);
  return authority.substr(0, authority.find(':'));
}

Rig parse_rig(const json& doc, const std::string& origin, const std::filesystem::path& base) {
  auto at = [&](const std::string& p) { return origin.empty() ? p : p.empty() ? origin : origin + ": " + p; };
  try {
    const Object o(doc, "", {"type", "name", "description", "dt", "steps", "agents", "targets", "max_gap",
                             "silence_timeout", "listen", "files", "range_sigma", "seed", "agents_start",
                             "center_estimate", "gains", "camera", "commands"});
    Rig r;
    r.document = doc;
    const std::string type = o.string("type", "");
    if (type == "pose_stream") r.type = Rig::Type::pose_stream;
    else if (type == "camera") r.type = Rig::Type::camera;
    else throw Error("type", "\"" + type + "\" is not a rig type (pose_stream, camera)");
    r.name = o.string("name", "");
    r.description = o.string("description", "");
    r.dt = o.number_in("dt", r.dt, kMinStepSeconds, kMaxStepSeconds);
    r.steps = o.integer("steps", 0, 0, kMaxSteps);
    if (o.has("agents")) {
      const json& a = json_read::array(o.at("agents"), "agents", 2, 2);
      for (std::size_t i = 0; i < 2; ++i) r.agent_bodies[i] = body_name(a[i], json_read::index("agents", i));
    }
    const json& targets = json_read::array(o.at("targets"), "targets", 1, kMaxTargets);
    std::set<std::string> names(r.agent_bodies.begin(), r.agent_bodies.end());
    if (names.size() != 2) throw Error("agents", "the two agents need different names");
    for (std::size_t j = 0; j < targets.size(); ++j) {
      r.target_bodies.push_back(body_name(targets[j], json_read::index("targets", j)));
      if (!names.insert(r.target_bodies.back()).second)
        throw Error(json_read::index("targets", j), "body \"" + r.target_bodies.back() + "\" is named twice");
    }
    r.max_gap = o.number_in("max_gap", r.max_gap, 1e-3, 60.0);
    r.silence_timeout = o.number_in("silence_timeout", r.silence_timeout, 0.01, 60.0);
    if (o.has("listen")) r.listen = read_udp_address(o.at("listen"), "listen", 0);
    if (o.has("files")) {
      const json& files = o.at("files");
      if (!files.is_object() || files.empty())
        throw Error("files", "expected an object of {body: {\"path\": FILE.tum}}, got " + json_read::type_name(files));
      for (const auto& item : files.items()) {
        const std::string p = json_read::child("files", item.key());
        if (!names.count(item.key()))
          throw Error(p, "\"" + item.key() + "\" is not one of the rig's agents or targets");
        const Object f(item.value(), p, {"path", "format", "time_offset"});
        PoseFileSpec spec;
        spec.body = item.key();
        const std::string path = f.string("path", "");
        if (path.empty()) throw Error(p, "missing required key \"path\" (a TUM file)");
        if (f.string("format", "tum") != "tum") throw Error(f.path("format"), "the only pose file format is \"tum\"");
        spec.path = base / path;
        spec.time_offset = f.number_in("time_offset", 0.0, -1e9, 1e9);
        r.files.push_back(std::move(spec));
      }
    }
    r.range_sigma = o.number_in("range_sigma", 0.0, 0.0, 100.0);
    r.seed = static_cast<std::uint64_t>(o.integer("seed", 1, 0, std::numeric_limits<std::int64_t>::max()));
    if (o.has("agents_start")) {
      const json& a = json_read::array(o.at("agents_start"), "agents_start", 2, 2);
      r.agents_start = {json_read::vec3(a[0], "agents_start[0]"), json_read::vec3(a[1], "agents_start[1]")};
    }
    r.center_estimate = o.has("center_estimate") ? o.vec3("center_estimate") : Vec3::Zero();
    if (o.has("gains")) r.gains = parse_gains(o.at("gains"), "gains", r.gains);
    for (const auto& p : validate(r.gains))
      if (p.severity == GainProblem::Severity::error) throw Error(json_read::child("gains", p.field), p.message);
    if (r.type == Rig::Type::camera) {
      r.camera = parse_camera(o.at("camera"), "camera", base, r.target_bodies.size());
    } else if (o.has("camera")) {
      throw Error("camera", "belongs to a rig of \"type\": \"camera\"");
    }
    if (o.has("commands")) r.commands = o.at("commands");
    const bool needs_poses = r.type == Rig::Type::pose_stream || r.camera.displacements == "pose_stream";
    if (needs_poses && !r.listen && !o.has("files"))
      throw Error("", "poses come from \"listen\" (live UDP), \"files\" (TUM) or both; this rig has neither");
    if (!needs_poses && (r.listen || o.has("files")))
      throw Error("", "\"listen\" and \"files\" feed pose streams; this camera rig takes displacements from commands");
    return r;
  } catch (const Error& e) {
    throw Error(at(e.path()), std::string(e.what()).substr(e.path().empty() ? 0 : e.path().size() + 2));
  }
}

Rig load_rig(const std::filesystem::path& file) {
  const std::string name = file.string();
  Rig r = parse_rig(json_read::read_document(file, "rig file", kMaxRigBytes), name, file.parent_path());
  r.file = file;
  if (r.name.empty()) r.name = file.stem().string();
  return r;
}

}  // namespace encircle
