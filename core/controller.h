#pragma once
// Preset trajectory Upsilon and the distributed anti-synchronisation controllers (18).
#include "core/types.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace encircle {

/// Upsilon(r, k) = r [sin(rho k pi) cos(el), cos(rho k pi), cos(rho k pi) sin(el)],
/// el = atan2(z_1 - C_hat_z, |(x_1 - C_hat)_xy|); `start_phase` is added to rho k pi (the paper's: 0).
inline Vec3 preset_trajectory(double r, double rho, std::int64_t k, const Vec3& x1, const Vec3& center_estimate,
                              double start_phase = 0.0) {
  const Vec3 d = x1 - center_estimate;
  // cos(el), sin(el) of el = atan2(dz, h) without the trigonometry: h / |d| and dz / |d|.
  const double h = std::sqrt(d.x() * d.x() + d.y() * d.y()), len = std::sqrt(h * h + d.z() * d.z());
  const double cos_el = len > 0 ? h / len : 1.0, sin_el = len > 0 ? d.z() / len : 0.0;
  const double phase = rho * static_cast<double>(k) * M_PI + start_phase;
  const double s = std::sin(phase), c = std::cos(phase);
  return r * Vec3(s * cos_el, c, c * sin_el);
}

struct Commands {
  std::array<Vec3, 2> u;
  std::array<bool, 2> saturated{false, false};
  std::array<bool, 2> fenced{false, false};  ///< cut at the geofence (fence_in)
};

/// Beyond the paper: the box in the plane the agents never leave (gains.geofence_*).
struct Geofence {
  double x_min, x_max, y_min, y_max;
};

/// Cuts `u` so that x + u lies in the fence's box: the agent stops at the fence rather than cross it, and one
/// outside it (a take-off beyond it) is brought back in, no faster than max_step. Returns whether it cut.
inline bool fence_in(const Vec3& x, Vec3& u, const Geofence& box, double max_step) {
  Vec3 next = x + u;
  if (next.x() >= box.x_min && next.x() <= box.x_max && next.y() >= box.y_min && next.y() <= box.y_max) return false;
  next.x() = std::clamp(next.x(), box.x_min, box.x_max);
  next.y() = std::clamp(next.y(), box.y_min, box.y_max);
  u = next - x;
  if (const double n = u.norm(); n > max_step) u *= max_step / n;
  return true;
}

/// u_1 = beta (x_1 - C_hat + Upsilon) + h_hat, u_2 = beta (x_2 - C_hat - Upsilon) + h_hat (18), each clipped to
/// |u_i| <= max_step (Assumption 1) along its own direction.
///
/// `upsilon_advance` = Upsilon(k + 1) - Upsilon(k), or zero for (18) as published. Beyond the paper: with
/// e_1 = x_1 - C + Upsilon, (18) gives e_1(k+1) = (1 + beta) e_1(k) + dUpsilon + (h - h_hat), so the agents trail
/// their points by |dUpsilon| / |beta| for good (about r rho pi / 0.85 = 0.3 m at the paper's gains). Steering to
/// where the point will be (u_1 -= dUpsilon, u_2 += dUpsilon) removes that term and leaves the error dynamics
/// (1 + beta), hence the proven range of beta (35), as they were; the AS error e_1 + e_2 does not see it at all.
inline Commands dasc(const std::array<Vec3, 2>& x, const Vec3& center_estimate, const Vec3& upsilon,
                     const Vec3& upsilon_advance, const Vec3& displacement_prediction, double beta, double max_step) {
  Commands out;
  out.u[0] = beta * (x[0] - center_estimate + upsilon) + displacement_prediction;  // (18)
  out.u[1] = beta * (x[1] - center_estimate - upsilon) + displacement_prediction;  // (18)
  out.u[0] -= upsilon_advance;
  out.u[1] += upsilon_advance;
  for (int i = 0; i < 2; ++i) {
    const double n = out.u[i].norm();
    if (n > max_step) {
      out.u[i] *= max_step / n;
      out.saturated[i] = true;
    }
  }
  return out;
}

}  // namespace encircle
