#pragma once
// Ranges from cameras (issue 4, docs/sources.md): each agent carries a calibrated camera, each target an ArUco
// marker of known size; l_ij is the distance from agent i's camera to the centre of target j's marker, from the
// marker's pose (OpenCV 4.6 cv::aruco). A marker not seen in a frame is a missing range, never a zero.
#include "core/types.h"
#include "sensors/range_source.h"
#include "sensors/rig.h"

#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include <array>
#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace encircle {

struct CameraIntrinsics {
  cv::Mat camera_matrix;  ///< 3 x 3, CV_64F
  cv::Mat distortion;     ///< 1 x N, CV_64F (N = 4, 5, 8, 12 or 14; 0 entries: none)
  cv::Size image_size;    ///< image_width x image_height as calibrated; 0 x 0 when the file does not say
};

/// Reads an OpenCV YAML (or XML) file with `camera_matrix` and `distortion_coefficients` (the names OpenCV's
/// calibration tool writes); throws std::runtime_error naming the file and what is wrong with it.
CameraIntrinsics load_intrinsics(const std::filesystem::path& file);

/// cv::aruco's predefined dictionary for a name such as "DICT_4X4_50"; nullopt for an unknown name.
std::optional<cv::aruco::PREDEFINED_DICTIONARY_NAME> aruco_dictionary(const std::string& name);

struct MarkerSighting {
  int id = 0;
  Vec3 position = Vec3::Zero();  ///< marker centre in the camera frame [m]
  double range = 0.0;            ///< |position|
  Vec3 normal = Vec3::Zero();    ///< the marker's face normal in the camera frame, towards the camera's side
  double reprojection_error = 0; ///< RMS distance of the found corners from the pose's corners [px]
  std::array<cv::Point2f, 4> corners{};  ///< as found [px], cv::aruco's order
};

/// Detects markers in one image and estimates each one's pose. Not thread-safe (keeps scratch buffers).
class MarkerRanger {
 public:
  MarkerRanger(cv::aruco::PREDEFINED_DICTIONARY_NAME dictionary, double marker_size, CameraIntrinsics intrinsics);
  std::vector<MarkerSighting> measure(const cv::Mat& image);
  /// Square candidates of the last measure() that decoded as no marker of the dictionary.
  std::size_t rejected() const { return rejected_.size(); }
  /// The first of the other ArUco and AprilTag families whose markers `image` shows, as "DICT_5X5_1000 (id 12)";
  /// empty for none. Not the dictionary's own family (DICT_4X4_1000 for DICT_4X4_50): its larger dictionary reads a
  /// marker too far or too blurred for the smaller one as some other id. Up to 2.6 measure() calls (all eight
  /// families tried: docs/performance.md): for telling a person the rig names the wrong dictionary, not for every
  /// image.
  std::string other_dictionary(const cv::Mat& image) const;

 private:
  cv::Ptr<cv::aruco::Dictionary> dictionary_;
  cv::aruco::PREDEFINED_DICTIONARY_NAME dictionary_name_;
  std::vector<std::vector<cv::Point2f>> rejected_;
  cv::Ptr<cv::aruco::DetectorParameters> parameters_;
  double marker_size_;
  CameraIntrinsics intrinsics_;
  cv::Mat gray_;
};

/// A marker drawn on an image for people: its corners and its target's range.
struct MarkerOutline {
  int target = 0;
  std::array<cv::Point2f, 4> corners{};
  double range = 0;
};

/// Which marker is on which target, and how far behind the face its centre is. A flat marker (carrier_size 0)
/// is ranged to its own centre; on a cube of edge carrier_size the target's centre lies half an edge behind each
/// face, along the face's normal, and the faces found are averaged.
class MarkerCarriers {
 public:
  /// ids[j]: the markers on target j. Throws std::runtime_error for an id used twice or beyond `dictionary_size`.
  MarkerCarriers(const std::vector<std::vector<int>>& ids, double carrier_size, int dictionary_size,
                 const std::string& dictionary_name);

