#include "sensors/tum.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

namespace encircle {

std::optional<Vec3> Trajectory::at(double time, double max_gap) const {
  if (t.empty() || !(time >= 0.0) || time > t.back()) return std::nullopt;
  const auto hi = std::lower_bound(t.begin(), t.end(), time);
  const std::size_t j = static_cast<std::size_t>(hi - t.begin());
  if (t[j] == time) return p[j];
  const std::size_t i = j - 1;  // t[i] < time < t[j]
  if (t[j] - t[i] > max_gap) return std::nullopt;
  const double u = (time - t[i]) / (t[j] - t[i]);
  return Vec3(p[i] + u * (p[j] - p[i]));
}

Trajectory load_tum(const std::filesystem::path& file) {
  const std::string name = file.string();
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) throw TrajectoryError(name + ": cannot read (" + ec.message() + ")");
  if (size > (64u << 20)) throw TrajectoryError(name + ": larger than 64 MiB");
  std::ifstream in(file);
  if (!in) throw TrajectoryError(name + ": cannot open");
  Trajectory tr;
  long double t0 = 0, last = 0;
  bool first = true;
  std::string line;
  for (std::size_t n = 1; std::getline(in, line); ++n) {
    const auto start = line.find_first_not_of(" \t\r");
    if (start == std::string::npos || line[start] == '#') continue;
    std::istringstream fields(line);
    long double stamp;
    double v[7];
    if (!(fields >> stamp) || !std::isfinite(static_cast<double>(stamp)))
      throw TrajectoryError(name + ":" + std::to_string(n) + ": expected 'timestamp tx ty tz qx qy qz qw'");
    for (double& x : v)
      if (!(fields >> x) || !std::isfinite(x))
        throw TrajectoryError(name + ":" + std::to_string(n) + ": expected 8 finite numbers 'timestamp tx ty tz qx qy qz qw'");
    std::string extra;
    if (fields >> extra) throw TrajectoryError(name + ":" + std::to_string(n) + ": more than 8 columns");
    if (std::abs(v[0]) > 1e6 || std::abs(v[1]) > 1e6 || std::abs(v[2]) > 1e6)
      throw TrajectoryError(name + ":" + std::to_string(n) + ": a position beyond 1000 km is not a trajectory");
    if (first) {
      t0 = last = stamp;
      first = false;
    } else if (stamp == last) {
      ++tr.duplicates;
      continue;
    } else if (stamp < last) {
      ++tr.out_of_order;
      continue;
    }
    last = stamp;
    tr.t.push_back(static_cast<double>(stamp - t0));  // relative first, in long double: epoch seconds need it
    tr.p.emplace_back(v[0], v[1], v[2]);
  }
  if (tr.t.size() < 2) throw TrajectoryError(name + ": fewer than 2 poses");
  return tr;
}

}  // namespace encircle
