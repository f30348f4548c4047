#pragma once
// The paper's figures drawn from a run: top-down trajectories at a chosen step, AS error against k, radius
// against k, clearance against k. Plain data in, images out; reading logs and writing files is the caller's.
#include "core/types.h"

#include <opencv2/core.hpp>

#include <array>
#include <string>
#include <vector>

namespace encircle::plot {

/// One run, step by step (possibly every n-th step of a long log).
struct RunTrace {
  std::string title;  ///< shown on every figure, e.g. the scenario's name
  double b = 0.8;
  bool has_truth = false;  ///< targets and the true centre are known
  std::vector<std::int64_t> k;
  std::vector<std::array<Vec3, 2>> agents;  ///< true positions when known, else dead-reckoned
  std::vector<std::vector<Vec3>> targets;   ///< per step; empty without truth
  std::vector<Vec3> center_estimate;
  std::vector<Vec3> center_true;            ///< empty without truth
  std::vector<double> radius, requirement, clearance;
  std::vector<Vec3> as_error;

  std::size_t size() const { return k.size(); }
};

/// Top-down (x, y) view at trace index `at`: trails from the start, current positions, C_hat and the circle of
/// radius r(k) around it, the true centre when known. Equal scales on both axes.
cv::Mat trajectories(const RunTrace& run, std::size_t at, cv::Size size);
/// AS error |x_1 + x_2 - 2C| and its x, y components against k, with the paper's 0.5 m mark.
cv::Mat as_error(const RunTrace& run, cv::Size size);
/// r(k) and the requirement max_j d_j + b against k.
cv::Mat radius(const RunTrace& run, cv::Size size);
/// Least agent-target distance against k, with b.
cv::Mat clearance(const RunTrace& run, cv::Size size);

}  // namespace encircle::plot
