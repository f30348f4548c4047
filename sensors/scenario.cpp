#include "sensors/scenario.h"

#include "json/json_read.h"
#include "sensors/camera_source.h"
#include "sensors/scene_render.h"
#include "sensors/tum.h"

#include <fstream>
#include <numeric>
#include <sstream>

namespace encircle {

using json_read::Error;
using json_read::Object;
using nlohmann::json;

namespace {

constexpr const char* kMotionTypes = "static, velocity, sinusoid, circle, random_walk, track, trajectory_file";

/// A recorded trajectory as track points: the file's first pose is at step 0 + time_offset / dt, step k at k dt.
void read_trajectory_file(const Object& o, double dt, const std::filesystem::path& base, MotionSpec& m) {
  const std::string format = o.string("format", "tum");
  if (format != "tum") throw Error(o.path("format"), "unknown trajectory format \"" + format + "\" (known: tum)");
  const std::filesystem::path file = o.string("path", "");
  if (file.empty()) throw Error(o.path("path"), "expected the path of a trajectory file");
  Trajectory tr;
  try {
    tr = load_tum(file.is_absolute() ? file : base / file);
  } catch (const TrajectoryError& e) {
    throw Error(o.path("path"), e.what());
  }
  const double offset = o.number_in("time_offset", 0.0, -1e9, 1e9);
  const double scale = o.number_in("scale", 1.0, -1e6, 1e6);
  if (!(scale != 0.0)) throw Error(o.path("scale"), "must not be 0");
  const Vec3 translate = o.has("translate") ? o.vec3("translate") : Vec3::Zero();
  const bool planar = o.boolean("planar", false);
  if (o.has("height") && !planar) throw Error(o.path("height"), "only with \"planar\": true");
  m.type = MotionSpec::Type::track;
  m.points.reserve(tr.t.size());
  const double height = o.number_in("height", scale * tr.p.front().z() + translate.z(), -1e6, 1e6);
  for (std::size_t i = 0; i < tr.t.size(); ++i) {
    Vec3 p = scale * tr.p[i] + translate;
    if (planar) p.z() = height;  // the planar projection: every pose at one height
    m.points.push_back({(tr.t[i] - offset) / dt, p});
  }
}

MotionSpec parse_motion(const json& j, const std::string& path, double dt, const std::filesystem::path& base) {
  if (!j.is_object()) throw Error(path, "expected an object with a \"type\", got " + json_read::type_name(j));
  if (!j.contains("type") || !j["type"].is_string())
    throw Error(path, std::string("missing \"type\" (one of ") + kMotionTypes + ")");
  const std::string type = j["type"].get<std::string>();
  MotionSpec m;
  if (type == "static") {
    Object o(j, path, {"type"});
    m.type = MotionSpec::Type::fixed;
  } else if (type == "velocity") {
    Object o(j, path, {"type", "velocity"});
    m.type = MotionSpec::Type::velocity;
    m.velocity = o.vec3("velocity");
  } else if (type == "sinusoid") {
    Object o(j, path, {"type", "amplitude", "period", "phase"});
    m.type = MotionSpec::Type::sinusoid;
    m.amplitude = o.vec3("amplitude");
    m.period = o.number_in("period", 10.0, 1e-6, 1e9);
    m.phase = o.number("phase", 0.0);
  } else if (type == "circle") {
    Object o(j, path, {"type", "center", "radius", "period", "phase"});
    m.type = MotionSpec::Type::circle;
    m.center = o.vec3("center");
    m.radius = o.number_in("radius", 1.0, 0.0, 1e6);
    m.period = o.number_in("period", 10.0, 1e-6, 1e9);
    m.phase = o.number("phase", 0.0);
  } else if (type == "random_walk") {
    Object o(j, path, {"type", "sigma", "sigma_z"});
    m.type = MotionSpec::Type::random_walk;
    m.sigma = o.number_in("sigma", 0.01, 0.0, 100.0);
    m.sigma_z = o.number_in("sigma_z", 0.0, 0.0, 100.0);
  } else if (type == "track") {
    Object o(j, path, {"type", "points"});
    m.type = MotionSpec::Type::track;
    const std::string ppath = o.path("points");
    const json& pts = json_read::array(o.at("points"), ppath, 1, 10'000'000);
    m.points.reserve(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const std::string p = json_read::index(ppath, i);
      const json& pt = pts[i];
      if (!pt.is_array() || pt.size() != 4) throw Error(p, "expected [k, x, y, z]");
      for (const auto& v : pt)
        if (!v.is_number() || !std::isfinite(v.get<double>())) throw Error(p, "expected [k, x, y, z] of finite numbers");
      MotionSpec::TrackPoint tp{pt[0].get<double>(), Vec3(pt[1].get<double>(), pt[2].get<double>(), pt[3].get<double>())};
      if (!m.points.empty() && !(tp.k > m.points.back().k))
        throw Error(p, "step k = " + pt[0].dump() + " must be greater than the previous point's");
      m.points.push_back(tp);
    }
  } else if (type == "trajectory_file") {
    Object o(j, path, {"type", "path", "format", "time_offset", "scale", "translate", "planar", "height"});
    read_trajectory_file(o, dt, base, m);
  } else {
    throw Error(json_read::child(path, "type"), "unknown motion \"" + type + "\" (one of " + kMotionTypes + ")");
  }
  return m;
}

TargetSpec parse_target(const json& j, const std::string& path, double dt, const std::filesystem::path& base) {
  Object o(j, path, {"start", "motion", "weight", "name"});
  TargetSpec t;
  t.motion = o.has("motion") ? parse_motion(o.at("motion"), o.path("motion"), dt, base) : MotionSpec{};
  const bool positions_itself = t.motion.type == MotionSpec::Type::track || t.motion.type == MotionSpec::Type::circle;
  if (positions_itself && o.has("start"))
    throw Error(o.path("start"), "not allowed: a " +
                                     std::string(t.motion.type == MotionSpec::Type::track ? "track or trajectory_file" : "circle") +
                                     " motion gives the position itself");
  if (!positions_itself) t.start = o.vec3("start");
  t.weight = o.number_in("weight", 0.0, 0.0, 1e9);
  if (o.has("weight") && !(t.weight > 0.0)) throw Error(o.path("weight"), "a weight must be > 0");
  return t;
}

NoiseSpec parse_noise(const json& j, const std::string& path, const std::filesystem::path& base) {
  Object o(j, path, {"range_sigma", "range_bias", "dropout", "outlier_probability", "outlier_sigma",
                     "displacement_sigma", "displacement_bias", "seed", "range_residuals"});
  NoiseSpec n;
  n.range_sigma = o.number_in("range_sigma", 0.0, 0.0, 100.0);
  n.range_bias = o.number_in("range_bias", 0.0, -100.0, 100.0);
  n.dropout = o.number_in("dropout", 0.0, 0.0, 1.0);
  n.outlier_probability = o.number_in("outlier_probability", 0.0, 0.0, 1.0);
  n.outlier_sigma = o.number_in("outlier_sigma", 1.0, 0.0, 1000.0);
  n.displacement_sigma = o.number_in("displacement_sigma", 0.0, 0.0, 10.0);
  if (o.has("displacement_bias")) n.displacement_bias = o.vec3("displacement_bias");
  n.seed = static_cast<std::uint64_t>(o.integer("seed", 1, 0, std::numeric_limits<std::int64_t>::max()));
  if (o.has("range_residuals")) {
    const std::filesystem::path file = o.string("range_residuals", "");
    if (file.empty()) throw Error(o.path("range_residuals"), "expected the path of a range noise profile");
    try {
      n.range_residuals = std::make_shared<const RangeNoiseProfile>(load_profile(file.is_absolute() ? file : base / file));
    } catch (const Error& e) {
      throw Error(o.path("range_residuals"), e.what());
    }
  }
  return n;
}

CameraSensorSpec parse_sensor(const json& j, const std::string& path, std::size_t targets) {
  if (!j.is_object() || !j.contains("type") || !j["type"].is_string())
    throw Error(path, "expected an object with a \"type\" (\"camera\", or \"range\" for ranges from the geometry)");
  Object o(j, path, {"type", "image_size", "fov_deg", "marker_size", "carrier_size", "dictionary", "frame_rate",
                     "blur", "noise", "brightness", "latency_steps", "pointing"});
  const std::string type = o.string("type", "");
  if (type != "camera") throw Error(o.path("type"), "unknown sensor \"" + type + "\" (camera, or range)");
  CameraSensorSpec c;
  if (o.has("image_size")) {
    const json& size = json_read::array(o.at("image_size"), o.path("image_size"), 2, 2);
    for (int a = 0; a < 2; ++a) {
      const std::string at = json_read::index(o.path("image_size"), a);
      if (!size[a].is_number_integer() || size[a].get<std::int64_t>() < 64 || size[a].get<std::int64_t>() > 2048)
        throw Error(at, "expected a whole number of pixels in 64..2048 (each image is rendered and searched every step)");
    }
    c.width = size[0].get<int>();
    c.height = size[1].get<int>();
  }
  c.fov_deg = o.number_in("fov_deg", c.fov_deg, 10.0, 170.0);
  c.marker_size = o.number_in("marker_size", c.marker_size, 0.01, 10.0);
  // A marker needs a white quiet zone around it to be found: the cube is at least 1.2 markers wide.
  c.carrier_size = o.number_in("carrier_size", 1.5 * c.marker_size, 1.2 * c.marker_size, 20.0);
  c.dictionary = o.string("dictionary", c.dictionary);
  const auto dictionary = aruco_dictionary(c.dictionary);
  if (!dictionary) throw Error(o.path("dictionary"), "\"" + c.dictionary + "\" is not an OpenCV ArUco dictionary (e.g. DICT_4X4_250)");
  const std::size_t needed = targets * render::MarkerCubes::kFaces;
  const auto size = static_cast<std::size_t>(cv::aruco::getPredefinedDictionary(*dictionary)->bytesList.rows);
  if (needed > size)
    throw Error(o.path("dictionary"), c.dictionary + " has " + std::to_string(size) + " markers; " + std::to_string(targets) +
                                           " targets with " + std::to_string(render::MarkerCubes::kFaces) + " faces each need " +
                                           std::to_string(needed) + " (DICT_4X4_1000 has 1000)");
  c.frame_rate = o.number_in("frame_rate", c.frame_rate, 0.1, 1000.0);
  c.blur = o.number_in("blur", c.blur, 0.0, 20.0);
  c.noise = o.number_in("noise", c.noise, 0.0, 100.0);
  c.brightness = o.number_in("brightness", c.brightness, 0.05, 2.0);
  c.latency_steps = static_cast<int>(o.integer("latency_steps", 0, 0, kMaxRangeAge));
  const std::string pointing = o.string("pointing", "targets");
  if (pointing == "center_estimate") c.pointing = CameraSensorSpec::Pointing::center_estimate;
  else if (pointing != "targets") throw Error(o.path("pointing"), "unknown pointing \"" + pointing + "\" (targets or center_estimate)");
  return c;
}

FaultSpec parse_fault(const json& j, const std::string& path, std::size_t targets) {
  if (!j.is_object() || !j.contains("kind") || !j["kind"].is_string())
    throw Error(path, "expected an object with a \"kind\" (one of dropout_burst, frozen_range, target_jump)");
  const std::string kind = j["kind"].get<std::string>();
  FaultSpec f;
  auto target = [&](const Object& o) {
    const auto t = o.integer("target", 0, 1, static_cast<std::int64_t>(targets));
    if (!o.has("target")) throw Error(o.path("target"), "missing (1.." + std::to_string(targets) + ")");
    return static_cast<std::size_t>(t - 1);
  };
  if (kind == "dropout_burst") {
    Object o(j, path, {"kind", "probability", "length"});
    f.kind = FaultSpec::Kind::dropout_burst;
    f.probability = o.number_in("probability", 0.01, 0.0, 1.0);
    f.length = static_cast<int>(o.integer("length", 10, 1, 1'000'000));
  } else if (kind == "frozen_range") {
    Object o(j, path, {"kind", "agent", "target", "from_step", "steps"});
    f.kind = FaultSpec::Kind::frozen_range;
    f.agent = static_cast<int>(o.integer("agent", 1, 1, 2)) - 1;
    f.target = target(o);
    f.from_step = o.integer("from_step", 0, 0, kMaxSteps);
    f.steps = o.integer("steps", 1, 1, kMaxSteps);
  } else if (kind == "target_jump") {
    Object o(j, path, {"kind", "target", "at_step", "offset"});
    f.kind = FaultSpec::Kind::target_jump;
    f.target = target(o);
    f.at_step = o.integer("at_step", 0, 0, kMaxSteps);
    f.offset = o.vec3("offset");
  } else {
    throw Error(json_read::child(path, "kind"),
                "unknown fault \"" + kind + "\" (one of dropout_burst, frozen_range, target_jump)");
  }
  return f;
}

}  // namespace

std::vector<double> Scenario::target_weights() const {
  std::vector<double> w(targets.size(), 1.0);
  bool given = false;
  for (std::size_t j = 0; j < targets.size(); ++j)
    if (targets[j].weight > 0) { w[j] = targets[j].weight; given = true; }
  if (!given) return std::vector<double>(targets.size(), targets.empty() ? 0.0 : 1.0 / targets.size());
  const double sum = std::accumulate(w.begin(), w.end(), 0.0);
  for (double& v : w) v /= sum;
  return w;
}

Scenario parse_scenario(const json& doc, const std::string& origin, const std::filesystem::path& base) {
  auto at = [&](const std::string& p) { return origin.empty() ? p : p.empty() ? origin : origin + ": " + p; };
  try {
    Object o(doc, "", {"name", "description", "steps", "dt", "agents", "center_estimate", "targets", "gains",
                       "agent_max_step", "noise", "faults", "sensor"});
    Scenario s;
    s.document = doc;
    s.name = o.string("name", "");
    s.description = o.string("description", "");
    s.steps = o.integer("steps", 300, 1, kMaxSteps);
    s.dt = o.number_in("dt", 0.1, kMinStepSeconds, kMaxStepSeconds);
    const json& agents = json_read::array(o.at("agents"), "agents", 2, 2);
    s.agents = {json_read::vec3(agents[0], "agents[0]"), json_read::vec3(agents[1], "agents[1]")};
    if ((s.agents[0] - s.agents[1]).norm() < 1e-9) throw Error("agents", "the two agents start at the same point");
    s.center_estimate = o.vec3("center_estimate");
    const json& targets = json_read::array(o.at("targets"), "targets", 1, kMaxTargets);
    for (std::size_t j = 0; j < targets.size(); ++j)
      s.targets.push_back(parse_target(targets[j], json_read::index("targets", j), s.dt, base));
    if (o.has("gains")) s.gains = parse_gains(o.at("gains"), "gains", s.gains);
    for (const auto& p : validate(s.gains))
      if (p.severity == GainProblem::Severity::error) throw Error(json_read::child("gains", p.field), p.message);
    s.agent_max_step = o.number_in("agent_max_step", 0.0, 0.0, 1e6);
    if (o.has("noise")) s.noise = parse_noise(o.at("noise"), "noise", base);
    if (o.has("faults")) {
      const json& faults = json_read::array(o.at("faults"), "faults", 0, 1000);
      for (std::size_t i = 0; i < faults.size(); ++i)
        s.faults.push_back(parse_fault(faults[i], json_read::index("faults", i), s.targets.size()));
    }
    if (o.has("sensor")) {
      const json& sensor = o.at("sensor");
      const bool geometry = sensor.is_object() && sensor.size() == 1 && sensor.contains("type") && sensor["type"] == "range";
      if (!geometry) s.camera = parse_sensor(sensor, "sensor", s.targets.size());
    }
    return s;
  } catch (const Error& e) {
    throw Error(at(e.path()), std::string(e.what()).substr(e.path().empty() ? 0 : e.path().size() + 2));
  }
}

Scenario load_scenario(const std::filesystem::path& file) {
  Scenario s = parse_scenario(json_read::read_document(file, "scenario file", kMaxScenarioBytes), file.string(),
                              file.parent_path());
  s.file = file;
  return s;
}

}  // namespace encircle
