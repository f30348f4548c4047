#include "sensors/pose_stream.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>

namespace encircle {

std::optional<PosePacket> parse_pose_packet(std::string_view line, std::string& error) {
  if (line.size() > kMaxPoseLineBytes) {
    error = "pose line of " + std::to_string(line.size()) + " bytes; the limit is " + std::to_string(kMaxPoseLineBytes);
    return std::nullopt;
  }
  const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    error = "not valid JSON";
    return std::nullopt;
  }
  if (!j.is_object()) {
    error = "a pose must be a JSON object {\"body\", \"t\", \"p\"}";
    return std::nullopt;
  }
  for (const auto& item : j.items())
    if (item.key() != "body" && item.key() != "t" && item.key() != "p") {
      error = "unknown key \"" + item.key().substr(0, kMaxBodyNameBytes) + "\" (known: body, t, p)";
      return std::nullopt;
    }
  PosePacket out;
  const auto body = j.find("body");
  if (body == j.end() || !body->is_string()) {
    error = "missing \"body\" (a string such as \"agent1\")";
    return std::nullopt;
  }
  out.body = body->get<std::string>();
  const bool plain = !out.body.empty() && out.body.size() <= kMaxBodyNameBytes &&
                     std::all_of(out.body.begin(), out.body.end(), [](char c) {
                       return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
                     });
  if (!plain) {
    error = "body must be 1-64 characters of letters, digits, '_', '-' and '.'";
    return std::nullopt;
  }
  const auto t = j.find("t");
  if (t == j.end() || !t->is_number() || !std::isfinite(t->get<double>()) || t->get<double>() < 0 ||
      t->get<double>() >= 1e10) {
    error = "body " + out.body + ": \"t\" must be a time in seconds, 0 <= t < 1e10";
    return std::nullopt;
  }
  out.t = t->get<double>();
  const auto p = j.find("p");
  if (p == j.end() || !p->is_array() || p->size() != 3) {
    error = "body " + out.body + ": \"p\" must be [x, y, z] in metres";
    return std::nullopt;
  }
  for (int i = 0; i < 3; ++i) {
    const auto& v = (*p)[i];
    if (!v.is_number() || !std::isfinite(v.get<double>()) || std::fabs(v.get<double>()) > kMaxMetres) {
      error = "body " + out.body + ": \"p\" must hold three finite numbers within 1000 km";
      return std::nullopt;
    }
    out.p[i] = v.get<double>();
  }
  return out;
}

PoseTrack::Added PoseTrack::add(double t, const Vec3& p) {
  if (!poses_.empty()) {
    if (t == poses_.back().t) return Added::duplicate;
    if (t < poses_.back().t) return Added::out_of_order;  // arrived after a newer one: the order is the sender's
  }
  poses_.push_back({t, p});
  while (poses_.size() > max_poses_ || (poses_.size() > 2 && poses_.back().t - poses_[1].t > horizon_)) poses_.pop_front();
  return Added::used;
}

std::optional<Vec3> PoseTrack::at(double t, double max_gap) const {
  if (poses_.empty() || !(t >= poses_.front().t) || !(t <= poses_.back().t)) return std::nullopt;
  const auto after = std::lower_bound(poses_.begin(), poses_.end(), t, [](const Pose& a, double v) { return a.t < v; });
  if (after->t == t) return after->p;
  const auto before = after - 1;
  if (after->t - before->t > max_gap) return std::nullopt;
  const double u = (t - before->t) / (after->t - before->t);
  return before->p + u * (after->p - before->p);
}

}  // namespace encircle
