#pragma once
// Range noise measured on real sensors: the empirical distribution of (measured range - reference distance),
// stored as quantiles in a small JSON profile that scenarios can draw range errors from.
#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace encircle {

struct RangeNoiseProfile {
  std::string source;              ///< where the residuals came from
  std::size_t samples = 0;
  std::vector<double> quantiles;   ///< residual at probabilities 0, 1/(n-1), ..., 1 [m], ascending
  double dropout = 0.0;            ///< fraction of expected samples that never arrived

  double quantile(double p) const;  ///< linear between the stored quantiles
  template <class Rng>
  double draw(Rng& rng) const { return quantile(std::uniform_real_distribution<double>(0.0, 1.0)(rng)); }
};

/// Residuals of a UWB dataset folder (cucudasluv/UWB-dataset layout: one `A*.csv` per anchor with
/// `field.stamp` [ns], anchor `field.x/y/z` and `field.distanceFromTag`, and `trajectory.csv` with the tag's
/// reference `timestamp` [ns], `x, y, z`). Throws std::runtime_error naming the file and line.
RangeNoiseProfile uwb_residuals(const std::filesystem::path& dir, std::size_t quantile_count = 201);

void save_profile(const RangeNoiseProfile& p, const std::filesystem::path& file);
/// Throws json_read::Error naming the file and the JSON path.
RangeNoiseProfile load_profile(const std::filesystem::path& file);

}  // namespace encircle
