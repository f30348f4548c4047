#include "core/radius.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

namespace encircle {

namespace {

double xy_norm(const Vec3& v) { return std::sqrt(v.x() * v.x() + v.y() * v.y()); }

/// Writes `value` into slot `at` of a ring, keeping `max` its largest entry: scanned again only when the largest
/// leaves.
template <std::size_t N>
void put_in_window(std::array<double, N>& ring, int at, double& max, double value) {
  const double leaving = ring[static_cast<std::size_t>(at)];
  ring[static_cast<std::size_t>(at)] = value;
  if (value >= max) max = value;
  else if (leaving == max) max = *std::max_element(ring.begin(), ring.end());
}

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

/// Where target j can be in the plane, from the two ranges: the two mirror images across the agents' line (the
/// one on C_hat's side first), and how far each is from C_hat (19).
struct Readings {
  std::array<Eigen::Vector2d, 2> at;
  std::array<double, 2> distance;
};

/// The per-frame part of (19): lengths that do not depend on the target.
struct Geometry {
  double lhat2c, ell12, dz1, dz2;
  Angle th_c;
  Eigen::Vector2d a2, along, across;  ///< agent 2 in the plane; unit vectors to agent 1 and to C_hat's side
  Geometry(const Vec3& x1, const Vec3& x2, const Vec3& c)
      : lhat2c(xy_norm(x2 - c)), ell12(xy_norm(x1 - x2)), dz1(x1.z() - c.z()), dz2(x2.z() - c.z()),
        th_c(angle_at_agent2(lhat2c, ell12, xy_norm(x1 - c))), a2(x2.x(), x2.y()) {
    along = ell12 > 1e-9 ? Eigen::Vector2d(x1.x() - x2.x(), x1.y() - x2.y()) / ell12 : Eigen::Vector2d(1, 0);
    across = Eigen::Vector2d(-along.y(), along.x());
    if (across.dot(Eigen::Vector2d(c.x(), c.y()) - a2) < 0) across = -across;
  }

  Readings readings(double l1j, double l2j) const {
    // Ground-plane projection of the range, taking the target's height as C_hat's. The paper writes z_2 for
    // both agents, which is the same when they share a height; each agent's own z is right when they do not.
    const double lt1 = std::sqrt(std::max(0.0, l1j * l1j - dz1 * dz1));
    const double lt2 = std::sqrt(std::max(0.0, l2j * l2j - dz2 * dz2));
    if (!(ell12 > 1e-9)) {
      // Agents coincide in plane: no angle, use the triangle bound; the target is anywhere on a circle.
      const double d = lt2 + lhat2c;
      return {{a2, a2}, {d, d}};
    }
    const Angle th_j = angle_at_agent2(lt2, ell12, lt1);
    // cos(th_C -+ th_j) expanded, so no acos or cos is evaluated; the same numbers as (19) as written.
    const double cos_diff = th_c.cos * th_j.cos + th_c.sin * th_j.sin;
    const double cos_sum = th_c.cos * th_j.cos - th_c.sin * th_j.sin;
    auto dist = [&](double cos_angle) {
      return std::sqrt(std::max(0.0, lt2 * lt2 + lhat2c * lhat2c - 2.0 * lt2 * lhat2c * cos_angle));  // (19)
    };
    const Eigen::Vector2d on_line = a2 + lt2 * th_j.cos * along, off_line = lt2 * th_j.sin * across;
    return {{on_line + off_line, on_line - off_line}, {dist(cos_diff), dist(cos_sum)}};
  }

};

/// The hidden targets' part of max_j d_j: each track's planar distance from C_hat plus its margin.
double located_requirement(const RequirementSample& sample, const Vec3& c) {
  double worst = 0.0;
  for (std::size_t j = 0; j < sample.located.size(); ++j) {
    const Vec3 d = sample.located[j] - c;
    worst = std::max(worst, std::hypot(d.x(), d.y()) + sample.located_margin[j]);
  }
  return worst;
}

/// Decision (mirror ambiguity): acos is unsigned, so a target across the agents' line from C_hat is at
/// cos(th_C + th_j). The conservative reading takes the larger distance.
double reading(const Readings& r, MirrorReading mirror) {
  switch (mirror) {
    case MirrorReading::paper: return r.distance[0];
    case MirrorReading::smaller: return std::min(r.distance[0], r.distance[1]);
    case MirrorReading::larger: break;
  }
  return std::max(r.distance[0], r.distance[1]);
}

/// The pair of images, one of `now` and one of `before`, nearest each other: where a target moved from and to.
struct NearestPair {
  int now, before;
  double squared;  ///< their squared distance apart
};
NearestPair nearest_pair(const Readings& now, const Readings& before) {
  NearestPair best{0, 0, std::numeric_limits<double>::infinity()};
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b)
      if (const double apart = (now.at[a] - before.at[b]).squaredNorm(); apart < best.squared) best = {a, b, apart};
  return best;
}

}  // namespace

