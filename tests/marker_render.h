#pragma once
// Synthetic camera images of ArUco markers at known poses in the camera frame, for the camera tests and the
// detection benchmark: cards drawn by the project's renderer (sensors/scene_render.h) through the pinhole model,
// then blurred and given sensor noise.
#include "core/types.h"
#include "sensors/scene_render.h"

#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

namespace encircle::test {

struct MarkerPlacement {
  int id = 0;
  Vec3 position = Vec3(0, 0, 2);        ///< marker centre in the camera frame [m] (z forward)
  double yaw = 0.0, pitch = 0.0;        ///< card tilt about the camera's y and x axes [rad]
};

/// The corners of a square of side `side` centred where the marker is, as it is tilted, in the camera frame and
/// in cv::aruco's order: top left, top right, bottom right, bottom left as the camera sees an untilted card.
inline std::array<Vec3, 4> marker_corners(const MarkerPlacement& m, double side) {
  const Eigen::Matrix3d r = (Eigen::AngleAxisd(m.yaw, Vec3::UnitY()) * Eigen::AngleAxisd(m.pitch, Vec3::UnitX())).toRotationMatrix();
  const double h = side / 2;
  const Vec3 local[4] = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  std::array<Vec3, 4> out;
  for (int c = 0; c < 4; ++c) out[c] = m.position + r * local[c];
  return out;
}

/// Where a lens (`distortion`, empty for none) puts those points in the image of camera `k`.
inline std::vector<cv::Point2d> project(const std::array<Vec3, 4>& points, const cv::Mat& k, const cv::Mat& distortion = {}) {
  std::vector<cv::Point3d> p;
  for (const Vec3& v : points) p.emplace_back(v.x(), v.y(), v.z());
  std::vector<cv::Point2d> out;
  cv::projectPoints(p, cv::Vec3d::zeros(), cv::Vec3d::zeros(), k, distortion, out);
  return out;
}

inline cv::Mat pinhole(double f = 600.0, int width = 640, int height = 480) {
  return (cv::Mat_<double>(3, 3) << f, 0, (width - 1) / 2.0, 0, f, (height - 1) / 2.0, 0, 0, 1);
}

/// A width x height 8-bit grey image with each marker (black square of side `size` metres, on a white card
/// 1.5 times as wide) seen by a distortion-free camera `k`; Gaussian blur `blur_sigma` [px] and noise
/// `noise_sigma` [grey levels] on top.
inline cv::Mat render_markers(const std::vector<MarkerPlacement>& markers, double size, const cv::Mat& k,
                              int width = 640, int height = 480, double blur_sigma = 0.8, double noise_sigma = 4.0,
                              unsigned seed = 1) {
  cv::Mat image(height, width, CV_8UC1, cv::Scalar(110));
  // A little texture, so the background is not a perfect flat field.
  cv::randu(image, cv::Scalar(95), cv::Scalar(125));
  cv::GaussianBlur(image, image, cv::Size(0, 0), 3.0);
  const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  for (const MarkerPlacement& m : markers) {
    // The card is 1.5 markers wide: a white quiet zone around it.
    const std::array<Vec3, 4> corners = marker_corners(m, 1.5 * size);
    std::array<cv::Point2d, 4> projected;
    for (int c = 0; c < 4; ++c) {
      const Vec3& p = corners[c];
      projected[c] = {k.at<double>(0, 0) * p.x() / p.z() + k.at<double>(0, 2), k.at<double>(1, 1) * p.y() / p.z() + k.at<double>(1, 2)};
    }
    render::draw_quad(image, render::marker_card(dictionary, m.id, 1.5), projected);
  }
  cv::RNG rng(seed);
  render::blur_and_noise(image, blur_sigma, noise_sigma, rng);
  return image;
}

/// The image a lens with these distortion coefficients would record of `ideal` (a distortion-free view through
/// the same camera matrix): each recorded pixel shows the ideal image where its ray points.
inline cv::Mat distort(const cv::Mat& ideal, const cv::Mat& k, const cv::Mat& distortion) {
  std::vector<cv::Point2f> recorded;
  recorded.reserve(static_cast<std::size_t>(ideal.rows) * ideal.cols);
  for (int v = 0; v < ideal.rows; ++v)
    for (int u = 0; u < ideal.cols; ++u) recorded.emplace_back(static_cast<float>(u), static_cast<float>(v));
  std::vector<cv::Point2f> source;
  cv::undistortPoints(recorded, source, k, distortion, cv::noArray(), k);
  cv::Mat map(ideal.size(), CV_32FC2, source.data());
  cv::Mat out;
  cv::remap(ideal, out, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(110));
  return out;
}

}  // namespace encircle::test
