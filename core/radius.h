#pragma once
// Dynamic encirclement radius (19): the farthest target from the estimated centre, found from ranges alone,
// quantised upwards with hysteresis, plus the clearance b.
#include "core/gains.h"
#include "core/types.h"

#include <array>
#include <cstdint>
#include <vector>

namespace encircle {

/// Ground-plane distance of target j from C_hat, from the ranges l_1j, l_2j (19).
double target_distance_from_center(const Vec3& x1, const Vec3& x2, const Vec3& center_estimate, double l1j,
                                   double l2j, bool conservative_mirror);

/// max_j d_j over the frame's targets, seen from `agents` (where the agents were when the ranges were measured):
/// over every target (each range valid), or over those with `ranged[j]` set (0 when none is).
double radius_requirement(const Frame& f, const std::array<Vec3, 2>& agents, const Vec3& center_estimate,
                          bool conservative_mirror, const std::vector<std::uint8_t>& ranged = {});

/// R{.}: quantised ceiling with hysteresis.
/// Decision (rounding): rounding to the nearest level lets a target sit closer than b to the circle, so r rises
/// at once to ceil(D / q) q + b and falls only after D has stayed radius_fall_margin below the next lower level
/// for radius_hold_steps consecutive steps, then to the lowest level that kept that margin over those steps.
/// Decision (lead): the agents reach a new radius only on the next step, and then only by the factor 1 + beta of
/// the DASC, so a target moving out (D growing) would sit closer than b for a step or two. The rise is decided on
/// D + radius_lead * G, G the largest one-step growth max(0, D(i) - D(i-1)) over the last kGrowthWindow steps:
/// where the farthest target can be at the rate it has recently moved out (a random walk's next step is as large
/// as its recent ones, not as its last one).
class RadiusRule {
 public:
  explicit RadiusRule(const Gains& g) : g_(g) {}
  void set_gains(const Gains& g);

  /// r(k) for requirement D = max_j d_j.
  double update(double requirement);
  /// r(k) = r(k-1) on a step without a requirement (missing ranges). Before any requirement: b.
  double hold() const { return started_ ? radius_ : g_.b; }
  /// Whether any requirement has been given yet.
  bool started() const { return started_; }

  int changes() const { return changes_; }

 private:
  double level_for(double requirement) const;

  Gains g_;
  bool started_ = false;
  double level_ = 0.0;   ///< quantised requirement; r = level + b
  double radius_ = 0.0;
  int below_count_ = 0;
  double window_max_ = 0.0;  ///< largest requirement since below_count_ started
  static constexpr int kGrowthWindow = 16;
  double last_requirement_ = 0.0;
  std::array<double, kGrowthWindow> growth_{};  ///< ring of recent one-step growths of D
  int growth_at_ = 0;
  double growth_max_ = 0.0;  ///< the ring's largest entry, scanned again only when that entry leaves it
  int changes_ = 0;
};

}  // namespace encircle
