#pragma once
// The simulated world: targets moving by their motion models, two agents that integrate commands under a speed
// limit, and the sensors a real agent carries (noisy ranges with dropouts and outliers, noisy odometry that
// makes dead reckoning drift). Owns the ground truth. Closed loop: frame() -> loop -> apply(commands).
#include "core/types.h"
#include "sensors/camera_sensor.h"
#include "sensors/range_source.h"
#include "sensors/scenario.h"

#include <memory>
#include <random>

namespace encircle {

class TargetMotion {
 public:
  TargetMotion(const TargetSpec& spec, double dt, std::uint64_t seed);
  /// Position at step k; must be called with k = 0, 1, 2, ... (random walks keep state).
  Vec3 advance_to(std::int64_t k);

 private:
  Vec3 at_step(double k) const;
  TargetSpec spec_;
  double dt_;
  double sin_phase_;  ///< sinusoids start at `start`: s = start + A (sin(w t + phase) - sin(phase))
  std::mt19937_64 rng_;
  Vec3 walk_;
  std::size_t track_cursor_ = 0;
};

class Simulator final : public RangeSource {
 public:
  /// `seed` overrides scenario.noise.seed.
  Simulator(const Scenario& scenario, std::uint64_t seed);
  explicit Simulator(const Scenario& scenario) : Simulator(scenario, scenario.noise.seed) {}

  /// Measurements and truth at the current step.
  const Frame& frame() const override { return frame_; }
  /// Moves the agents by the commands (clipped to the vehicles' limit) and the targets by one step.
  void apply(const std::array<Vec3, 2>& commands) override;
  std::string describe() const override;
  void aim(const Vec3& next_center_estimate) override { aim_ = next_center_estimate; }
  nlohmann::json status() const override;
  void newest_images(std::vector<CameraImage>& out) override;

  std::int64_t k() const { return frame_.k; }
  /// The scenario's camera sensor; null when ranges come from the geometry.
  const CameraSensor* camera() const { return camera_.get(); }

 private:
  void measure();
  Vec3 target_at(std::size_t j, std::int64_t k);  ///< the motion model's position plus any target_jump offsets

  std::string name_;
  NoiseSpec noise_;
  std::uint64_t seed_;
  double dt_;
  double agent_max_step_;
  std::vector<double> gamma_;
  std::vector<TargetMotion> motions_;
  std::vector<Vec3> targets_next_;  ///< s_j(k+1): targets do not react to agents, so the future is known
  std::array<Vec3, 2> agents_true_;
  std::array<Vec3, 2> agents_dead_reckoned_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  Frame frame_;
  std::vector<FaultSpec> faults_;
  std::vector<int> burst_left_;        ///< per range: steps left of a dropout burst
  std::vector<double> frozen_value_;   ///< per fault: the value a frozen_range repeats
  std::unique_ptr<CameraSensor> camera_;
  Vec3 aim_;                           ///< where the cameras point: the loop's C_hat(k) + h_hat(k)
  std::vector<double> camera_ranges_;  ///< this step's, from the images
};

}  // namespace encircle