double largest_target_displacement(const RequirementSample& now, const RequirementSample& then, const Vec3& c) {
  const Geometry g_now(now.agents[0], now.agents[1], c), g_then(then.agents[0], then.agents[1], c);
  double largest = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < now.ranges.size(); ++i) {
    for (; n < then.target.size() && then.target[n] < now.target[i]; ++n) {}
    if (n == then.target.size() || then.target[n] != now.target[i]) continue;
    const NearestPair pair = nearest_pair(g_now.readings(now.ranges[i][0], now.ranges[i][1]),
                                          g_then.readings(then.ranges[n][0], then.ranges[n][1]));
    largest = std::max(largest, std::sqrt(pair.squared));
  }
  return largest;
}

PresentRequirement present_requirement(const RequirementSample& now, const Vec3& c, const RequirementSample* before,
                                       const Vec3& c_before, MirrorReading mirror, double target_step_max,
                                       std::vector<TargetPlace>* places) {
  // Both samples list their targets in increasing order: one merge pass reads each target once in each.
  double requirement = 0.0;                  // max_j d_j now, at `mirror` (its larger image checked, below)
  // max_j d_j now and before, each target at its nearest pair. Decision: a target ranged now but not at the step
  // before is no growth. One a camera sees again after a gap is where it was, not 1 m out in a step (at dusk the
  // lead read it so, flew the circle to radius_max's 4 m at k = 3, where the markers are seldom found, and 1 in 40
  // IMM runs lost the group: mean AS 0.99 m). One ranged before but not now still counts before: taking it out
  // too (growth from the targets of both steps alone) widened every camera row's circle, ranges went missing
  // (dusk 40 -> 54 %), and the mean AS error doubled (camera-paper Kalman 0.023 -> 0.041 m).
  std::array<double, 2> matched{0.0, 0.0};
  double target_step = 0.0;
  bool stepped = false;
  const Geometry g_now(now.agents[0], now.agents[1], c);
  const std::optional<Geometry> g_before =
      before ? std::optional<Geometry>(std::in_place, before->agents[0], before->agents[1], c_before) : std::nullopt;
  const std::size_t n_before = before ? before->ranges.size() : 0;
  std::size_t n = 0;
  if (places) places->clear();
  const auto only_before = [&](std::size_t i) {
    matched[1] = std::max(matched[1], reading(g_before->readings(before->ranges[i][0], before->ranges[i][1]), mirror));
  };
  for (std::size_t i = 0; i < now.ranges.size(); ++i) {
    const Readings r = g_now.readings(now.ranges[i][0], now.ranges[i][1]);
    double d = reading(r, mirror);
    // Both images, unless the step before rules one out; agents that coincide in the plane place it nowhere.
    TargetPlace place{r.at, g_now.ell12 > 1e-9 ? 2 : 0, 0.0};
    for (; n < n_before && before->target[n] < now.target[i]; ++n) only_before(n);
    if (n < n_before && before->target[n] == now.target[i]) {
      const Readings p = g_before->readings(before->ranges[n][0], before->ranges[n][1]);
      // The target moved from one of the step before's images to one of this step's, most likely between the
      // pair nearest each other.
      const NearestPair nearest = nearest_pair(r, p);
      const std::array<double, 2> pair = std::isfinite(nearest.squared)
                                             ? std::array<double, 2>{r.distance[nearest.now], p.distance[nearest.before]}
                                             : std::array<double, 2>{0.0, 0.0};  // no pair (images not finite)
      target_step = std::max(target_step, std::sqrt(nearest.squared));
      stepped = true;
      // Decision (mirror from motion): the target is at one of the two images now and at one of the step
      // before's, at most a target's largest step apart; the agents' line turns as they circle, so the false
      // image of one step is rarely near either image of the next. An image near neither is not where the
      // target is; when both or neither are, both stand (the larger distance for (19)).
      const auto near_before = [&](const Eigen::Vector2d& q) {
        return std::min((q - p.at[0]).norm(), (q - p.at[1]).norm()) <= target_step_max;
      };
      const bool near0 = near_before(r.at[0]), near1 = near_before(r.at[1]);
      const bool one_image = target_step_max > 0.0 && near0 != near1 && place.count == 2;
      if (one_image) place = {{near0 ? r.at[0] : r.at[1], near0 ? r.at[0] : r.at[1]}, 1, 0.0};
      if (mirror == MirrorReading::larger) {
        if (one_image) d = near0 ? r.distance[0] : r.distance[1];
        // The growth takes the target at its pair of images nearest each other: where it moved from and to.
        matched = {std::max(matched[0], pair[0]), std::max(matched[1], pair[1])};
      } else {
        matched = {std::max(matched[0], d), std::max(matched[1], reading(p, mirror))};
      }
      ++n;
    }
    requirement = std::max(requirement, d);
    if (places) places->push_back(place);
  }
  for (; n < n_before; ++n) only_before(n);
  const double hidden = located_requirement(now, c);
  if (places)
    for (std::size_t j = 0; j < now.located.size(); ++j) {
      const Eigen::Vector2d at(now.located[j].x(), now.located[j].y());
      places->push_back({{at, at}, 1, now.located_margin[j]});
    }
  requirement = std::max(requirement, hidden);
  if (!before) return {requirement, 0.0, 0.0, false};
  matched = {std::max(matched[0], hidden), std::max(matched[1], located_requirement(*before, c_before))};
  return {requirement, std::max(0.0, matched[0] - matched[1]), target_step, stepped};
}

