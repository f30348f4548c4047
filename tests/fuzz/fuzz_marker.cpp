// libFuzzer harness: bytes as four corner guesses and a 64 x 64 grey image, into the corner refinement from a
// marker's edges (with and without a lens) and the whole marker ranger. Never crashes; a refinement either leaves
// the corners as they were or moves each by at most 3 px to a finite place.
//
// Layout: bytes 0-15 the corners (x, y as little-endian 16-bit, pixel = value / 512 - 32, so corners also fall
// outside the image), byte 16 the marker's width in cells (3 + b % 6), then up to 4096 grey levels row by row.
#include "sensors/camera_source.h"
#include "sensors/marker_edges.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  constexpr int kSide = 64;
  constexpr std::size_t kHeader = 17;
  if (size < kHeader) return 0;
  std::vector<cv::Point2f> guess(4);
  for (int c = 0; c < 4; ++c) {
    const auto word = [&](int at) { return static_cast<unsigned>(data[at] | (data[at + 1] << 8)); };
    guess[c] = cv::Point2f(word(4 * c) / 512.0f - 32.0f, word(4 * c + 2) / 512.0f - 32.0f);
  }
  const int cells = 3 + data[16] % 6;
  cv::Mat image(kSide, kSide, CV_8UC1, cv::Scalar(0));
  std::memcpy(image.data, data + kHeader, std::min<std::size_t>(size - kHeader, kSide * kSide));

  static const cv::Mat k = (cv::Mat_<double>(3, 3) << 60, 0, 31.5, 0, 60, 31.5, 0, 0, 1);
  static const cv::Mat lens = (cv::Mat_<double>(1, 5) << -0.3, 0.1, 0.001, -0.001, 0);
  for (const bool with_lens : {false, true}) {
    std::vector<cv::Point2f> corners = guess;
    const bool refined = with_lens ? refine_corners_by_edges(image, corners, cells, k, lens)
                                   : refine_corners_by_edges(image, corners, cells);
    if (!refined && corners != guess) std::abort();  // a refusal leaves them as they were
    if (refined)
      for (int c = 0; c < 4; ++c)
        if (!std::isfinite(corners[c].x) || !std::isfinite(corners[c].y) ||
            std::hypot(corners[c].x - guess[c].x, corners[c].y - guess[c].y) > 3.001)
          std::abort();
  }
  static MarkerRanger ranger(cv::aruco::DICT_4X4_50, 0.2, {k, lens, cv::Size()});
  ranger.measure(image);  // whatever it finds in noise, it must not crash
  return 0;
}
