#include "sensors/marker_edges.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>

namespace encircle {
namespace {

/// Bilinear grey level at (x, y); -1 outside the image.
double grey_at(const cv::Mat& gray, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= gray.cols || y0 + 1 >= gray.rows) return -1.0;
  const double fx = x - x0, fy = y - y0;
  const std::uint8_t* r0 = gray.ptr<std::uint8_t>(y0);
  const std::uint8_t* r1 = gray.ptr<std::uint8_t>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

constexpr double kStep = 0.25;        // spacing of a profile's samples across the edge [px]
constexpr double kMinContrast = 20.0; // grey levels between border and surround for a usable profile
constexpr double kMaxShift = 3.0;     // a refined corner further than this from the detected one is not trusted [px]

}  // namespace

bool refine_corners_by_edges(const cv::Mat& gray, std::vector<cv::Point2f>& corners, int cells,
                             const cv::Mat& camera_matrix, const cv::Mat& distortion) {
  if (corners.size() != 4 || gray.type() != CV_8UC1 || cells < 3) return false;
  const bool lens = !camera_matrix.empty() && !distortion.empty() && cv::countNonZero(distortion) > 0;
  cv::Point2d centre(0, 0);
  for (const cv::Point2f& c : corners) centre += 0.25 * cv::Point2d(c.x, c.y);
  std::array<cv::Vec4f, 4> sides;  // (direction, point) of each fitted edge line
  std::vector<cv::Point2f> edge;
  std::vector<double> profile;
  for (int s = 0; s < 4; ++s) {
    const cv::Point2d a(corners[s].x, corners[s].y), b(corners[(s + 1) % 4].x, corners[(s + 1) % 4].y);
    const double length = std::hypot(b.x - a.x, b.y - a.y);
    if (length < 8.0) return false;
    const cv::Point2d along = (b - a) / length;
    cv::Point2d out(-along.y, along.x);
    if ((centre - a).dot(out) > 0) out = -out;
    // Across the edge: into the black border by less than its width (one cell), and as far out.
    const double reach = std::clamp(0.7 * length / cells, 1.5, 4.0);
    const int half = static_cast<int>(reach / kStep);
    profile.resize(2 * half + 1);
    // Points along the middle of the side only: near a corner the profile would cross the neighbouring edge.
    const int count = std::max(8, static_cast<int>(length / 1.5));
    edge.clear();
    for (int i = 0; i < count; ++i) {
      const cv::Point2d p = a + (0.12 + 0.76 * i / (count - 1)) * (b - a);
      bool inside = true;
      for (int j = -half; j <= half && inside; ++j) {
        profile[j + half] = grey_at(gray, p.x + j * kStep * out.x, p.y + j * kStep * out.y);
        inside = profile[j + half] >= 0.0;
      }
      if (!inside) continue;
      // The darkest grey inside and the lightest outside: the profile's ends may already reach a white data
      // cell or the next marker and would pull the halfway level (by a quarter pixel at 25 px in the test).
      const double dark = *std::min_element(profile.begin(), profile.begin() + half);
      const double light = *std::max_element(profile.begin() + half + 1, profile.end());
      if (light - dark < kMinContrast) continue;
      const double middle = 0.5 * (dark + light);
      for (int j = 0; j < 2 * half; ++j) {
        if (profile[j] < middle && profile[j + 1] >= middle) {
          const double u = (j + (middle - profile[j]) / (profile[j + 1] - profile[j]) - half) * kStep;
          edge.emplace_back(static_cast<float>(p.x + u * out.x), static_cast<float>(p.y + u * out.y));
          break;
        }
      }
    }
    if (edge.size() < 5) return false;
    if (lens) cv::undistortPoints(edge, edge, camera_matrix, distortion, cv::noArray(), camera_matrix);
    // Huber: a few points thrown off by a speck of dirt or a reflection do not tilt the line.
    cv::fitLine(edge, sides[s], cv::DIST_HUBER, 0, 0.01, 0.01);
  }
  std::vector<cv::Point2f> refined(4);
  for (int k = 0; k < 4; ++k) {
    const cv::Vec4f& l1 = sides[(k + 3) % 4];  // the side ending at corner k
    const cv::Vec4f& l2 = sides[k];            // the side starting there
    const double det = l2[0] * l1[1] - l1[0] * l2[1];
    if (std::fabs(det) < 1e-6) return false;
    const double rx = l2[2] - l1[2], ry = l2[3] - l1[3];
    const double t1 = (l2[0] * ry - l2[1] * rx) / det;
    refined[k] = cv::Point2f(static_cast<float>(l1[2] + t1 * l1[0]), static_cast<float>(l1[3] + t1 * l1[1]));
  }
  if (lens) {
    // Ideal pixels to rays (K^-1), then through the lens model back into the image.
    const cv::Matx33d k_inverse = cv::Matx33d(camera_matrix).inv();
    std::vector<cv::Point3f> rays;
    for (const cv::Point2f& p : refined) {
      const cv::Vec3d ray = k_inverse * cv::Vec3d(p.x, p.y, 1.0);
      rays.emplace_back(static_cast<float>(ray[0] / ray[2]), static_cast<float>(ray[1] / ray[2]), 1.0f);
    }
    cv::projectPoints(rays, cv::Vec3d::zeros(), cv::Vec3d::zeros(), camera_matrix, distortion, refined);
  }
  for (int k = 0; k < 4; ++k)
    if (!(std::hypot(refined[k].x - corners[k].x, refined[k].y - corners[k].y) <= kMaxShift)) return false;
  corners = refined;
  return true;
}

}  // namespace encircle
