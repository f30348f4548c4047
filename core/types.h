#pragma once
// Plain data that enters and leaves core/. No I/O, no clocks: sources fill a Frame, the loop returns a
// StepResult, and everything outside core/ talks to the math only through these two structs.
#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <vector>

namespace encircle {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

/// What is known about the world at step k. Ranges and displacements are what a real agent measures;
/// the truth block is filled only by the simulator (or a log that recorded it).
/// Coordinates and ranges beyond 1000 km are not a scene for this method: the loop rejects such agent positions
/// and treats such ranges as missing, which also keeps every square far from overflow.
constexpr double kMaxMetres = 1e6;
/// Seconds per step that scenarios, rigs and logs may declare: from a 1 kHz loop to one step an hour. Below it the
/// replay clock's frames per wall second overflow; no vehicle is steered faster or slower than this.
constexpr double kMinStepSeconds = 1e-3;
constexpr double kMaxStepSeconds = 3600.0;
/// The oldest ranges a frame may carry, in steps (Frame::range_age): a camera's latency at the loop's rate.
constexpr int kMaxRangeAge = 15;

/// What a camera sensor saw of one target this step, for logs and people (the loop reads only the range).
struct RangeDetection {
  std::uint8_t seen = 0;           ///< 1: some marker of the target was found and gave a range
  std::uint8_t faces = 0;          ///< markers of the target found (a cube shows one to three)
  float reprojection_error = 0.f;  ///< mean RMS corner error of those markers [px]; 0 when not seen
};

struct Frame {
  std::int64_t k = 0;
  double t = 0.0;                          ///< seconds since the run started
  std::array<Vec3, 2> agents{Vec3::Zero(), Vec3::Zero()};         ///< dead-reckoned x_i(k) (remark after (8))
  std::array<Vec3, 2> displacements{Vec3::Zero(), Vec3::Zero()};  ///< measured w_i(k-1) (7); zero at k = 0
  std::vector<double> ranges;              ///< l_ij(k) (7) at [i * M + j]; NaN where not measured
  std::vector<std::uint8_t> range_valid;   ///< 1 where ranges[i * M + j] was measured, same layout
  std::vector<RangeDetection> detections;  ///< camera sensors only, same layout; empty otherwise
  /// The ranges were measured this many steps before k (0..kMaxRangeAge): a camera's latency. The loop pairs them
  /// with the agents' positions of that step (docs/decisions.md, "Latency").
  int range_age = 0;
  /// range_age is known to within this many steps either way (0: exactly; at most kMaxRangeAge). A live camera's
  /// age is a guess from its latency in seconds, which a loaded machine lengthens; of the steps the ranges may be
  /// of, the loop pairs them with the one that fits the targets' last places best (docs/decisions.md, "Latency").
  int range_age_spread = 0;

  bool has_truth = false;
  std::array<Vec3, 2> agents_true{Vec3::Zero(), Vec3::Zero()};    ///< true x_i(k)
  std::vector<Vec3> targets_true;          ///< s_j(k)
  Vec3 center_true = Vec3::Zero();         ///< C(k) = sum_j gamma_j s_j(k)
  Vec3 center_displacement_true = Vec3::Zero();  ///< h(k) = C(k+1) - C(k) (3)