double target_distance_from_center(const Vec3& x1, const Vec3& x2, const Vec3& c, double l1j, double l2j,
                                   bool conservative_mirror) {
  return reading(Geometry(x1, x2, c).readings(l1j, l2j),
                 conservative_mirror ? MirrorReading::larger : MirrorReading::paper);
}

double requirement_at(const RequirementSample& sample, const Vec3& c, MirrorReading mirror) {
  double worst = 0.0;
  if (!sample.ranges.empty()) {
    const Geometry geometry(sample.agents[0], sample.agents[1], c);
    for (const auto& l : sample.ranges) worst = std::max(worst, reading(geometry.readings(l[0], l[1]), mirror));
  }
  return std::max(worst, located_requirement(sample, c));
}

RadiusRule::RadiusRule(const Gains& g) : g_(g), samples_(static_cast<std::size_t>(g.radius_hold_steps) + 1) {}

void RadiusRule::set_gains(const Gains& g) {
  const bool relevel = g.radius_step != g_.radius_step || g.b != g_.b;
  if (g.radius_hold_steps != g_.radius_hold_steps) {
    // Keep the newest samples, oldest first, in a ring of the new length.
    std::vector<RequirementSample> resized(static_cast<std::size_t>(g.radius_hold_steps) + 1);
    const int keep = std::min(count_, static_cast<int>(resized.size()));
    for (int i = 0; i < keep; ++i) resized[static_cast<std::size_t>(i)] = std::move(samples_[static_cast<std::size_t>(
        (newest_ - (keep - 1 - i) + static_cast<int>(samples_.size())) % static_cast<int>(samples_.size()))]);
    samples_ = std::move(resized);
    count_ = keep;
    newest_ = keep - 1;
  }
  g_ = g;
  if (relevel && started_) radius_ = level_ + g_.b;
}

double RadiusRule::lookahead_target_step(int lookahead) const {
  double largest = std::numeric_limits<double>::quiet_NaN();
  // A span longer than asked bounds the shorter one too (a target's displacement over it), a shorter one does not.
  for (const Lookahead& l : lookahead_)
    if (l.steps >= lookahead && !(l.displacement <= largest)) largest = l.displacement;
  return largest;
}

