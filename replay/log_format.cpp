#include "replay/log_format.h"

#include "sensors/scenario.h"

#include <Eigen/Eigenvalues>

#include <chrono>
#include <cmath>
#include <ctime>

namespace encircle::log_format {

using nlohmann::json;

json vec(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

namespace {

json pair(const std::array<Vec3, 2>& a) { return json::array({vec(a[0]), vec(a[1])}); }
json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json eigenvalues(const Mat3& m) {
  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(m, Eigen::EigenvaluesOnly);
  return vec(eig.eigenvalues());
}

}  // namespace

std::vector<std::string> flag_names(std::uint32_t flags) {
  static const std::pair<std::uint32_t, const char*> names[] = {
      {kMeasurementUsed, "measurement_used"},   {kFwnnTrained, "fwnn_trained"},
      {kRadiusHeld, "radius_held"},             {kAgent1Saturated, "agent1_saturated"},
      {kAgent2Saturated, "agent2_saturated"},   {kClearanceUnderB, "clearance_under_b"},
      {kFwnnStepConditionViolated, "fwnn_step_condition_violated"}, {kInputRejected, "input_rejected"},
  };
  std::vector<std::string> out;
  for (const auto& [bit, name] : names)
    if (flags & bit) out.emplace_back(name);
  return out;
}

std::string utc_now_iso8601() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

json header(const Header& h) {
  return json{{"type", "header"},     {"format", kFormat},       {"version", kVersion},
              {"program", h.program}, {"created", h.created},    {"source", h.source},
              {"scenario", h.scenario}, {"gains", gains_to_json(h.gains)}, {"estimator", h.estimator},
              {"targets", h.targets}, {"dt", h.dt}};
}

json frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof) {
  const std::size_t m = f.target_count();
  json ranges = json::array();
  for (int i = 0; i < 2; ++i) {
    json row = json::array();
    for (std::size_t j = 0; j < m; ++j) row.push_back(f.range_ok(i, j) ? json(f.range(i, j)) : json(nullptr));
    ranges.push_back(std::move(row));
  }
  json j{{"type", "frame"},
         {"k", f.k},
         {"t", f.t},
         {"agents", pair(f.agents)},
         {"displacements", pair(f.displacements)},
         {"ranges", std::move(ranges)},
         {"center_estimate", vec(r.center_estimate)},
         {"displacement_prediction", vec(r.displacement_prediction)},
         {"psi", number_or_null(r.psi)},
         {"dpsi", number_or_null(r.displacement_output)},
         {"radius", r.radius},
         {"radius_requirement", r.radius_requirement},
         {"upsilon", vec(r.upsilon)},
         {"commands", pair(r.commands)},
         {"errors_from_truth", r.errors_from_truth},
         {"as_error", vec(r.as_error)},
         {"agent_errors", pair(r.agent_errors)},
         {"clearance", number_or_null(r.clearance)},
         {"covariance_eigenvalues", eigenvalues(r.covariance)},
         {"flags", flag_names(r.flags)},
         {"gains_outside_proof", gains_outside_proof}};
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
  return j;
}

json event(std::int64_t k, const std::string& kind, const json& detail) {
  json j{{"type", "event"}, {"k", k}, {"event", kind}};
  if (detail.is_object())
    for (const auto& [key, value] : detail.items()) j[key] = value;
  return j;
}

}  // namespace encircle::log_format
