#include "sensors/camera_sensor.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace encircle {

namespace {

render::MarkerCubes cubes_of(const CameraSensorSpec& spec) {
  render::MarkerCubes c;
  c.marker_size = spec.marker_size;
  c.carrier_size = spec.carrier_size;
  const auto d = aruco_dictionary(spec.dictionary);
  if (!d) throw std::runtime_error("sensor.dictionary: \"" + spec.dictionary + "\" is not an OpenCV ArUco dictionary");
  c.dictionary = *d;
  return c;
}

}  // namespace

CameraSensor::CameraSensor(const CameraSensorSpec& spec, std::size_t targets, double dt, std::uint64_t seed)
    : spec_(spec), targets_(targets), dt_(dt), renderer_(cubes_of(spec), spec.width, spec.height, spec.fov_deg),
      rng_(seed * 0x9e3779b97f4a7c15ULL + 1) {
  const auto dictionary = *aruco_dictionary(spec.dictionary);
  if (targets * render::MarkerCubes::kFaces > static_cast<std::size_t>(cv::aruco::getPredefinedDictionary(dictionary)->bytesList.rows))
    throw std::runtime_error("sensor.dictionary: " + spec.dictionary + " holds too few markers for " + std::to_string(targets) + " targets");
  std::vector<std::vector<int>> ids(targets);
  for (std::size_t j = 0; j < targets; ++j)
    for (int f = 0; f < render::MarkerCubes::kFaces; ++f) ids[j].push_back(static_cast<int>(j) * render::MarkerCubes::kFaces + f);
  carriers_.emplace(ids, spec.carrier_size, cv::aruco::getPredefinedDictionary(dictionary)->bytesList.rows, spec.dictionary);
  ranger_.emplace(dictionary, spec.marker_size, CameraIntrinsics{renderer_.camera_matrix().clone(), cv::Mat::zeros(1, 5, CV_64F), cv::Size(spec.width, spec.height)});
  ranges_now_.assign(2 * targets, std::numeric_limits<double>::quiet_NaN());
  detections_now_.assign(2 * targets, RangeDetection{});
  for (auto& r : remembered_) r.resize(targets);
}

double CameraSensor::yaw_for(int i, const Vec3& believed, const Vec3& aim) const {
  const Vec3 towards = aim - believed;
  const double to_aim = std::hypot(towards.x(), towards.y()) > 1e-9 ? std::atan2(towards.y(), towards.x()) : 0.0;
  if (spec_.pointing == CameraSensorSpec::Pointing::center_estimate) return std::isfinite(to_aim) ? to_aim : 0.0;
  // Frame the targets: the middle of the bearings, from where the agent believes it is, of where it last saw
  // each target. A target that left the image keeps its place in the span, so the camera turns back to it.
  double least = INFINITY, most = -INFINITY;
  for (const std::optional<Vec3>& p : remembered_[static_cast<std::size_t>(i)]) {
    if (!p) continue;
    const Vec3 d = *p - believed;
    if (std::hypot(d.x(), d.y()) < 1e-6) continue;
    const double offset = std::remainder(std::atan2(d.y(), d.x()) - to_aim, 2 * M_PI);
    least = std::min(least, offset), most = std::max(most, offset);
  }
  const double yaw = std::isfinite(least) ? to_aim + (least + most) / 2 : to_aim;
  return std::isfinite(yaw) ? yaw : 0.0;  // a loop that rejected its input may hand over no finite aim
}

