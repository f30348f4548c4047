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

/// What one step's requirement max_j d_j is computed from, kept so that the radius rule can read it again at a
/// later, better estimate of the centre: where the agents were when they ranged, the ranges of every target both
/// agents ranged, and the hidden targets' track positions with their margins.
struct RequirementSample {
  std::int64_t step = 0;                      ///< k of the ranges (k - range_age of the frame)
  std::array<Vec3, 2> agents{Vec3::Zero(), Vec3::Zero()};
  std::vector<std::uint32_t> target;          ///< j of each target both agents ranged, increasing
  std::vector<std::array<double, 2>> ranges;  ///< and its (l_1j, l_2j)
  std::vector<Vec3> located;                  ///< a hidden target's position, from its track
  std::vector<double> located_margin;         ///< and how far beyond it the target may be [m]

  void clear() { target.clear(), ranges.clear(), located.clear(), located_margin.clear(); }
};

/// Which of the two mirror readings of d_j (19) to take: the paper's (cos(th_C - th_j)), the larger, the smaller.
enum class MirrorReading { paper, larger, smaller };

/// max_j d_j (19) of `sample` seen from `center_estimate`: d_j from the ranges at the `mirror` reading, or the
/// track's planar distance plus its margin; 0 for an empty sample.
double requirement_at(const RequirementSample& sample, const Vec3& center_estimate, MirrorReading mirror);

/// Where one target can be in the plane at the ranges' step: one or both mirror images of its ranges (19), or its
/// track; `margin` is how far beyond those points it may be (a track's uncertainty; 0 for ranges).
struct TargetPlace {
  std::array<Eigen::Vector2d, 2> at;
  int count = 1;  ///< how many of `at` hold (1: the step before ruled one image out, or a track)
  double margin = 0.0;
};

struct PresentRequirement {
  double requirement;  ///< max_j d_j of this step
  double growth;       ///< max(0, its growth from the step before), each target at its nearest pair of images
  double target_step;  ///< the largest planar step of a target ranged at both steps, at its nearest pair of images
  bool target_step_seen;  ///< some target was ranged at both steps
};
/// This step's max_j d_j and its growth from `before` (the step before, seen from `before_center`; none: growth 0).
/// With the larger reading, an image of target j farther than target_step_max from both of the step before's
/// images is not taken (0: every image is). `places`, when given, receives where each target of `now` can be.
PresentRequirement present_requirement(const RequirementSample& now, const Vec3& center_estimate,
                                       const RequirementSample* before, const Vec3& before_center,
                                       MirrorReading mirror, double target_step_max,
                                       std::vector<TargetPlace>* places = nullptr);

/// The largest planar displacement of a target both samples ranged, each at its pair of images nearest each other
/// (the one way it can have moved from `then` to `now`), its height taken as C_hat's; 0 with no target in common.
double largest_target_displacement(const RequirementSample& now, const RequirementSample& then,
                                   const Vec3& center_estimate);

/// R{.}: quantised ceiling with hysteresis.
/// Decision (rounding): rounding to the nearest level lets a target sit closer than b to the circle, so r rises
/// at once to ceil(D / q) q + b and falls only when D has stayed radius_fall_margin below the next lower level
/// for radius_hold_steps consecutive steps since r last changed, then to the lowest level that kept that margin
/// over those steps (and not below the lead's level, or r would rise again on the next step).
/// Decision (lead): the agents reach a new radius only on the next step, and then only by the factor 1 + beta of
/// the DASC, so a target moving out (D growing) would sit closer than b for a step or two. The rise is decided on
/// D + radius_lead * G, G the largest one-step growth max(0, D(i) - D(i-1)) over the last kGrowthWindow steps (a
/// target not ranged at step i - 1 adds none at step i: one seen again after a gap has not moved out by its distance):
/// where the farthest target can be at the rate it has recently moved out (a random walk's next step is as large
/// as its recent ones, not as its last one).
/// Decision (read again at the present estimate): D is a distance from C_hat, and C_hat moves for two reasons: the
/// targets move, and the estimate corrects itself (by 2 m at k = 2 on the paper scenario, as it converges). Read
/// at the estimate of their own step, past requirements mistake a correction for the targets moving: a correction
/// towards the group reads as D growing (a lead to 10 m) and the hold keeps the circle the wrong first guess
/// needed (3.8 m) for 20 steps. So the growth D(k) - D(k-1) and the hold's window are read from the kept samples at
/// the present estimate, moved back by h_hat per step: C_hat(k) - i h_hat(k) for the sample i steps old. While
/// the estimate only predicts, the two readings agree. In the first radius_hold_steps steps the window is every
/// sample since the start, whatever changed r: the start's circle was drawn around a guess. A past sample is read
/// at its nearer mirror image (the hold is against a requirement that dips and returns), this step's at the larger
/// one unless the step before rules that image out (present_requirement).
class RadiusRule {
 public:
  explicit RadiusRule(const Gains& g);
  void set_gains(const Gains& g);