const RequirementSample& RadiusRule::kept(int age) const {
  const int n = static_cast<int>(samples_.size());
  return samples_[static_cast<std::size_t>((newest_ - age + n) % n)];
}

double RadiusRule::level_for(double requirement) const {
  // A tiny tolerance so that an exact multiple of q does not jump a level on rounding error.
  const double q = g_.radius_step;
  return std::max(0.0, std::ceil((requirement - 1e-9) / q)) * q;
}

double RadiusRule::update(const RequirementSample& sample, const Vec3& c, const Vec3& h, int lookahead) {
  const MirrorReading mirror = g_.conservative_mirror ? MirrorReading::larger : MirrorReading::paper;
  // Where the centre was `age` steps ago, by the present estimate.
  const auto then = [&](int age) { return Vec3(c - static_cast<double>(age) * h); };
  const PresentRequirement present = present_requirement(sample, c, count_ > 0 ? &kept(0) : nullptr, then(1), mirror,
                                                         g_.range_jump_limit, &places_);
  const double requirement = present.requirement, growth = present.growth;
  if (!std::isfinite(requirement) || !std::isfinite(growth)) return hold();
  newest_ = (newest_ + 1) % static_cast<int>(samples_.size());
  samples_[static_cast<std::size_t>(newest_)] = sample;  // the slot's vectors keep their capacity
  count_ = std::min(count_ + 1, static_cast<int>(samples_.size()));
  ++updates_;
  requirement_ = requirement;

  put_in_window(growth_, growth_at_, growth_max_, growth);
  put_in_window(steps_, growth_at_, step_max_, present.target_step);
  if (present.target_step_seen) ++steps_seen_;
  Lookahead& span = lookahead_[static_cast<std::size_t>(growth_at_)];
  span = {};
  if (lookahead > 1)
    for (int i = 1; i < count_; ++i)
      if (const RequirementSample& older = kept(i); sample.step - older.step >= lookahead) {
        span = {lookahead, largest_target_displacement(sample, older, c)};
        break;
      }
  growth_at_ = (growth_at_ + 1) % kGrowthWindow;
  const double wanted = level_for(requirement + g_.radius_lead * growth_max_);
  if (!started_) {
    started_ = true;
    level_ = wanted;
  } else if (wanted > level_) {
    level_ = wanted;  // rise at once
    ++changes_;
    since_change_ = 0;
  } else if (++since_change_ >= g_.radius_hold_steps || updates_ <= g_.radius_hold_steps) {
    // Fall when every sample of the window, read at the present estimate, kept the margin below the next lower
    // level; oldest first, as the oldest of a shrinking requirement is the one that stops it. The hold is against
    // a requirement that dips and comes back, not for the clearance (this step's requirement, read conservatively,
    // raises r at once), so a past sample is read at its nearer mirror image: the two agree once the agents are
    // opposite (their line passes through C_hat), and before that the farther image holds the start's circle.
    const MirrorReading past = g_.conservative_mirror ? MirrorReading::smaller : MirrorReading::paper;
    const double ceiling = level_ - g_.radius_step - g_.radius_fall_margin;
    const int window = std::max(1, std::min(count_, g_.radius_hold_steps));
    // This step first: above the ceiling, no past sample is read.
    double window_max = requirement;
    bool below = requirement <= ceiling;
    for (int age = window - 1; age >= 1 && below; --age) {
      const double d = requirement_at(kept(age), then(age), past);
      window_max = std::max(window_max, d);
      below = d <= ceiling;
    }
    // Never below the lead's level: r would rise again on the next step.
    if (below && std::max(wanted, level_for(window_max + g_.radius_fall_margin)) < level_) {
      level_ = std::max(wanted, level_for(window_max + g_.radius_fall_margin));
      ++changes_;
      since_change_ = 0;
    }
  }
  radius_ = level_ + g_.b;
  return radius_;
}

double RadiusRule::raise_to(double radius) {
  const double wanted = level_for(radius - g_.b);
  if (started_ && wanted > level_) {
    level_ = wanted;
    ++changes_;
    since_change_ = 0;
    radius_ = level_ + g_.b;
  }
  return radius_;
}

}  // namespace encircle
