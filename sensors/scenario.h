#pragma once
// Scenario files (DESIGN.md): initial conditions, target motions, gains and the sensor model of a simulated run.
// Documented in docs/scenario-format.md.
#include "core/gains.h"
#include "core/types.h"
#include "json/gains_json.h"
#include "sensors/range_noise.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace encircle {

struct MotionSpec {
  enum class Type { fixed, velocity, sinusoid, circle, random_walk, track };
  Type type = Type::fixed;
  Vec3 velocity = Vec3::Zero();    ///< velocity [m/s]
  Vec3 amplitude = Vec3::Zero();   ///< sinusoid, per axis [m]
  double period = 10.0;            ///< sinusoid, circle [s]
  double phase = 0.0;              ///< sinusoid, circle [rad]
  Vec3 center = Vec3::Zero();      ///< circle
  double radius = 1.0;             ///< circle [m]
  double sigma = 0.01;             ///< random_walk: per-step std in x and y [m]
  double sigma_z = 0.0;            ///< random_walk: per-step std in z [m]
  struct TrackPoint { double k; Vec3 p; };
  std::vector<TrackPoint> points;  ///< track: positions at steps, linear between, held outside
};

struct TargetSpec {
  Vec3 start = Vec3::Zero();
  MotionSpec motion;
  double weight = 0.0;  ///< gamma_j before normalisation; 0 = not given (geometric centre)
};

struct NoiseSpec {
  double range_sigma = 0.0;          ///< Gaussian range noise [m]
  double range_bias = 0.0;           ///< constant added to every range [m]
  double dropout = 0.0;              ///< probability that one range is missing
  double outlier_probability = 0.0;  ///< probability that one range is an outlier
  double outlier_sigma = 1.0;        ///< std of the error added to an outlier [m]
  double displacement_sigma = 0.0;   ///< Gaussian noise on each measured displacement component [m per step]
  Vec3 displacement_bias = Vec3::Zero();  ///< constant odometry bias [m per step]: dead reckoning drifts
  std::uint64_t seed = 1;
  /// Range errors drawn from a measured distribution (sensors/range_noise.h), added to the above; null: none.
  std::shared_ptr<const RangeNoiseProfile> range_residuals;
};

/// A sensor or world fault injected by the simulator (docs/scenario-format.md, "faults"). Agents and targets are
/// numbered from 1 in files and from 0 here.
struct FaultSpec {
  enum class Kind { dropout_burst, frozen_range, target_jump };
  Kind kind = Kind::dropout_burst;
  double probability = 0.0;     ///< dropout_burst: chance per step and range that a burst starts
  int length = 10;              ///< dropout_burst: steps a burst lasts
  int agent = 0;                ///< frozen_range
  std::size_t target = 0;       ///< frozen_range, target_jump
  std::int64_t from_step = 0;   ///< frozen_range: the value at this step is repeated ...
  std::int64_t steps = 1;       ///< ... for this many steps
  std::int64_t at_step = 0;     ///< target_jump: from this step on the target is moved by `offset`
  Vec3 offset = Vec3::Zero();
};

/// A camera on each agent in place of the range sensor (docs/scenario-format.md, "sensor"): each step the
/// simulator renders each agent's view and ranges the markers on the targets (sensors/camera_sensor.h).
struct CameraSensorSpec {
  int width = 640, height = 480;
  double fov_deg = 82.0;             ///< horizontal field of view (a Tello's lens)
  double marker_size = 0.2;          ///< black square of each marker [m]
  double carrier_size = 0.3;         ///< edge of the cube each target carries, a marker on each side and the top [m]
  std::string dictionary = "DICT_4X4_250";
  double frame_rate = 30.0;          ///< images per second; a step with no new image has no ranges
  double blur = 0.6;                 ///< Gaussian blur [px]: focus and motion
  double noise = 3.0;                ///< sensor noise [grey levels]
  double brightness = 1.0;           ///< light on the scene; 0.25 is dusk
  int latency_steps = 0;             ///< ranges of the image of step k reach the loop at step k + latency_steps
  /// How each agent yaws its camera: to frame where it last saw each target (bearings steer the camera only,
  /// never the estimate), or at the loop's centre estimate.
  enum class Pointing { targets, center_estimate };
  Pointing pointing = Pointing::targets;
};

struct Scenario {
  std::string name;
  std::string description;
  std::int64_t steps = 300;
  double dt = 0.1;                   ///< seconds per step
  std::array<Vec3, 2> agents{Vec3(0, 3, 0.5), Vec3(0, 6, 0.5)};
  Vec3 center_estimate = Vec3(0, 0, 0.5);
  std::vector<TargetSpec> targets;
  Gains gains;
  double agent_max_step = 0.0;       ///< the vehicles' physical limit per step [m]; 0 = same as gains.max_step
  NoiseSpec noise;
  std::vector<FaultSpec> faults;
  std::optional<CameraSensorSpec> camera;  ///< "sensor": {"type": "camera"}; none: ranges from the geometry (7)
  nlohmann::json document;           ///< the file as read, recorded in log headers
  std::filesystem::path file;        ///< where it was read from; empty when parsed from memory

  std::vector<double> target_weights() const;  ///< gamma_j, normalised to sum 1
};

constexpr std::size_t kMaxTargets = 1000;
constexpr std::int64_t kMaxSteps = 100'000'000;
constexpr std::uintmax_t kMaxScenarioBytes = 16u << 20;

/// Reads and validates a scenario file; throws json_read::Error naming the file and the JSON path.
Scenario load_scenario(const std::filesystem::path& file);
/// Validates a parsed document; `origin` prefixes error messages; relative paths inside are taken from `base`.
Scenario parse_scenario(const nlohmann::json& doc, const std::string& origin = "", const std::filesystem::path& base = ".");

}  // namespace encircle
