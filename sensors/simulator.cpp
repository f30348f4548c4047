#include "sensors/simulator.h"

#include <algorithm>
#include <cmath>

namespace encircle {

namespace {

std::uint64_t mix(std::uint64_t seed, std::uint64_t stream) {  // splitmix64: independent streams from one seed
  std::uint64_t z = seed + 0x9e3779b97f4a7c15ULL * (stream + 1);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace

TargetMotion::TargetMotion(const TargetSpec& spec, double dt, std::uint64_t seed)
    : spec_(spec), dt_(dt), sin_phase_(std::sin(spec.motion.phase)), rng_(seed), walk_(spec.start) {}

Vec3 TargetMotion::at_step(double k) const {
  const double t = k * dt_;
  const MotionSpec& m = spec_.motion;
  switch (m.type) {
    case MotionSpec::Type::fixed:
    case MotionSpec::Type::random_walk: return spec_.start;
    case MotionSpec::Type::velocity: return spec_.start + m.velocity * t;
    case MotionSpec::Type::sinusoid: {
      const double w = 2.0 * M_PI / m.period;
      return spec_.start + m.amplitude * (std::sin(w * t + m.phase) - sin_phase_);
    }
    case MotionSpec::Type::circle: {
      const double a = 2.0 * M_PI * t / m.period + m.phase;
      return m.center + m.radius * Vec3(std::cos(a), std::sin(a), 0.0);
    }
    case MotionSpec::Type::track: break;
  }
  return spec_.start;
}

Vec3 TargetMotion::advance_to(std::int64_t k) {
  const MotionSpec& m = spec_.motion;
  if (m.type == MotionSpec::Type::random_walk) {
    if (k > 0) {
      std::normal_distribution<double> n(0.0, 1.0);
      walk_ += Vec3(m.sigma * n(rng_), m.sigma * n(rng_), m.sigma_z * n(rng_));
    }
    return walk_;
  }
  if (m.type != MotionSpec::Type::track) return at_step(static_cast<double>(k));
  const auto& pts = m.points;
  const double kk = static_cast<double>(k);
  if (kk <= pts.front().k) return pts.front().p;
  if (kk >= pts.back().k) return pts.back().p;
  while (track_cursor_ + 1 < pts.size() && pts[track_cursor_ + 1].k <= kk) ++track_cursor_;
  const auto& a = pts[track_cursor_];
  const auto& b = pts[track_cursor_ + 1];
  const double u = (kk - a.k) / (b.k - a.k);
  return a.p + u * (b.p - a.p);
}

Simulator::Simulator(const Scenario& s, std::uint64_t seed)
    : name_(s.file.empty() ? s.name : s.file.string()), noise_(s.noise), seed_(seed), dt_(s.dt), agent_max_step_(s.agent_max_step > 0 ? s.agent_max_step : s.gains.max_step),
      gamma_(s.target_weights()), agents_true_(s.agents), agents_dead_reckoned_(s.agents), rng_(mix(seed, 0)) {
  const std::size_t m = s.targets.size();
  motions_.reserve(m);
  for (std::size_t j = 0; j < m; ++j) motions_.emplace_back(s.targets[j], s.dt, mix(seed, j + 1));
  frame_.ranges.resize(2 * m);
  frame_.range_valid.resize(2 * m);
  frame_.targets_true.resize(m);
  targets_next_.resize(m);
  faults_ = s.faults;
  burst_left_.assign(2 * m, 0);
  frozen_value_.assign(faults_.size(), 0.0);
  aim_ = s.center_estimate;  // C_hat(0): the agents look where they believe the group starts
  if (s.camera) camera_ = std::make_unique<CameraSensor>(*s.camera, m, s.dt, mix(seed, m + 1));
  for (std::size_t j = 0; j < m; ++j) frame_.targets_true[j] = target_at(j, 0);
  for (std::size_t j = 0; j < m; ++j) targets_next_[j] = target_at(j, 1);
  frame_.has_truth = true;
  measure();
}

Vec3 Simulator::target_at(std::size_t j, std::int64_t k) {
  Vec3 p = motions_[j].advance_to(k);
  if (faults_.empty()) return p;
  for (const FaultSpec& f : faults_)
    if (f.kind == FaultSpec::Kind::target_jump && f.target == j && k >= f.at_step) p += f.offset;
  return p;
}

std::string Simulator::describe() const {
  return "simulator: " + name_ + ", seed " + std::to_string(seed_) + (camera_ ? ", ranges from rendered camera images" : "");
}

nlohmann::json Simulator::status() const {
  if (!camera_) return nullptr;
  const CameraSensor::Counts& c = camera_->counts();
  const std::size_t m = frame_.targets_true.size();
  nlohmann::json not_seen = nlohmann::json::array();
  for (int i = 0; i < 2; ++i) {
    nlohmann::json targets = nlohmann::json::array();
    for (std::size_t j = 0; j < m && frame_.detections.size() == 2 * m; ++j)
      if (!frame_.detections[i * m + j].seen) targets.push_back("target" + std::to_string(j + 1));
    not_seen.push_back(std::move(targets));
  }
  return {{"images", c.images}, {"sightings", c.sightings}, {"missing", c.missing}, {"not_seen", std::move(not_seen)}};
}

void Simulator::newest_images(std::vector<CameraImage>& out) {
  if (camera_) camera_->newest_images(out);
}

void Simulator::measure() {
  Frame& f = frame_;
  f.t = static_cast<double>(f.k) * dt_;
  f.agents = agents_dead_reckoned_;
  f.agents_true = agents_true_;
  const std::size_t m = f.targets_true.size();
  Vec3 c = Vec3::Zero(), c_next = Vec3::Zero();
  for (std::size_t j = 0; j < m; ++j) {
    c += gamma_[j] * f.targets_true[j];
    c_next += gamma_[j] * targets_next_[j];
  }
  f.center_true = c;
  f.center_displacement_true = c_next - c;  // h(k) (3)
  if (camera_) {
    camera_->observe(f.k, agents_true_, agents_dead_reckoned_, f.targets_true, aim_, camera_ranges_, f.detections);
    f.range_age = camera_->latency_steps();  // the ranges are of the image taken that many steps ago
  }
  const bool noisy = noise_.range_sigma > 0 || noise_.dropout > 0 || noise_.outlier_probability > 0 || noise_.range_residuals;
  const std::size_t fault_count = faults_.size();
  for (int i = 0; i < 2; ++i) {
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t idx = i * m + j;
      // (7): from the geometry, or what the camera made of its image (NaN: the target was not seen).
      double l = (camera_ ? camera_ranges_[idx] : (agents_true_[i] - f.targets_true[j]).norm()) + noise_.range_bias;
      bool valid = std::isfinite(l);
      if (noisy) {
        l += noise_.range_sigma * normal_(rng_);
        if (noise_.range_residuals) l += noise_.range_residuals->draw(rng_);
        if (noise_.outlier_probability > 0 && uniform_(rng_) < noise_.outlier_probability)
          l += noise_.outlier_sigma * normal_(rng_);
        if (noise_.dropout > 0 && uniform_(rng_) < noise_.dropout) valid = false;
      }
      l = std::max(0.0, l);
      // Injected faults (scenario "faults"). Draws happen only when a burst fault exists, so a scenario
      // without faults keeps its noise stream.
      for (std::size_t n = 0; n < fault_count; ++n) {
        const FaultSpec& fault = faults_[n];
        if (fault.kind == FaultSpec::Kind::dropout_burst) {
          if (burst_left_[idx] > 0) {
            --burst_left_[idx];
            valid = false;
          } else if (uniform_(rng_) < fault.probability) {
            burst_left_[idx] = fault.length - 1;
            valid = false;
          }
        } else if (fault.kind == FaultSpec::Kind::frozen_range && fault.agent == i && fault.target == j &&
                   f.k >= fault.from_step && f.k < fault.from_step + fault.steps) {
          if (f.k == fault.from_step) frozen_value_[n] = l;
          l = frozen_value_[n];
        }
      }
      f.ranges[idx] = valid ? l : std::numeric_limits<double>::quiet_NaN();
      f.range_valid[idx] = valid ? 1 : 0;
    }
  }
}

void Simulator::apply(const std::array<Vec3, 2>& commands) {
  for (int i = 0; i < 2; ++i) {
    Vec3 u = commands[i].allFinite() ? commands[i] : Vec3::Zero();
    const double n = u.norm();
    if (n > agent_max_step_) u *= agent_max_step_ / n;
    agents_true_[i] += u;  // (1)
    Vec3 w = u + noise_.displacement_bias;  // measured w_i(k) (7), with odometry error
    if (noise_.displacement_sigma > 0)
      for (int a = 0; a < 3; ++a) w[a] += noise_.displacement_sigma * normal_(rng_);
    agents_dead_reckoned_[i] += w;  // x_i(k+1) = x_i(0) + sum w (remark after (8))
    frame_.displacements[i] = w;
  }
  ++frame_.k;
  std::swap(frame_.targets_true, targets_next_);
  for (std::size_t j = 0; j < motions_.size(); ++j) targets_next_[j] = target_at(j, frame_.k + 1);
  measure();
}

}  // namespace encircle