  struct Fix {
    int faces = 0;                 ///< markers of this target found; 0: not seen
    Vec3 centre = Vec3::Zero();    ///< the target's centre in the camera frame [m]
    double reprojection_error = 0; ///< mean over its faces [px]
  };
  struct Tally {
    std::uint64_t unknown = 0, absurd = 0;  ///< markers of no target; poses behind the camera, too far, not finite
  };
  /// One Fix per target from one image's sightings (fixes is resized to the targets).
  void locate(const std::vector<MarkerSighting>& sightings, std::vector<Fix>& fixes, Tally& tally) const;
  /// What a fix is in a frame's detections (seen, faces, mean reprojection error).
  static RangeDetection detection(const Fix& fix);
  /// The sightings of targets that were fixed, each with its target's range (|centre|), for annotate_camera_image.
  void outlines(const std::vector<MarkerSighting>& sightings, const std::vector<Fix>& fixes,
                std::vector<MarkerOutline>& out) const;
  /// The target a marker id is on; -1 for none.
  int target_of(int id) const { return id >= 0 && id < static_cast<int>(target_of_.size()) ? target_of_[id] : -1; }
  std::size_t targets() const { return targets_; }

 private:
  std::vector<int> target_of_;
  std::size_t targets_;
  double half_ = 0;
};

/// `image` (grey or BGR) with the markers found outlined, each target's range beside its first marker, and the
/// targets not seen listed: what the dashboard, Foxglove and `run --save-frames` show. BGR.
cv::Mat annotate_camera_image(const cv::Mat& image, int agent, std::int64_t k, const std::vector<MarkerOutline>& found,
                              std::size_t targets);

struct CameraCounts {
  std::uint64_t frames = 0;         ///< images read, both cameras
  std::uint64_t frames_missing = 0; ///< steps a camera gave no image (ended, unplugged, stalled)
  std::uint64_t sightings = 0;      ///< markers of the rig's targets seen
  std::uint64_t unknown_markers = 0;///< markers seen whose id is not a target's
  std::uint64_t absurd = 0;         ///< poses refused (behind the camera, beyond 1000 km, not finite)
  std::uint64_t wrong_size = 0;     ///< images not of the calibrated size (intrinsics' image_width x image_height)
  std::uint64_t stream_breaks = 0;  ///< streams that stopped (cut, ended, undecodable) and were opened again
  std::uint64_t stream_open_failures = 0;  ///< attempts to open a stream that found nothing to read
};

/// One step per loop step: each camera's image at time k dt (video files: the frame at that time; devices and
/// streams: the newest image). Agent positions are dead-reckoned from the loop's own commands,
/// x_i(k+1) = x_i(k) + u_i(k), from the rig's agents_start; a rig whose displacements come from a pose stream
/// overrides them (RigSource).
class CameraSource final : public RangeSource {
 public:
  /// Opens both cameras (streams: their readers start, and open in the background) and reads both intrinsics;
  /// throws std::runtime_error naming the camera or file.
  explicit CameraSource(const Rig& rig);
  ~CameraSource() override;

  /// The step's images are taken when the step is first read, so that step 0 waits for started() and each step
  /// ranges the images newest when the loop asks.
  const Frame& frame() const override;
  void apply(const std::array<Vec3, 2>& commands) override;
  std::int64_t length() const override { return length_; }
  std::string describe() const override;
  nlohmann::json status() const override;
  /// Devices and streams: false until every camera has delivered an image, so that step 0 has a view to range
  /// (a stream opens in a second or two: it waits for a key frame). Files: always.
  bool started() const override;
  CameraCounts counts() const;
  void newest_images(std::vector<CameraImage>& out) override;
  /// Starts again at step 0: video files from their first image, agents at agents_start.
  void restart();

  /// A stream is given up on and opened again when it delivers nothing for this long (a cut, a sender that
  /// stopped); opening waits at most kStreamOpenTimeout, so that closing the source never waits longer.
  static constexpr int kStreamReadTimeoutMs = 2000;
  static constexpr int kStreamOpenTimeoutMs = 5000;

