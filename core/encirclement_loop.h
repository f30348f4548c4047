#pragma once
// The paper's estimate-control loop, one step at a time (ALGORITHM.md §2), composed of the units beside it.
#include "core/center_estimator.h"
#include "core/gains.h"
#include "core/radius.h"
#include "core/range_screen.h"
#include "core/target_images.h"
#include "core/target_tracks.h"
#include "core/types.h"

#include <optional>
#include <vector>

namespace encircle {

struct LoopSetup {
  Vec3 center_estimate = Vec3::Zero();  ///< C_hat(0) before the first correction
  std::vector<double> target_weights;   ///< gamma_j, sum 1; size M
  /// Upsilon's phase at k = 0 [rad]; the paper's is 0. Where on the circle a run starts is arbitrary: the tests
  /// turn it to compare controllers at the same places (Scenario.OverStartPhases...).
  double start_phase = 0.0;
};

/// Missing ranges (masked or non-finite) never reach the arithmetic. psi_j (8) needs both agents' ranges to target
/// j. A step on which no target is ranged by both agents:
/// - the estimator predicts only: C_hat(k) = C_hat(k-1) + h_hat(k-1), xi is held;
/// - no displacement output is formed, so the FWNN neither trains on this step nor on the next (dpsi needs two
///   consecutive measured psi); it keeps predicting from the last observed dpsi;
/// - the radius is held at r(k-1) (before any requirement: the blind start below);
/// - the controller runs on the predicted centre, so the agents keep circling.
/// A step on which some targets are ranged by both agents and some are not (a camera's occluded target, a
/// dropout) is measured (flagged kPartialRanges) once every target's track is located (target_tracks.h): (9) with
/// each unranged target's psi_j from its track; or, before the radius has had any requirement, as the centre of the
/// targets ranged; otherwise it predicts as above. A filter given psi's variance from images takes the tracks not
/// located too, each with its spread, on every such step. The radius takes a target not ranged from its track, and
/// is held while a target is not located. A step with every target ranged is the paper's (9), unchanged.
/// A range the screen catches (frozen or jumping sensor, range_screen.h) is missing in the same sense, and flagged.
class EncirclementLoop {
 public:
  EncirclementLoop(const Gains& gains, const LoopSetup& setup);

  /// One step; the result stays valid until the next step.
  const StepResult& step(const Frame& frame);
  const StepResult& last() const { return last_; }

  /// New gains from the next step on. Precondition: !has_errors(validate(gains)). A change of estimator starts
  /// the new one from the current C_hat and h_hat, so the agents do not jump.
  void set_gains(const Gains& gains);
  const Gains& gains() const { return gains_; }

  const Mat3& covariance() const { return last_.covariance; }
  int radius_changes() const { return radius_.changes(); }
  std::size_t target_count() const { return gamma_.size(); }

 private:
  Gains gains_;
  double start_phase_;  ///< LoopSetup::start_phase
  std::vector<double> gamma_;
  std::unique_ptr<CenterEstimator> estimator_;
  RadiusRule radius_;
  RangeScreen screen_;
  std::vector<std::uint8_t> usable_;  ///< ranges that passed the screen this step
  /// A range from images farther from its track's prediction than this many standard deviations (the range's
  /// and the prediction's) is taken as missing for one step (docs/decisions.md, "A range far off its track").
  static constexpr double kOffTrackSigmas = 5.0;
  std::vector<std::uint8_t> off_track_;  ///< ranges left out as off their track on the step before
  /// Leaves out of usable_ the ranges from images far off their tracks' predictions; returns kRangeOffTrack if any.
  std::uint32_t screen_against_tracks(const Frame& f, const std::array<Vec3, 2>& x_then);
  std::optional<TargetTracks> tracks_;  ///< from the first step lacking a range
  TargetTracks::Besides besides_;       ///< what this step tells the tracks besides psi_j
  std::vector<std::uint8_t> ranged_;  ///< targets ranged by both agents this step
  std::vector<double> psi_j_;         ///< their psi_j (8)
  std::vector<double> psi_var_;       ///< and its variance (TargetTracks::psi_variance)
  std::vector<std::uint8_t> blind_subset_;  ///< the targets ranged on the last blind-start step (none: empty)
  TargetImages images_;               ///< where each target is across the agents' line
  std::vector<double> l1_, l2_, range_var_;  ///< this step's ranges to each target, and each one's variance
  RequirementSample sample_;          ///< this step's radius requirement, as read by radius_
  double blind_radius_ = 0.0;         ///< r before the first radius requirement (0: not yet needed)
  /// Where the targets can be on a step without a radius requirement, for the clearance guard, and for the
  /// requirement of a step with a target not located (its disk): the mirror images of each target both agents
  /// ranged, the tracks located, and for the targets without either the group's disk about C_hat (`center`), as
  /// wide as the farthest target placed, where `group_disk`; with none placed, nothing is kept clear of.
  void known_places(const std::array<Vec3, 2>& x_then, const Frame& f, const Vec3& center, bool group_disk);
  std::vector<TargetPlace> blind_places_;
  /// The agents' positions of the last kMaxRangeAge + 1 steps, at [k % size] with their k: ranges that are
  /// range_age steps old are paired with the positions of their own step.
  struct PastAgents {
    std::int64_t k = -1;
    std::array<Vec3, 2> x{Vec3::Zero(), Vec3::Zero()};
  };
  std::array<PastAgents, kMaxRangeAge + 1> past_;
  bool known_step(std::int64_t k, int age) const;  ///< whether the positions of step k - age are kept
  /// The age, within f.range_age_spread of `stated`, that the ranges are paired with (the .cpp says how).
  int pair_uncertain_age(const Frame& f, int stated);
  /// Each target's mirror images as last paired from ranges of an uncertain age, and the step they were paired on;
  /// older than kReferenceSteps they are not compared with (the target may have walked).
  std::vector<std::array<Eigen::Vector2d, 2>> reference_;
  std::vector<std::int64_t> reference_k_;
  static constexpr std::size_t kLagAgreement = 3;
  std::array<int, kLagAgreement> lag_offsets_{};  ///< the last clear pairings' ages minus the stated ones
  std::size_t lag_next_ = 0;
  static constexpr std::int64_t kReferenceSteps = 10;
  static constexpr double kDecisiveShift = 0.25;  ///< [m] per target, for another step than the stated one
  StepResult last_;
};

}  // namespace encircle
