#include "core/target_images.h"

#include <algorithm>
#include <cmath>

namespace encircle {

std::optional<AgentsLine> agents_line(const Vec3& x1, const Vec3& x2, double target_height) {
  const Eigen::Vector2d a1(x1.x(), x1.y()), a2(x2.x(), x2.y());
  const double length = (a1 - a2).norm();
  if (!(length > 1e-6) || !std::isfinite(target_height)) return std::nullopt;
  AgentsLine line;
  line.from = a2;
  line.along = (a1 - a2) / length;
  line.across = Eigen::Vector2d(-line.along.y(), line.along.x());
  line.length = length;
  line.dz1 = x1.z() - target_height;
  line.dz2 = x2.z() - target_height;
  return line;
}

MirrorImages mirror_images(const AgentsLine& line, double l1, double l2) {
  // The ground-plane ranges at the targets' height, and the target's place along the line from agent 2 and off it
  // (the two circles' intersections).
  MirrorImages m;
  m.ground1 = std::sqrt(std::max(0.0, l1 * l1 - line.dz1 * line.dz1));
  m.ground2 = std::sqrt(std::max(0.0, l2 * l2 - line.dz2 * line.dz2));
  const double ell = line.length;
  m.along = (m.ground2 * m.ground2 - m.ground1 * m.ground1 + ell * ell) / (2.0 * ell);
  m.off = std::sqrt(std::max(0.0, m.ground2 * m.ground2 - m.along * m.along));
  const Eigen::Vector2d foot = line.from + m.along * line.along;
  m.at = {foot + m.off * line.across, foot - m.off * line.across};
  return m;
}

TargetImages::TargetImages(std::size_t targets)
    : before_(targets), before_valid_(targets, 0), at_(targets, Vec2::Zero()), velocity_(targets, Vec2::Zero()),
      coast_(targets, 0), resolved_(targets, 0) {
  out_.value.assign(targets, 0.0);
  out_.variance.assign(targets, 0.0);
  out_.off.assign(targets, 0.0);
  out_.valid.assign(targets, 0);
  out_.told_apart.assign(targets, 0);
}

const TargetImages::Across& TargetImages::step(const Vec3& x1, const Vec3& x2, double target_height,
                                               const std::vector<double>& l1, const std::vector<double>& l2,
                                               const std::vector<std::uint8_t>& ranged,
                                               const std::vector<double>& range_variance) {
  const std::size_t m = before_.size();
  std::fill(out_.valid.begin(), out_.valid.end(), 0);
  std::fill(out_.told_apart.begin(), out_.told_apart.end(), 0);
  const std::optional<AgentsLine> line = agents_line(x1, x2, target_height);
  if (!line) {
    // Agents one above the other: no line, no images. Nothing resolved carries over.
    std::fill(before_valid_.begin(), before_valid_.end(), 0);
    std::fill(resolved_.begin(), resolved_.end(), 0);
    out_.direction.setZero();
    return out_;
  }
  const double ell = line->length;
  const Vec2& a2 = line->from;
  const Vec2& across = line->across;
  out_.direction = Vec3(across.x(), across.y(), 0.0);
  out_.line = across.dot(a2);
  for (std::size_t j = 0; j < m; ++j) {
    if (!ranged[j]) {
      // Not ranged: its images are not known this step; the place it was resolved to is carried on, and the
      // next step that ranges it is tested against that.
      before_valid_[j] = 0;
      coast_[j] = std::min(coast_[j] + 1, kMaxCoastSteps + 1);  // beyond the limit the count is not needed
      continue;
    }
    const MirrorImages images = mirror_images(*line, l1[j], l2[j]);
    const double lt1 = images.ground1, lt2 = images.ground2, t = images.along, off = images.off;
    const std::array<Vec2, 2>& image = images.at;
    out_.off[j] = off;
    // off^2 = lt2^2 - t^2 moves by 2 lt2 (1 - t/ell) dl2 + 2 (t/ell) lt1 dl1; off's variance from it, kept finite
    // at off = 0 (where off's spread is the square root of off^2's).
    const double w2 = lt2 * (1.0 - t / ell), w1 = t * lt1 / ell;
    const double var_off2 = 4.0 * (w2 * w2 + w1 * w1) * range_variance[j];
    const double var_off = var_off2 / (4.0 * off * off + 2.0 * std::sqrt(var_off2) + 1e-300);
    // What the ranges' noise model says, and what the resolved targets' own steps off their prediction say
    // (residual_): a range noise larger than the model's shows there, and so does motion no velocity predicts.
    const double noise = std::sqrt(var_off + residual_);

    // Which image: the one nearer where the target was resolved last, carried on at its velocity; or, with
    // none, nearer either image of the step before. Decided only when the other is clearly farther.
    int chosen = -1;
    const bool tracked = resolved_[j] && coast_[j] <= kMaxCoastSteps;
    const Vec2 predicted = at_[j] + static_cast<double>(coast_[j] + 1) * velocity_[j];  // at this step
    if (off > noise && (tracked || before_valid_[j])) {
      std::array<double, 2> d{};
      for (int i = 0; i < 2; ++i) {
        const Vec2& p = image[static_cast<std::size_t>(i)];
        d[static_cast<std::size_t>(i)] =
            tracked ? (p - predicted).norm() : std::min((p - before_[j][0]).norm(), (p - before_[j][1]).norm());
      }
      const int near = d[0] <= d[1] ? 0 : 1;
      const double d_near = d[static_cast<std::size_t>(near)], d_far = d[static_cast<std::size_t>(1 - near)];
      if (d_far > kDecisive * d_near + 2.0 * noise) chosen = near;
      if (chosen >= 0 && tracked) residual_ += kResidualWeight * (d_near * d_near - residual_);
    }
    const double base = out_.line;
    if (chosen >= 0) {
      const Vec2& now = image[static_cast<std::size_t>(chosen)];
      out_.value[j] = base + (chosen == 0 ? off : -off);
      out_.variance[j] = var_off + residual_;
      // The velocity from the last two places resolved, smoothed: what carries the prediction over the steps
      // the target is too near the line to tell its images apart.
      const Vec2 step_velocity = tracked ? Vec2((now - at_[j]) / static_cast<double>(coast_[j] + 1)) : Vec2::Zero();
      velocity_[j] = tracked ? Vec2(0.5 * (velocity_[j] + step_velocity)) : Vec2::Zero();
      at_[j] = now;
      coast_[j] = 0;
      resolved_[j] = 1;
    } else {
      coast_[j] = std::min(coast_[j] + 1, kMaxCoastSteps + 1);
      // Not told apart (the target near the line, its images near each other): it is within off of their
      // midpoint, on one side or the other. Where it is carried on from its last resolution, that place held to
      // the interval, with the interval's spread; else nothing is known across the line.
      if (tracked) {
        out_.value[j] = std::clamp(across.dot(predicted), base - off, base + off);
        out_.variance[j] = off * off + var_off + residual_;
        chosen = 2;
      }
    }
    out_.valid[j] = chosen >= 0;
    out_.told_apart[j] = chosen == 0 || chosen == 1;
    before_[j] = image;
    before_valid_[j] = 1;
  }
  return out_;
}

}  // namespace encircle
