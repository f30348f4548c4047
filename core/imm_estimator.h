#pragma once
// Beyond the paper: an interacting-multiple-model (IMM) filter for manoeuvring groups, on the paper's own scalar
// measurement psi = p12^T C (9). A constant-velocity Kalman filter lags a group that turns, sways or speeds up by
// as much as the manoeuvre moves it in the filter's memory. Three models run on a common state
// [C, h, a_x, a_y, omega] (h the displacement per step, a its change per step in the ground plane, omega the turn
// of h per step): constant velocity (a and omega held at 0), constant acceleration (omega held at 0), and a
// coordinated turn (h turning by omega each step, omega estimated, a held at 0), the walkers' manoeuvre. They are
// mixed each step by how well each predicted psi (Blom and Bar-Shalom's IMM: mixing, model-matched prediction and
// correction, mode probabilities from the innovations' likelihoods, combination).
#include "core/center_estimator.h"

#include <Eigen/Core>

#include <array>
#include <vector>

namespace encircle {

class ImmEstimator final : public CenterEstimator {
 public:
  using Vec9 = Eigen::Matrix<double, 9, 1>;
  using Mat9 = Eigen::Matrix<double, 9, 9>;
  /// The models, in the order of mode_probabilities().
  enum Model : int { kConstantVelocity = 0, kConstantAcceleration = 1, kCoordinatedTurn = 2, kModels = 3 };
  /// Where omega sits in the state: the slot of a_z, which no model uses (the acceleration is planar).
  static constexpr int kTurnRate = 8;

  ImmEstimator(const Gains& g, const Vec3& center, const Vec3& displacement);
  using CenterEstimator::step;
  EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance,
                     const CentreProjection& across) override;
  bool takes_across() const override { return true; }
  bool weighs_psi() const override { return true; }
  void set_gains(const Gains& g) override;

  /// mu_j(k): how likely each model is after this step's correction; they sum to 1.
  const std::array<double, kModels>& mode_probabilities() const { return mu_; }
  /// The coordinated-turn model's estimate of omega [rad per step], positive anticlockwise seen from above.
  double turn_rate() const { return x_[kCoordinatedTurn](kTurnRate); }
  /// psi's variance as learnt from the innovations of steps whose source gave none [m^4]; 0 before the first.
  double learnt_psi_variance() const { return psi_noise_.variance; }

 private:
  void set_models();
  /// The prior the filter starts from (as the Kalman filter's on [C, h]), every model alike, psi's noise not yet
  /// learnt: at construction, and again once the filter is lost (step).
  void start_from(const Vec3& center, const Vec3& displacement);
  /// The models' estimates weighted by mu_, as x_[constant velocity] plus weighted differences (see the mixing).
  Vec9 combined_state() const;

  Gains g_;
  std::array<Mat9, kModels> f_;   ///< each model's transition
  std::array<Mat9, kModels> q_;   ///< and process noise
  struct Entry {
    int row, col;
    double value;
  };
  /// Of each f_, for the prediction's product; the turn's transition depends on the state and is linearised
  /// each step instead (predict_turn).
  std::array<std::vector<Entry>, kModels> nonzeros_;
  void predict_turn(const Vec9& x0, const Mat9& p0);
  /// The variance of psi to correct with where the source gives none, from psi_noise_; keeps this psi's
  /// squared innovation for learn_psi_variance.
  double estimated_psi_variance(const Vec3& p12, double psi, const std::array<double, kModels>& mu);
  void learn_psi_variance();
  struct PsiNoise {
    double variance = 0.0;  ///< the innovations' estimate of psi's variance [m^4]
    int samples = 0;        ///< corrections it has seen, up to kPsiNoiseWarmUp + 1
    double pending = -1.0;  ///< this step's sample, < 0 if none
  };
  PsiNoise psi_noise_;
  std::array<Vec9, kModels> x_;   ///< model-matched estimates
  std::array<Mat9, kModels> p_;
  std::array<double, kModels> mu_{};
  bool started_ = false;
  int unmeasured_steps_ = 0;  ///< since the last correction, for the coast (kalman_estimator.h)
  bool beyond_gate_deaf_ = false;  ///< this psi beyond the gate with the learnt variance at its largest
  int lost_corrections_ = 0;       ///< corrections in a row so, up to kLostCorrections
};

}  // namespace encircle
