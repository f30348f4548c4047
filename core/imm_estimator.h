#pragma once
// Beyond the paper: an interacting-multiple-model (IMM) filter for manoeuvring groups, on the paper's own scalar
// measurement psi = p12^T C (9). A constant-velocity Kalman filter lags a group that turns, sways or speeds up by
// as much as the manoeuvre moves it in the filter's memory; a constant-acceleration model follows the manoeuvre but
// is noisier on a straight walk. The IMM runs both on a common state [C, h, a] (h the displacement per step, a its
// change per step) and mixes them each step by how well each predicted psi (Blom and Bar-Shalom's IMM: mixing,
// model-matched prediction and correction, mode probabilities from the innovations' likelihoods, combination).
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
  enum Model : int { kConstantVelocity = 0, kConstantAcceleration = 1, kModels = 2 };

  ImmEstimator(const Gains& g, const Vec3& center, const Vec3& displacement);
  using CenterEstimator::step;
  EstimatorStep step(const Vec3& p12, double psi, bool measured, double psi_variance,
                     const CentreProjection& across) override;
  bool takes_across() const override { return true; }
  bool weighs_psi() const override { return true; }
  void set_gains(const Gains& g) override;

  /// mu_j(k): how likely each model is after this step's correction; they sum to 1.
  const std::array<double, kModels>& mode_probabilities() const { return mu_; }

 private:
  void set_models();

  Gains g_;
  std::array<Mat9, kModels> f_;   ///< each model's transition
  std::array<Mat9, kModels> q_;   ///< and process noise
  struct Entry {
    int row, col;
    double value;
  };
  std::array<std::vector<Entry>, kModels> nonzeros_;  ///< of each f_, for the prediction's product
  std::array<Vec9, kModels> x_;   ///< model-matched estimates
  std::array<Mat9, kModels> p_;
  std::array<double, kModels> mu_{};
  bool started_ = false;
  int unmeasured_steps_ = 0;  ///< since the last correction, for the coast (kalman_estimator.h)
};

}  // namespace encircle
