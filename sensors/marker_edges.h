#pragma once
// Sub-pixel corners of a square marker from its four edges.
//
// A marker's range comes from its apparent size, so a corner error of a fraction of a pixel is a range error of
// a few per cent once the marker spans a few dozen pixels. cv::aruco's sub-pixel corner step is pulled into the
// square by a camera's blur (on the test's rendered views its ranges are long by 0.5-0.9 % on average, 3.2 % at
// worst for a 24 px marker), and its AprilTag refinement costs more than ten detections. An edge is better
// defined than a corner: where the grey level is halfway between the black border and the light surround is the
// edge itself under any symmetric blur. Lines fitted to many such points, intersected, give the corners
// (docs/sources.md has the figures: 0.09 % mean and 0.38 % worst at 24 px).
#include <opencv2/core.hpp>

#include <vector>

namespace encircle {

/// Refines the four corners of a marker detected in an 8-bit grey image. `cells` is the marker's width in cells,
/// its black border included (6 for a 4x4 dictionary), which bounds how far inwards an edge is looked for.
/// With a lens (camera matrix and distortion coefficients, as OpenCV's calibration gives them; an empty or zero
/// `distortion` is none) the edge points are undistorted before the lines are fitted, since the lens bends
/// straight edges, and the corners are distorted back: they stay in image coordinates. Returns false, leaving
/// `corners` as they were, when a side shows too few clear edge points (a marker cut by the image border, low
/// contrast) or a corner would move by more than 3 px.
bool refine_corners_by_edges(const cv::Mat& gray, std::vector<cv::Point2f>& corners, int cells,
                             const cv::Mat& camera_matrix = {}, const cv::Mat& distortion = {});

}  // namespace encircle