 private:
  void capture();  // the images of step frame_.k, into frame_.ranges
  bool captured_ = false;  ///< capture() ran for frame_.k
  /// A device or a stream is read on its own thread, which keeps only the newest image: a camera that stalls (a
  /// read that blocks, a stream cut or full of garbage) must never hold the loop up; it only makes that agent's
  /// ranges missing after frame_timeout. A stream that breaks is opened again, for as long as the source lives.
  struct LiveReader {
    std::thread thread;
    std::mutex mutex;
    /// The newest images with when each was read, oldest first: enough to find both cameras' images of one step.
    static constexpr std::size_t kKept = 8;
    std::deque<std::pair<cv::Mat, std::chrono::steady_clock::time_point>> recent;
    std::uint64_t serial = 0;  ///< images read so far
    std::atomic<bool> stop{false};
    std::atomic<std::uint64_t> breaks{0}, open_failures{0};
    std::atomic<bool> open{false};
    std::atomic<bool> done{false};  ///< the thread has returned
  };
  struct Eye {
    cv::VideoCapture capture;              ///< files and devices; a stream's capture lives on its reader thread
    /// Devices and streams. A stream's reader owns itself too: one blocked opening a silent stream is left to end
    /// on its own (within kStreamOpenTimeoutMs) rather than waited for, so that switching rigs is immediate.
    std::shared_ptr<LiveReader> reader;
    std::uint64_t used_serial = 0;         ///< the reader's image last ranged (0: none yet)
    bool is_file = false, is_stream = false;
    double fps = 0.0;
    std::int64_t next_index = 0;  ///< video files: the index of the next image read() returns
    std::optional<MarkerRanger> ranger;
    cv::Size calibrated;             ///< the intrinsics' image size; 0 x 0: any
    std::string name;
    bool stalled = false;
    cv::Size wrong_size;             ///< of the last image, when it was not the calibrated size
    cv::Mat image;                   ///< the image of the current step (reused: no copy per step)
    std::int64_t image_k = -1;       ///< its step; -1: none
    std::int64_t given_k = -1;       ///< the step of the last image newest_images() gave
    std::vector<MarkerOutline> found;  ///< in `image`
    /// Images in a row with square candidates but no marker of the rig's dictionary, and what they show instead
    /// (MarkerRanger::other_dictionary, tried at most once per kDictionaryProbeSteps steps).
    int undecoded_images = 0;
    std::int64_t probe_after = 0;
    std::string other_dictionary;
  };
  /// A camera whose images show squares but no marker for this many images in a row is checked for markers of
  /// another dictionary (a second at 10 Hz), and then at most once per kDictionaryProbeSteps steps: a check costs
  /// at most 11 ms of the loop's thread (docs/performance.md).
  static constexpr int kUndecodedImages = 10;
  static constexpr int kDictionaryProbeSteps = 50;
  Rig rig_;
  std::optional<MarkerCarriers> carriers_;
  std::array<Eye, 2> eyes_;
  Frame frame_;
  std::int64_t length_ = -1;
  CameraCounts counts_;
  std::vector<MarkerCarriers::Fix> fixes_;  ///< scratch
  /// When each of the last steps was taken (its images read), at [k % size], for telling which step a live
  /// camera's image shows.
  std::array<std::pair<std::int64_t, std::chrono::steady_clock::time_point>, kMaxRangeAge + 1> step_times_{};
  /// Copies into eye.image the live camera's image of `step`, or the newest before it; false when none is younger
  /// than frame_timeout.
  bool take_live_image(Eye& eye, std::int64_t step, std::chrono::steady_clock::time_point now);
  /// The step a live image read at `read_at` shows (rig latency before it); -1 when older than the steps kept.
  std::int64_t step_shown(std::chrono::steady_clock::time_point read_at) const;
};

}  // namespace encircle
