#pragma once
// The simulator's camera sensor (issue 16, docs/sources.md "A simulated camera"): each step it renders what each
// agent's camera sees (sensors/scene_render.h) and ranges the markers through the same code a real camera rig
// uses (MarkerRanger: detection, corners from the edges, pose). The range to a target is to its centre: from a
// face's marker pose, the centre lies half a cube behind the face along its normal. A target whose markers are
// not found (out of view, hidden behind another, too small, too dark) is a missing range.
#include "core/types.h"
#include "sensors/camera_source.h"
#include "sensors/range_source.h"
#include "sensors/scenario.h"
#include "sensors/scene_render.h"

#include <opencv2/core.hpp>

#include <array>
#include <deque>
#include <optional>
#include <vector>

namespace encircle {

class CameraSensor {
 public:
  /// Throws std::runtime_error for a dictionary that does not hold 5 markers per target (scenario parsing checks
  /// it first, with the file's path).
  CameraSensor(const CameraSensorSpec& spec, std::size_t targets, double dt, std::uint64_t seed);

  /// The images of step k: agent i's camera at agents_true[i], yawed (spec.pointing) from where the agent believes
  /// it is (agents_believed[i]) to frame the targets it has seen, or towards `aim`, the centre estimate. Fills `ranges` (NaN: not seen) and `detections` at [i * M + j] with what
  /// reaches the loop at step k: the images of step k - latency_steps (before that, nothing).
  void observe(std::int64_t k, const std::array<Vec3, 2>& agents_true, const std::array<Vec3, 2>& agents_believed,
               const std::vector<Vec3>& targets, const Vec3& aim, std::vector<double>& ranges,
               std::vector<RangeDetection>& detections);

  /// Agent i's newest image with the markers found drawn, each target's range written beside it and the targets
  /// not seen listed: for people (`--save-frames`, the dashboard). BGR.
  cv::Mat annotated(int agent) const;
  /// Each camera's image of the newest step as a JPEG with the detections drawn, unless given already.
  void newest_images(std::vector<CameraImage>& out);
  /// Agent i's newest image as the camera recorded it (grey, no drawing).
  const cv::Mat& image(int agent) const { return images_[static_cast<std::size_t>(agent)]; }
  int latency_steps() const { return spec_.latency_steps; }
  /// The step of the newest images; -1 before the first.
  std::int64_t image_step() const { return image_k_; }

  struct Counts {
    std::uint64_t images = 0, sightings = 0, missing = 0;
  };
  const Counts& counts() const { return counts_; }

 private:
  double yaw_for(int agent, const Vec3& believed, const Vec3& aim) const;
  /// Renders and ranges agent i's view; fills this step's ranges and detections of agent i; the targets seen.
  int view(int agent, const Vec3& position, const Vec3& believed, double yaw, const std::vector<Vec3>& targets);
  CameraSensorSpec spec_;
  std::size_t targets_;
  double dt_;
  render::SceneRenderer renderer_;
  std::optional<MarkerRanger> ranger_;
  std::optional<MarkerCarriers> carriers_;  ///< target j carries markers 5j .. 5j+4
  cv::RNG rng_;
  std::array<cv::Mat, 2> images_;
  std::array<std::vector<MarkerOutline>, 2> seen_;  ///< of images_
  std::int64_t image_k_ = -1, given_k_ = -1;
  /// Per agent and target: where the agent saw the target last, in its own (dead-reckoned) frame.
  std::array<std::vector<std::optional<Vec3>>, 2> remembered_;
  std::vector<MarkerCarriers::Fix> fixes_;  ///< scratch, per target
  /// Observations on their way to the loop (latency_steps of them).
  std::deque<std::pair<std::vector<double>, std::vector<RangeDetection>>> in_flight_;
  std::vector<double> ranges_now_;
  std::vector<RangeDetection> detections_now_;
  Counts counts_;
};

}  // namespace encircle