  std::size_t target_count() const { return ranges.size() / 2; }
  double range(int agent, std::size_t target) const { return ranges[agent * target_count() + target]; }
  bool range_ok(int agent, std::size_t target) const {
    const std::size_t idx = agent * target_count() + target;
    return range_valid[idx] != 0 && ranges[idx] >= 0.0 && ranges[idx] <= kMaxMetres;  // false for NaN
  }
};

/// Bits of StepResult::flags.
enum StepFlag : std::uint32_t {
  kMeasurementUsed = 1u << 0,     ///< some target was ranged by both agents: the estimator corrected on psi(k)
  kFwnnTrained = 1u << 1,         ///< a displacement output existed, the FWNN took a gradient step (12)
  kRadiusHeld = 1u << 2,          ///< no new radius requirement this step; r(k) = r(k-1)
  kAgent1Saturated = 1u << 3,     ///< |u_1| was clipped to the speed limit (Assumption 1)
  kAgent2Saturated = 1u << 4,
  kClearanceUnderB = 1u << 5,     ///< an agent is closer than b to a target
  kFwnnStepConditionViolated = 1u << 6,  ///< 0 < alpha psi_k (2 - alpha psi_k) failed this step (28)
  kInputRejected = 1u << 7,       ///< agent positions not finite or beyond kMaxMetres: nothing was updated
  kRangeFrozen = 1u << 8,         ///< a range repeated bit for bit while its agent moved: treated as missing
  kRangeJump = 1u << 9,           ///< a range changed more than motion allows: treated as missing this step
  kRadiusBound = 1u << 10,        ///< r(k) was cut to gains.radius_max (whether b still holds: kClearanceNotAssured)
  kPartialRanges = 1u << 11,      ///< some targets were not ranged by both agents: psi(k) from the others and the
                                  ///< group's shape (EncirclementLoop)
  kRadiusGuarded = 1u << 12,      ///< r(k) was raised so that the agents' next positions keep b (clearance_guard.h)
  kClearanceNotAssured = 1u << 13,  ///< neither a radius nor steering keeps b at k + 1 from every place a target
                                    ///< can be, a target has no place (neither ranged nor located), or nothing yet
                                    ///< bounds the targets' step: the loop does not claim b
  kSteeredClear = 1u << 14,       ///< no circle kept b: an agent's command was turned round the targets (clearance_guard.h)
  kGeofenced = 1u << 15,          ///< an agent's command was cut at the geofence (gains.geofence_*)
  kRangeAgeCorrected = 1u << 16,  ///< the ranges were paired with another step than range_age says, within
                                  ///< Frame::range_age_spread (EncirclementLoop)
  kRangeOffTrack = 1u << 17,      ///< a range from images was far off its target's track: treated as missing
                                  ///< this step (EncirclementLoop)
};

/// Everything the loop computed at step k, and the errors of ALGORITHM.md §3.
struct StepResult {
  std::int64_t k = 0;
  double t = 0.0;
  std::uint32_t flags = 0;

  Vec3 center_estimate = Vec3::Zero();         ///< C_hat(k) (14)
  Vec3 displacement_prediction = Vec3::Zero(); ///< h_hat(k) (13)
  double psi = 0.0;                            ///< psi(k) (9); NaN when not measured
  double displacement_output = 0.0;            ///< dpsi(k-1) fed to the FWNN; NaN when not formed
  double radius = 0.0;                         ///< r(k) (19)
  double radius_requirement = 0.0;             ///< max_j d_j: the farthest target from C_hat(k)
  Vec3 upsilon = Vec3::Zero();                 ///< preset trajectory Upsilon(r(k), k)
  std::array<Vec3, 2> commands{Vec3::Zero(), Vec3::Zero()};  ///< u_i(k) after saturation (18)

  /// With truth these use true positions and C; otherwise the estimated forms (x_1 + x_2 - 2 C_hat, ...).
  bool errors_from_truth = false;
  Vec3 as_error = Vec3::Zero();                ///< e = p_1C + p_2C
  std::array<Vec3, 2> agent_errors{Vec3::Zero(), Vec3::Zero()};  ///< e_1 = p_1C + Upsilon, e_2 = p_2C - Upsilon
  Vec3 center_error = Vec3::Zero();            ///< e_s = C - C_hat (16); zero without truth
  Vec3 displacement_error = Vec3::Zero();      ///< e_h = h - h_hat; zero without truth
  double clearance = 0.0;                      ///< least agent-to-target distance; +inf when none known
  Mat3 covariance = Mat3::Zero();              ///< xi(k) (15), eigenvalues within the configured bounds

  bool has(StepFlag f) const { return (flags & f) != 0; }
};

}  // namespace encircle
