#include "sensors/scene_render.h"

#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace encircle::render {

void draw_quad(cv::Mat& image, const cv::Mat& texture, const std::array<cv::Point2d, 4>& corners, double gain) {
  double x0 = image.cols, y0 = image.rows, x1 = -1, y1 = -1;
  for (const cv::Point2d& c : corners) {
    if (!std::isfinite(c.x) || !std::isfinite(c.y)) return;
    x0 = std::min(x0, c.x), x1 = std::max(x1, c.x);
    y0 = std::min(y0, c.y), y1 = std::max(y1, c.y);
  }
  // Only the pixels the quad covers are drawn finely.
  const cv::Rect region = cv::Rect(cv::Point(static_cast<int>(std::floor(std::max(x0, -2.0))) - 1, static_cast<int>(std::floor(std::max(y0, -2.0))) - 1),
                                   cv::Point(static_cast<int>(std::ceil(std::min(x1, image.cols + 2.0))) + 2,
                                             static_cast<int>(std::ceil(std::min(y1, image.rows + 2.0))) + 2)) &
                          cv::Rect(0, 0, image.cols, image.rows);
  if (region.empty()) return;
  // 8 x 8 samples per pixel; a quad filling much of the image is drawn at 4 or 2, which its edges do not notice
  // (they are many pixels long) and which keeps a close pass from costing a second per image.
  int super = 8;
  while (super > 2 && static_cast<double>(region.area()) * super * super > 4e6) super /= 2;
  cv::Mat fine;
  cv::resize(image(region), fine, region.size() * super, 0, 0, cv::INTER_NEAREST);
  // Pixel (u, v) covers fine pixels super u .. super u + super - 1, so its centre is at super u + (super - 1) / 2.
  const float w = static_cast<float>(texture.cols), h = static_cast<float>(texture.rows);
  const cv::Point2f source[4] = {{-0.5f, -0.5f}, {w - 0.5f, -0.5f}, {w - 0.5f, h - 0.5f}, {-0.5f, h - 0.5f}};
  cv::Point2f target[4];
  for (int c = 0; c < 4; ++c)
    target[c] = cv::Point2f(static_cast<float>(super * (corners[c].x - region.x) + (super - 1) / 2.0),
                            static_cast<float>(super * (corners[c].y - region.y) + (super - 1) / 2.0));
  const cv::Mat homography = cv::getPerspectiveTransform(source, target);
  cv::Mat lit;
  texture.convertTo(lit, CV_8U, gain);
  cv::Mat mask(texture.size(), CV_8UC1, cv::Scalar(255)), warped, warped_mask;
  cv::warpPerspective(lit, warped, homography, fine.size(), cv::INTER_LINEAR);
  cv::warpPerspective(mask, warped_mask, homography, fine.size(), cv::INTER_LINEAR);
  warped.copyTo(fine, warped_mask > 127);
  cv::resize(fine, image(region), region.size(), 0, 0, cv::INTER_AREA);
}

void blur_and_noise(cv::Mat& image, double sigma, double noise_sigma, cv::RNG& rng) {
  if (sigma > 0) cv::GaussianBlur(image, image, cv::Size(0, 0), sigma);
  if (noise_sigma > 0) {
    cv::Mat noise(image.size(), CV_16SC1), sum;
    rng.fill(noise, cv::RNG::NORMAL, 0, noise_sigma);
    image.convertTo(sum, CV_16SC1);
    sum += noise;
    sum.convertTo(image, CV_8UC1);  // saturates at 0 and 255, as a sensor does
  }
}

cv::Mat marker_card(const cv::Ptr<cv::aruco::Dictionary>& dictionary, int id, double card_fraction) {
  // 30 texture pixels per marker cell: far finer than any view of it.
  const int marker_px = 30 * (dictionary->markerSize + 2);
  const int card_px = std::max(marker_px, static_cast<int>(std::lround(marker_px * card_fraction)));
  cv::Mat marker, card(card_px, card_px, CV_8UC1, cv::Scalar(255));
  cv::aruco::drawMarker(dictionary, id, marker_px, marker, 1);
  const int offset = (card_px - marker_px) / 2;
  marker.copyTo(card(cv::Rect(offset, offset, marker_px, marker_px)));
  return card;
}

Mat3 CameraPose::world_to_camera() const {
  const Vec3 ahead(std::cos(yaw), std::sin(yaw), 0.0), up(0, 0, 1);
  const Vec3 right = ahead.cross(up), down = ahead.cross(right);
  Mat3 r;
  r.row(0) = right.transpose();
  r.row(1) = down.transpose();
  r.row(2) = ahead.transpose();
  return r;
}

