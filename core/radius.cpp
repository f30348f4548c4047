#include "core/radius.h"

#include <algorithm>
#include <cmath>

namespace encircle {

namespace {

double xy_norm(const Vec3& v) { return std::sqrt(v.x() * v.x() + v.y() * v.y()); }

/// cos and sin of the angle at agent 2 between agent 1 and a point `to_point` from agent 2 and `from_agent1` from
/// agent 1 (law of cosines), clamped as acos's argument would be. The angle lies in [0, pi], so sin >= 0. A zero
/// length makes the angle irrelevant (it multiplies that length), so return angle 0.
struct Angle { double cos, sin; };
Angle angle_at_agent2(double to_point, double ell12, double from_agent1) {
  const double denom = 2.0 * to_point * ell12;
  if (!(denom > 1e-12)) return {1.0, 0.0};
  const double c = std::clamp((to_point * to_point + ell12 * ell12 - from_agent1 * from_agent1) / denom, -1.0, 1.0);
  return {c, std::sqrt(1.0 - c * c)};
}

/// The per-frame part of (19): lengths that do not depend on the target.
struct Geometry {
  double lhat2c, ell12, dz1, dz2;
  Angle th_c;
  Geometry(const Vec3& x1, const Vec3& x2, const Vec3& c)
      : lhat2c(xy_norm(x2 - c)), ell12(xy_norm(x1 - x2)), dz1(x1.z() - c.z()), dz2(x2.z() - c.z()),
        th_c(angle_at_agent2(lhat2c, ell12, xy_norm(x1 - c))) {}

  double distance(double l1j, double l2j, bool conservative_mirror) const {
    // Ground-plane projection of the range, taking the target's height as C_hat's. The paper writes z_2 for
    // both agents, which is the same when they share a height; each agent's own z is right when they do not.
    const double lt1 = std::sqrt(std::max(0.0, l1j * l1j - dz1 * dz1));
    const double lt2 = std::sqrt(std::max(0.0, l2j * l2j - dz2 * dz2));
    if (!(ell12 > 1e-9)) return lt2 + lhat2c;  // agents coincide in plane: no angle, use the triangle bound
    const Angle th_j = angle_at_agent2(lt2, ell12, lt1);
    // cos(th_C -+ th_j) expanded, so no acos or cos is evaluated; the same numbers as (19) as written.
    const double cos_diff = th_c.cos * th_j.cos + th_c.sin * th_j.sin;
    const double cos_sum = th_c.cos * th_j.cos - th_c.sin * th_j.sin;
    auto dist = [&](double cos_angle) {
      return std::sqrt(std::max(0.0, lt2 * lt2 + lhat2c * lhat2c - 2.0 * lt2 * lhat2c * cos_angle));  // (19)
    };
    // Decision (mirror ambiguity): acos is unsigned, so a target across the agents' line from C_hat is at
    // cos(th_C + th_j). The conservative reading takes the larger distance.
    return conservative_mirror ? std::max(dist(cos_diff), dist(cos_sum)) : dist(cos_diff);
  }
};

}  // namespace

double target_distance_from_center(const Vec3& x1, const Vec3& x2, const Vec3& c, double l1j, double l2j,
                                   bool conservative_mirror) {
  return Geometry(x1, x2, c).distance(l1j, l2j, conservative_mirror);
}

double radius_requirement(const Frame& f, const std::array<Vec3, 2>& agents, const Vec3& c, bool conservative_mirror,
                          const std::vector<std::uint8_t>& ranged) {
  const Geometry geometry(agents[0], agents[1], c);
  double worst = 0.0;
  for (std::size_t j = 0; j < f.target_count(); ++j)
    if (ranged.empty() || ranged[j]) worst = std::max(worst, geometry.distance(f.range(0, j), f.range(1, j), conservative_mirror));
  return worst;
}

void RadiusRule::set_gains(const Gains& g) {
  const bool relevel = g.radius_step != g_.radius_step || g.b != g_.b;
  g_ = g;
  if (relevel && started_) radius_ = level_ + g_.b;
}

double RadiusRule::level_for(double requirement) const {
  // A tiny tolerance so that an exact multiple of q does not jump a level on rounding error.
  const double q = g_.radius_step;
  return std::max(0.0, std::ceil((requirement - 1e-9) / q)) * q;
}

double RadiusRule::update(double requirement) {
  if (!std::isfinite(requirement)) return hold();
  const double growth = started_ ? std::max(0.0, requirement - last_requirement_) : 0.0;
  const double leaving = growth_[growth_at_];
  growth_[growth_at_] = growth;
  growth_at_ = (growth_at_ + 1) % kGrowthWindow;
  last_requirement_ = requirement;
  if (growth >= growth_max_) growth_max_ = growth;
  else if (leaving == growth_max_) growth_max_ = *std::max_element(growth_.begin(), growth_.end());
  const double recent_growth = growth_max_;
  const double wanted = level_for(requirement + g_.radius_lead * recent_growth);
  if (!started_) {
    started_ = true;
    level_ = wanted;
  } else if (wanted > level_) {
    level_ = wanted;  // rise at once
    below_count_ = 0;
    ++changes_;
  } else if (requirement + g_.radius_fall_margin <= level_ - g_.radius_step) {
    window_max_ = below_count_ == 0 ? requirement : std::max(window_max_, requirement);
    if (++below_count_ >= g_.radius_hold_steps) {
      // Fall to the lowest level that kept the margin over the whole window, not just one level: after a
      // transient (a wrong first estimate) one level per window would take hundreds of steps to come down.
      level_ = std::min(level_ - g_.radius_step, level_for(window_max_ + g_.radius_fall_margin));
      below_count_ = 0;
      ++changes_;
    }
  } else {
    below_count_ = 0;
  }
  radius_ = level_ + g_.b;
  return radius_;
}

}  // namespace encircle
