// libFuzzer harness: arbitrary frames, NaN, Inf and huge values included, into EncirclementLoop. Checks the
// documented contract: nothing aborts; C_hat, h_hat, r, Upsilon, the commands and the covariance are always
// finite (psi is NaN on a step without measurement, as documented); the covariance stays within its bounds.
#include "core/encirclement_loop.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace {

struct Bytes {
  const std::uint8_t* p;
  std::size_t n;
  bool empty() const { return n == 0; }
  std::uint8_t byte() {
    if (!n) return 0;
    --n;
    return *p++;
  }
  double number() {
    // One tag byte picks the kind of value, so special values are common, not one in 2^64.
    switch (byte() % 8) {
      case 0: return NAN;
      case 1: return INFINITY;
      case 2: return -INFINITY;
      case 3: return 1e300;
      case 4: return static_cast<double>(static_cast<std::int8_t>(byte())) / 8.0;
      default: {
        double d = 0;
        std::uint8_t raw[8] = {};
        for (auto& b : raw) b = byte();
        std::memcpy(&d, raw, sizeof d);
        return d;
      }
    }
  }
};

void require(bool ok, const char* what, std::int64_t k) {
  if (ok) return;
  std::fprintf(stderr, "fuzz_loop: %s broken at step %lld\n", what, static_cast<long long>(k));
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  Bytes in{data, size};
  const std::size_t m = 1 + in.byte() % 6;
  Gains g;
  const std::uint8_t options = in.byte();
  g.estimator = options & 1 ? EstimatorKind::kalman : EstimatorKind::paper;
  g.displacement_output = options & 2 ? DisplacementOutputMode::raw : DisplacementOutputMode::compensated;
  if (options & 4) g.vertical_excitation = 0.1;
  g.conservative_mirror = !(options & 8);
  if (options & 64) g.controller = ControllerKind::feedforward;
  if (options & 128) {
    // The clearance guard told a speed limit, inside a 6 m box.
    g.target_max_step = 0.2;
    g.geofence_x_min = g.geofence_y_min = -3;
    g.geofence_x_max = g.geofence_y_max = 3;
  }
  EncirclementLoop loop(g, {Vec3(0, 0, 0.5), std::vector<double>(m, 1.0 / m)});
  Frame f;
  f.ranges.resize(2 * m);
  f.range_valid.resize(2 * m);
  for (std::int64_t k = 0; !in.empty() && k < 2000; ++k) {
    f.k = k;
    f.t = 0.1 * k;
    for (auto& a : f.agents)
      for (int i = 0; i < 3; ++i) a[i] = in.number();
    for (std::size_t i = 0; i < 2 * m; ++i) {
      f.ranges[i] = in.number();
      f.range_valid[i] = in.byte() & 1;
    }
    if (options & 32) f.range_age = static_cast<int>(in.byte() % 20) - 2;  // late ranges, and ages out of range
    // A switch of estimator mid-run: paper to kalman, or kalman to imm.
    if ((options & 16) && k == 5)
      loop.set_gains([&] { Gains h = g; h.estimator = options & 1 ? EstimatorKind::imm : EstimatorKind::kalman; return h; }());
    const StepResult r = loop.step(f);
    require(r.center_estimate.allFinite(), "finite C_hat", k);
    require(r.displacement_prediction.allFinite(), "finite h_hat", k);
    require(std::isfinite(r.radius), "finite r", k);
    require(r.upsilon.allFinite(), "finite Upsilon", k);
    require(r.commands[0].allFinite() && r.commands[1].allFinite(), "finite commands", k);
    require(r.covariance.allFinite(), "finite covariance", k);
    for (int i = 0; i < 2 && !r.has(kInputRejected); ++i) {
      require(r.commands[i].norm() <= g.max_step * (1.0 + 1e-9), "speed limit", k);
      const Vec3 next = f.agents[i] + r.commands[i];
      const bool inside = std::abs(f.agents[i].x()) <= 3 && std::abs(f.agents[i].y()) <= 3;
      if ((options & 128) && inside)
        require(std::abs(next.x()) <= 3 + 1e-6 && std::abs(next.y()) <= 3 + 1e-6, "geofence", k);
    }
    // Every entry of a covariance whose eigenvalues are at most covariance_max is at most covariance_max.
    require(r.covariance.cwiseAbs().maxCoeff() <= g.covariance_max * (1.0 + 1e-9), "covariance bound", k);
  }
  return 0;
}