cv::Mat pinhole(int width, int height, double fov_deg) {
  const double f = (width / 2.0) / std::tan(fov_deg * M_PI / 360.0);
  return (cv::Mat_<double>(3, 3) << f, 0, (width - 1) / 2.0, 0, f, (height - 1) / 2.0, 0, 0, 1);
}

SceneRenderer::SceneRenderer(const MarkerCubes& cubes, int width, int height, double fov_deg)
    : cubes_(cubes), width_(width), height_(height), k_(pinhole(width, height, fov_deg)),
      dictionary_(cv::aruco::getPredefinedDictionary(cubes.dictionary)) {
  // The room around the targets: a wall above the horizon and a floor below it, with a little texture so that
  // neither is a flat field. It goes once round the camera (2 pi f pixels) and turns with the camera's yaw.
  const int around = static_cast<int>(std::ceil(2 * M_PI * k_.at<double>(0, 0)));
  backdrop_.create(height_, around + width_, CV_8UC1);
  cv::RNG rng(7);
  cv::Mat wall = backdrop_.rowRange(0, height_ / 2), floor = backdrop_.rowRange(height_ / 2, height_);
  rng.fill(wall, cv::RNG::UNIFORM, 140, 175);
  rng.fill(floor, cv::RNG::UNIFORM, 70, 110);
  cv::GaussianBlur(backdrop_, backdrop_, cv::Size(0, 0), 4.0);
  backdrop_.colRange(0, width_).copyTo(backdrop_.colRange(around, around + width_));  // seamless once round
}

const cv::Mat& SceneRenderer::card(int id) {
  auto it = cards_.find(id);
  if (it == cards_.end()) it = cards_.emplace(id, marker_card(dictionary_, id, cubes_.carrier_size / cubes_.marker_size)).first;
  return it->second;
}

void SceneRenderer::render(const CameraPose& camera, const std::vector<Vec3>& targets, const Lighting& light, cv::Mat& out) {
  const double f = k_.at<double>(0, 0), cx = k_.at<double>(0, 2), cy = k_.at<double>(1, 2);
  const int around = backdrop_.cols - width_;
  double turn = std::fmod(camera.yaw / (2 * M_PI), 1.0);
  if (turn < 0) turn += 1.0;
  const int offset = std::clamp(static_cast<int>(std::lround((1.0 - turn) * around)) % std::max(around, 1), 0, around);
  backdrop_.colRange(offset, offset + width_).convertTo(out, CV_8U, light.brightness);

  const Mat3 r = camera.world_to_camera();
  const double h = cubes_.carrier_size / 2;
  static const Vec3 kNormals[MarkerCubes::kFaces] = {{1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}, {0, 0, 1}};
  faces_.clear();
  for (std::size_t j = 0; j < targets.size(); ++j) {
    for (int face = 0; face < MarkerCubes::kFaces; ++face) {
      const Vec3& n = kNormals[face];
      const Vec3 centre = targets[j] + h * n;
      const Vec3 to_camera = camera.position - centre;
      if (n.dot(to_camera) <= 1e-9) continue;  // facing away
      // The card's axes as someone in front of it sees them: up is world up on the sides, +x on the top.
      const Vec3 up = face == 4 ? Vec3(1, 0, 0) : Vec3(0, 0, 1);
      const Vec3 right = (-n).cross(up);
      const Vec3 world[4] = {centre - h * right + h * up, centre + h * right + h * up, centre + h * right - h * up,
                             centre - h * right - h * up};
      Face q;
      q.id = static_cast<int>(j) * MarkerCubes::kFaces + face;
      q.depth = (camera.position - targets[j]).norm();  // the cube's, so that a cube's faces stay together
      bool in_front = true;
      for (int c = 0; c < 4; ++c) {
        const Vec3 p = r * (world[c] - camera.position);
        if (p.z() < 0.05) { in_front = false; break; }  // behind the lens or touching it: not drawn
        q.corners[c] = {f * p.x() / p.z() + cx, f * p.y() / p.z() + cy};
      }
      if (!in_front) continue;
      const double lambert = std::max(0.0, n.dot(light.sun));
      q.gain = light.brightness * (light.ambient + (1.0 - light.ambient) * lambert);
      faces_.push_back(q);
    }
  }
  // Painter's order: cubes do not overlap, so drawing far faces first leaves each pixel with the nearest one.
  std::sort(faces_.begin(), faces_.end(), [](const Face& a, const Face& b) { return a.depth > b.depth; });
  for (const Face& q : faces_) draw_quad(out, card(q.id), q.corners, q.gain);
}

}  // namespace encircle::render