int CameraSensor::view(int i, const Vec3& position, const Vec3& believed, double yaw, const std::vector<Vec3>& targets) {
  const std::size_t m = targets_;
  render::CameraPose pose;
  pose.position = position;
  pose.yaw = yaw;
  render::Lighting light;
  light.brightness = spec_.brightness;
  renderer_.render(pose, targets, light, images_[i]);
  render::blur_and_noise(images_[i], spec_.blur, spec_.noise, rng_);
  const std::vector<MarkerSighting> sightings = ranger_->measure(images_[i]);
  MarkerCarriers::Tally tally;  // other markers are none of ours: the renderer draws only the targets' cubes
  carriers_->locate(sightings, fixes_, tally);
  const Mat3 to_world = pose.world_to_camera().transpose();
  int seen = 0;
  for (std::size_t j = 0; j < m; ++j) {
    const MarkerCarriers::Fix& fix = fixes_[j];
    detections_now_[i * m + j] = MarkerCarriers::detection(fix);
    ranges_now_[i * m + j] = std::numeric_limits<double>::quiet_NaN();
    if (fix.faces == 0) continue;
    ranges_now_[i * m + j] = fix.centre.norm();  // l_ij (7), from the image
    remembered_[i][j] = believed + to_world * fix.centre;
    ++seen;
  }
  carriers_->outlines(sightings, fixes_, seen_[i]);
  return seen;
}

void CameraSensor::observe(std::int64_t k, const std::array<Vec3, 2>& agents_true, const std::array<Vec3, 2>& agents_believed,
                           const std::vector<Vec3>& targets, const Vec3& aim, std::vector<double>& ranges,
                           std::vector<RangeDetection>& detections) {
  const std::size_t m = targets_;
  // A camera slower than the loop has a new image only at some steps: those with a frame time in (t_k-1, t_k].
  const bool new_image = k == 0 || std::floor(k * dt_ * spec_.frame_rate) > std::floor((k - 1) * dt_ * spec_.frame_rate);
  if (new_image) {
    image_k_ = k;
    for (int i = 0; i < 2; ++i) {
      int seen = view(i, agents_true[i], agents_believed[i], yaw_for(i, agents_believed[i], aim), targets);
      // Before the first step a pilot turns the drone until the group is in the picture: up to three turns, each
      // framing what the last image showed, while they bring more targets into view.
      for (int turn = 0; k == 0 && spec_.pointing == CameraSensorSpec::Pointing::targets && turn < 3 &&
                         seen > 0 && seen < static_cast<int>(m);
           ++turn) {
        const int before = seen;
        seen = view(i, agents_true[i], agents_believed[i], yaw_for(i, agents_believed[i], aim), targets);
        if (seen <= before) break;
      }
      ++counts_.images;
      counts_.sightings += static_cast<std::uint64_t>(seen);
      counts_.missing += m - static_cast<std::size_t>(seen);
    }
  } else {
    std::fill(ranges_now_.begin(), ranges_now_.end(), std::numeric_limits<double>::quiet_NaN());
    std::fill(detections_now_.begin(), detections_now_.end(), RangeDetection{});
    counts_.missing += 2 * m;
  }
  in_flight_.emplace_back(ranges_now_, detections_now_);
  if (in_flight_.size() > static_cast<std::size_t>(spec_.latency_steps)) {
    ranges = std::move(in_flight_.front().first);
    detections = std::move(in_flight_.front().second);
    in_flight_.pop_front();
  } else {  // the first images are still on their way
    ranges.assign(2 * m, std::numeric_limits<double>::quiet_NaN());
    detections.assign(2 * m, RangeDetection{});
  }
}

cv::Mat CameraSensor::annotated(int agent) const {
  return annotate_camera_image(images_[static_cast<std::size_t>(agent)], agent, image_k_, seen_[static_cast<std::size_t>(agent)], targets_);
}

void CameraSensor::newest_images(std::vector<CameraImage>& out) {
  if (image_k_ < 0 || image_k_ == given_k_) return;
  for (int i = 0; i < 2; ++i) {
    std::vector<unsigned char> bytes;
    if (!cv::imencode(".jpg", annotated(i), bytes, {cv::IMWRITE_JPEG_QUALITY, 80})) continue;
    CameraImage image;
    image.agent = i;
    image.t = static_cast<double>(image_k_) * dt_;
    image.jpeg.assign(bytes.begin(), bytes.end());
    out.push_back(std::move(image));
  }
  given_k_ = image_k_;
}

}  // namespace encircle