  /// r(k) for this step's sample, seen from C_hat of the ranges' step, moving `displacement` a step. `lookahead`:
  /// how many steps after the sample's the clearance guard must bound the targets for (1 + the ranges' age).
  double update(const RequirementSample& sample, const Vec3& center_estimate, const Vec3& displacement,
                int lookahead = 1);
  /// D = max_j d_j of the last update.
  double requirement() const { return requirement_; }
  /// Where each target could be at the last update's ranges (the clearance guard's input).
  const std::vector<TargetPlace>& places() const { return places_; }
  /// The largest target step seen over the last kGrowthWindow updates [m].
  double recent_target_step() const { return step_max_; }
  /// Decision (a camera's latency, docs/decisions.md): the largest displacement of a target over at least
  /// `lookahead` steps seen over the last kGrowthWindow updates, measured between samples that many steps apart;
  /// NaN when none was. The step between two fixes is mostly their error (0.2-0.5 m a step of targets walking
  /// 0.005 m on the paper camera scenario, with the agents on either side of the group); lookahead times it counts
  /// that error once per step of the image's age, and three steps of age flew the agents out of the cameras' reach.
  /// Measured over the span itself, the fixes' error counts once.
  double lookahead_target_step(int lookahead) const;
  /// How many updates have measured a target's step (a target ranged on two consecutive updates).
  std::int64_t target_steps_seen() const { return steps_seen_; }
  /// Raise r to at least `radius` now, quantised upwards as a rise of (19) is, and hold it as any rise.
  double raise_to(double radius);
  /// r(k) = r(k-1) on a step without a requirement (missing ranges). Before any requirement: b.
  double hold() const { return started_ ? radius_ : g_.b; }
  /// Whether any requirement has been given yet.
  bool started() const { return started_; }

  int changes() const { return changes_; }

 private:
  double level_for(double requirement) const;
  /// The sample `age` steps before the newest (0: the newest); age < count_.
  const RequirementSample& kept(int age) const;

  Gains g_;
  bool started_ = false;
  double level_ = 0.0;   ///< quantised requirement; r = level + b
  double radius_ = 0.0;
  double requirement_ = 0.0;
  std::vector<RequirementSample> samples_;  ///< ring of the last radius_hold_steps + 1 samples
  int newest_ = -1;
  int count_ = 0;
  std::int64_t updates_ = 0;
  int since_change_ = 0;  ///< updates since r last rose or fell, the current one included
  static constexpr int kGrowthWindow = 16;
  std::array<double, kGrowthWindow> growth_{};  ///< ring of recent one-step growths of D
  int growth_at_ = 0;
  double growth_max_ = 0.0;  ///< the ring's largest entry, scanned again only when that entry leaves it
  std::array<double, kGrowthWindow> steps_{};  ///< ring of recent largest target steps, beside growth_
  double step_max_ = 0.0;
  struct Lookahead {
    int steps = 0;  ///< the span it was measured over is at least this; 0: empty
    double displacement = 0.0;
  };
  std::array<Lookahead, kGrowthWindow> lookahead_{};  ///< beside growth_, for lookaheads beyond one step
  std::int64_t steps_seen_ = 0;
  std::vector<TargetPlace> places_;
  int changes_ = 0;
};

}  // namespace encircle
