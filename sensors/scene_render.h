#pragma once
// The project's camera renderer: what a pinhole camera on an agent sees of targets that carry ArUco markers.
// Used by the simulator's camera sensor (sensors/camera_sensor.h) and by the tests' still images. Images are 8-bit
// grey. Everything is drawn finer than a pixel and averaged down, as a sensor integrates light over each pixel:
// drawn straight into the image, every edge would land on whole pixels, an error of up to half a pixel that a real
// camera does not make and that would hide how well corners can be found.
#include "core/types.h"

#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>

#include <array>
#include <map>
#include <vector>

namespace encircle::render {

/// Draws `texture` (8-bit grey) into `image` so that its four corners (top left, top right, bottom right, bottom
/// left) land on `corners` [px]; each texture value is multiplied by `gain` (lighting). Pixels the quad covers
/// only partly get the mixture of quad and background they would integrate.
void draw_quad(cv::Mat& image, const cv::Mat& texture, const std::array<cv::Point2d, 4>& corners, double gain = 1.0);

/// Gaussian blur of `sigma` px and Gaussian noise of `noise_sigma` grey levels, drawn from `rng`.
void blur_and_noise(cv::Mat& image, double sigma, double noise_sigma, cv::RNG& rng);

/// A white card `card_fraction` times as wide as the marker, with marker `id` of `dictionary` in its middle.
cv::Mat marker_card(const cv::Ptr<cv::aruco::Dictionary>& dictionary, int id, double card_fraction);

/// A level camera (a Tello's: fixed forward, yawed by the vehicle) at `position` looking along `yaw` [rad, from
/// the world x axis, counter-clockwise about z]; world z is up. Camera frame as OpenCV's: x right, y down, z ahead.
struct CameraPose {
  Vec3 position = Vec3::Zero();
  double yaw = 0.0;
  Mat3 world_to_camera() const;
};

/// Pinhole intrinsics for an image `width` x `height` and a horizontal field of view `fov_deg`; no distortion.
cv::Mat pinhole(int width, int height, double fov_deg);

/// Targets as cubes of edge `carrier_size` centred on each target, a marker on each of the four sides and the
/// top: target j's faces carry ids 5 j + f, f = 0..4 for the +x, +y, -x, -y and top faces.
struct MarkerCubes {
  static constexpr int kFaces = 5;
  double marker_size = 0.2;
  double carrier_size = 0.3;
  cv::aruco::PREDEFINED_DICTIONARY_NAME dictionary = cv::aruco::DICT_4X4_250;
};

struct Lighting {
  double brightness = 1.0;                    ///< 1: a lit room; 0.2: dusk (low contrast, noise looms larger)
  Vec3 sun = Vec3(0.4, 0.3, 0.85).normalized();  ///< towards the light
  double ambient = 0.45;                      ///< share of light that does not depend on a face's angle
};

/// Draws whole views of the world. Keeps the marker cards it has drawn; not thread-safe.
class SceneRenderer {
 public:
  SceneRenderer(const MarkerCubes& cubes, int width, int height, double fov_deg);

  const cv::Mat& camera_matrix() const { return k_; }
  int width() const { return width_; }
  int height() const { return height_; }

  /// The view from `camera` of the targets at `targets`: floor and backdrop, then the cubes' faces from the
  /// farthest to the nearest (nearer ones cover farther ones), shaded by `light`; no blur or noise (the caller's).
  void render(const CameraPose& camera, const std::vector<Vec3>& targets, const Lighting& light, cv::Mat& out);

 private:
  const cv::Mat& card(int id);

  MarkerCubes cubes_;
  int width_, height_;
  cv::Mat k_;
  cv::Ptr<cv::aruco::Dictionary> dictionary_;
  std::map<int, cv::Mat> cards_;
  cv::Mat backdrop_;  ///< floor and wall texture, drawn once
  struct Face {
    double depth;
    int id;
    double gain;
    std::array<cv::Point2d, 4> corners;
  };
  std::vector<Face> faces_;  ///< scratch
};

}  // namespace encircle::render
