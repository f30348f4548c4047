#include "sensors/camera_source.h"

#include <opencv2/imgcodecs.hpp>

#include "sensors/marker_edges.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <stdexcept>

namespace encircle {

namespace {

#if defined(__SANITIZE_THREAD__)
// A ThreadSanitizer build runs OpenCV on the calling thread. OpenCV's worker threads (TBB) are not instrumented:
// ThreadSanitizer sees their copies into encircle's images but not the library's synchronisation, and reported
// races inside libopencv_imgproc and libopencv_aruco for every test that renders or ranges images. Set before main,
// so before any image is made; the plain and ASan builds keep OpenCV's threads.
[[maybe_unused]] const bool kOpenCvOnTheCallingThread = (cv::setNumThreads(0), true);
#endif

const std::pair<const char*, cv::aruco::PREDEFINED_DICTIONARY_NAME> kDictionaries[] = {
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50},       {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250},     {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50},       {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250},     {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50},       {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250},     {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50},       {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250},     {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}, {"DICT_APRILTAG_16h5", cv::aruco::DICT_APRILTAG_16h5},
    {"DICT_APRILTAG_25h9", cv::aruco::DICT_APRILTAG_25h9},   {"DICT_APRILTAG_36h10", cv::aruco::DICT_APRILTAG_36h10},
    {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11},
};

/// Markers per dictionary: an id beyond it can never be seen, which is a configuration error.
int dictionary_size(cv::aruco::PREDEFINED_DICTIONARY_NAME d) {
  return cv::aruco::getPredefinedDictionary(d)->bytesList.rows;
}

}  // namespace

std::optional<cv::aruco::PREDEFINED_DICTIONARY_NAME> aruco_dictionary(const std::string& name) {
  for (const auto& [n, d] : kDictionaries)
    if (name == n) return d;
  return std::nullopt;
}

MarkerCarriers::MarkerCarriers(const std::vector<std::vector<int>>& ids, double carrier_size, int dictionary_size,
                               const std::string& dictionary_name)
    : target_of_(static_cast<std::size_t>(std::max(dictionary_size, 0)), -1), targets_(ids.size()), half_(carrier_size / 2) {
  for (std::size_t j = 0; j < ids.size(); ++j)
    for (const int id : ids[j]) {
      if (id < 0 || id >= dictionary_size)
        throw std::runtime_error("marker id " + std::to_string(id) + " is not in " + dictionary_name + " (ids 0.." +
                                 std::to_string(dictionary_size - 1) + ")");
      if (target_of_[id] >= 0) throw std::runtime_error("marker id " + std::to_string(id) + " is on two targets");
      target_of_[id] = static_cast<int>(j);
    }
}

void MarkerCarriers::locate(const std::vector<MarkerSighting>& sightings, std::vector<Fix>& fixes, Tally& tally) const {
  fixes.assign(targets_, Fix{});
  for (const MarkerSighting& s : sightings) {
    const int j = target_of(s.id);
    if (j < 0) {
      ++tally.unknown;
      continue;
    }
    const Vec3 centre = s.position - half_ * s.normal;  // half an edge behind the face (0 for a flat marker)
    if (!centre.allFinite() || centre.z() <= 0 || !(centre.norm() <= kMaxMetres)) {
      ++tally.absurd;
      continue;
    }
    Fix& f = fixes[static_cast<std::size_t>(j)];
    f.centre += centre;
    f.reprojection_error += s.reprojection_error;
    ++f.faces;
  }
  for (Fix& f : fixes)
    if (f.faces > 0) {
      f.centre /= f.faces;
      f.reprojection_error /= f.faces;
    }
}

RangeDetection MarkerCarriers::detection(const Fix& fix) {
  RangeDetection d;
  d.seen = fix.faces > 0;
  d.faces = static_cast<std::uint8_t>(std::min(fix.faces, 255));
  d.reprojection_error = fix.faces > 0 ? static_cast<float>(fix.reprojection_error) : 0.f;
  return d;
}

void MarkerCarriers::outlines(const std::vector<MarkerSighting>& sightings, const std::vector<Fix>& fixes,
                              std::vector<MarkerOutline>& out) const {
  out.clear();
  for (const MarkerSighting& s : sightings) {
    const int j = target_of(s.id);
    if (j >= 0 && fixes[static_cast<std::size_t>(j)].faces > 0)
      out.push_back({j, s.corners, fixes[static_cast<std::size_t>(j)].centre.norm()});
  }
}

cv::Mat annotate_camera_image(const cv::Mat& image, int agent, std::int64_t k, const std::vector<MarkerOutline>& found,
                              std::size_t targets) {
  cv::Mat out;
  if (image.empty()) return out;
  if (image.channels() == 1) cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else image.copyTo(out);
  const cv::Scalar green(60, 200, 60), red(40, 40, 230), white(255, 255, 255), black(0, 0, 0);
  // Sizes for a 640-pixel-wide image, which the dashboard shows at about a third of that: text about 10 screen
  // pixels high there, drawn over a dark edge so that it reads on the grey floor and the bright sky alike.
  const double unit = std::max(1.0, out.cols / 640.0);
  const int thickness = static_cast<int>(std::lround(2 * unit)), row = static_cast<int>(std::lround(30 * unit));
  const auto text = [&](const std::string& what, cv::Point at, const cv::Scalar& colour) {
    cv::putText(out, what, at, cv::FONT_HERSHEY_SIMPLEX, 1.0 * unit, black, thickness + 3, cv::LINE_AA);
    cv::putText(out, what, at, cv::FONT_HERSHEY_SIMPLEX, 1.0 * unit, colour, thickness, cv::LINE_AA);
  };
  std::vector<char> seen(targets, 0);
  int labels = 0;
  for (const MarkerOutline& s : found) {
    if (s.target < 0 || static_cast<std::size_t>(s.target) >= targets) continue;
    std::vector<cv::Point> outline;
    for (const cv::Point2f& c : s.corners) outline.emplace_back(cvRound(c.x), cvRound(c.y));
    cv::polylines(out, outline, true, green, thickness, cv::LINE_AA);
    if (seen[static_cast<std::size_t>(s.target)]) continue;
    // One label per target, below its first marker found, on one of three rows so that a tight group stays legible.
    seen[static_cast<std::size_t>(s.target)] = 1;
    const cv::Rect box = cv::boundingRect(outline);
    char label[48];
    std::snprintf(label, sizeof label, "T%d %.2f m", s.target + 1, s.range);
    const int x = std::clamp(box.x, 4, std::max(4, out.cols - static_cast<int>(170 * unit)));
    text(label, {x, box.y + box.height + row * (1 + labels++ % 3)}, green);
  }
  std::string missing;
  for (std::size_t j = 0; j < targets; ++j)
    if (!seen[j]) missing += (missing.empty() ? "" : ", ") + std::string("T") + std::to_string(j + 1);
  char header[64];
  std::snprintf(header, sizeof header, "agent %d  k %lld", agent + 1, static_cast<long long>(k));
  text(header, {8, row}, white);
  if (!missing.empty())
    text("not seen: " + (missing.size() > 40 ? missing.substr(0, 37) + "..." : missing), {8, 2 * row + 4}, red);
  return out;
}

CameraIntrinsics load_intrinsics(const std::filesystem::path& file) {
  const std::string name = file.string();
  std::error_code ec;
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) throw std::runtime_error(name + ": cannot read the intrinsics file (" + ec.message() + ")");
  if (size > (1u << 20)) throw std::runtime_error(name + ": intrinsics file of " + std::to_string(size) + " bytes; the limit is 1 MiB");
  CameraIntrinsics c;
  try {
    cv::FileStorage fs(name, cv::FileStorage::READ);
    if (!fs.isOpened()) throw std::runtime_error(name + ": not an OpenCV YAML or XML file");
    fs["camera_matrix"] >> c.camera_matrix;
    fs["distortion_coefficients"] >> c.distortion;
    int width = 0, height = 0;
    if (!fs["image_width"].empty()) fs["image_width"] >> width;
    if (!fs["image_height"].empty()) fs["image_height"] >> height;
    if (width > 0 && height > 0 && width <= 100000 && height <= 100000) c.image_size = cv::Size(width, height);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(name + ": not a readable OpenCV YAML file (" + e.msg + ")");
  }
  if (c.camera_matrix.empty()) throw std::runtime_error(name + ": missing camera_matrix (a 3 x 3 matrix)");
  if (c.camera_matrix.rows != 3 || c.camera_matrix.cols != 3)
    throw std::runtime_error(name + ": camera_matrix is " + std::to_string(c.camera_matrix.rows) + " x " +
                             std::to_string(c.camera_matrix.cols) + ", not 3 x 3");
  c.camera_matrix.convertTo(c.camera_matrix, CV_64F);
  const double fx = c.camera_matrix.at<double>(0, 0), fy = c.camera_matrix.at<double>(1, 1);
  if (!cv::checkRange(c.camera_matrix) || !(fx > 0) || !(fy > 0) || fx > 1e6 || fy > 1e6)
    throw std::runtime_error(name + ": camera_matrix needs finite focal lengths fx, fy in (0, 1e6] pixels");
  if (c.distortion.empty()) {
    c.distortion = cv::Mat::zeros(1, 5, CV_64F);
  } else {
    c.distortion = c.distortion.reshape(1, 1);
    const int n = c.distortion.cols;
    if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14)
      throw std::runtime_error(name + ": distortion_coefficients has " + std::to_string(n) +
                               " entries; OpenCV takes 4, 5, 8, 12 or 14");
    c.distortion.convertTo(c.distortion, CV_64F);
    if (!cv::checkRange(c.distortion)) throw std::runtime_error(name + ": distortion_coefficients are not all finite");
  }
  return c;
}

MarkerRanger::MarkerRanger(cv::aruco::PREDEFINED_DICTIONARY_NAME dictionary, double marker_size,
                           CameraIntrinsics intrinsics)
    : dictionary_(cv::aruco::getPredefinedDictionary(dictionary)),
      dictionary_name_(dictionary),
      parameters_(cv::aruco::DetectorParameters::create()),
      marker_size_(marker_size),
      intrinsics_(std::move(intrinsics)) {
  // Corners are refined here, from the marker's edges (sensors/marker_edges.h): at 5 m a marker may be 25 px
  // wide, and a pixel of corner error is then 4 % of the range.
  parameters_->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
}

std::vector<MarkerSighting> MarkerRanger::measure(const cv::Mat& image) {
  if (image.channels() == 1) gray_ = image;
  else cv::cvtColor(image, gray_, cv::COLOR_BGR2GRAY);
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(gray_, dictionary_, corners, ids, parameters_, rejected_);
  std::vector<MarkerSighting> out;
  if (ids.empty()) return out;
  const int cells = dictionary_->markerSize + 2;
  // Corners from the edges; where a side cannot be followed, the corner detector's sub-pixel step (cv::aruco's).
  for (std::vector<cv::Point2f>& c : corners)
    if (!refine_corners_by_edges(gray_, c, cells, intrinsics_.camera_matrix, intrinsics_.distortion))
      cv::cornerSubPix(gray_, c, cv::Size(5, 5), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::MAX_ITER | cv::TermCriteria::EPS, 30, 0.1));
  std::vector<cv::Vec3d> rvecs, tvecs;
  cv::aruco::estimatePoseSingleMarkers(corners, static_cast<float>(marker_size_), intrinsics_.camera_matrix,
                                       intrinsics_.distortion, rvecs, tvecs);
  const float h = static_cast<float>(marker_size_ / 2);
  // cv::aruco's marker frame: x right, y up, z out of the marker's face.
  const std::vector<cv::Point3f> object = {{-h, h, 0}, {h, h, 0}, {h, -h, 0}, {-h, -h, 0}};
  std::vector<cv::Point2f> reprojected;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    MarkerSighting s;
    s.id = ids[i];
    s.position = Vec3(tvecs[i][0], tvecs[i][1], tvecs[i][2]);
    s.range = s.position.norm();
    cv::Matx33d rotation;
    cv::Rodrigues(rvecs[i], rotation);
    s.normal = Vec3(rotation(0, 2), rotation(1, 2), rotation(2, 2));
    cv::projectPoints(object, rvecs[i], tvecs[i], intrinsics_.camera_matrix, intrinsics_.distortion, reprojected);
    double squares = 0;
    for (int c = 0; c < 4; ++c) {
      const cv::Point2f d = reprojected[c] - corners[i][c];
      squares += d.dot(d);
    }
    s.reprojection_error = std::sqrt(squares / 4);
    for (int c = 0; c < 4; ++c) s.corners[c] = corners[i][c];
    out.push_back(s);
  }
  return out;
}

std::string MarkerRanger::other_dictionary(const cv::Mat& image) const {
  // The largest dictionary of each family (each smaller one is its first ids); AprilTag 16h5 is left out, as its
  // few bits decode ordinary squares too.
  static constexpr std::pair<const char*, cv::aruco::PREDEFINED_DICTIONARY_NAME> kFamilies[] = {
      {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},         {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
      {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},         {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}, {"DICT_APRILTAG_25h9", cv::aruco::DICT_APRILTAG_25h9},
      {"DICT_APRILTAG_36h10", cv::aruco::DICT_APRILTAG_36h10}, {"DICT_APRILTAG_36h11", cv::aruco::DICT_APRILTAG_36h11}};
  cv::Mat gray;
  if (image.channels() == 1) gray = image;
  else cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  // DICT_4X4_50 .. DICT_7X7_1000 come in families of four sizes, each in order.
  const auto family_of = [](cv::aruco::PREDEFINED_DICTIONARY_NAME d) {
    return d <= cv::aruco::DICT_7X7_1000 ? static_cast<int>(d) / 4 : static_cast<int>(d) + 100;
  };
  for (const auto& [name, family] : kFamilies) {
    if (family_of(family) == family_of(dictionary_name_)) continue;
    cv::aruco::detectMarkers(gray, cv::aruco::getPredefinedDictionary(family), corners, ids, parameters_);
    if (!ids.empty()) return std::string(name) + " (id " + std::to_string(ids.front()) + ")";
  }
  return "";
}

namespace {

/// OpenCV's FFmpeg back end probes a stream up to 5 MB before its first image: half a minute of a small H.264
/// stream (a Tello's, the stand-in's). 32 kB holds the parameter sets and a key frame. Set only when the user has
/// not set OpenCV's own variable, and before any reader thread runs (setenv is not safe beside getenv).
void set_stream_probe_size() {
  ::setenv("OPENCV_FFMPEG_CAPTURE_OPTIONS", "probesize;500000|analyzeduration;1000000", 0);
}

}  // namespace

CameraSource::CameraSource(const Rig& rig) : rig_(rig) {
  const CameraSpec& spec = rig_.camera;
  const auto dictionary = aruco_dictionary(spec.dictionary);
  if (!dictionary) throw std::runtime_error("camera.dictionary: \"" + spec.dictionary + "\" is not an OpenCV ArUco dictionary");
  try {
    carriers_.emplace(spec.marker_ids, spec.carrier_size, dictionary_size(*dictionary), spec.dictionary);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error("camera.marker_ids: " + std::string(e.what()));
  }
  std::int64_t shortest = std::numeric_limits<std::int64_t>::max();
  bool all_files = true;
  for (const CameraSpec::Eye& e : spec.agents)
    if (!e.stream.empty()) set_stream_probe_size();
  for (int i = 0; i < 2; ++i) {
    Eye& eye = eyes_[i];
    const CameraSpec::Eye& e = spec.agents[i];
    CameraIntrinsics intrinsics = load_intrinsics(e.intrinsics);
    eye.calibrated = intrinsics.image_size;
    eye.ranger.emplace(*dictionary, spec.marker_size, std::move(intrinsics));
    eye.is_file = !e.video.empty();
    eye.is_stream = !e.stream.empty();
    eye.name = "agent " + std::to_string(i + 1) + "'s camera (" +
               (eye.is_file ? e.video : eye.is_stream ? e.stream : "device " + std::to_string(e.device)) + ")";
    if (eye.is_file) {
      if (!std::filesystem::is_regular_file(e.video)) throw std::runtime_error(eye.name + ": no such file");
      // Named backends: "any" would also probe GStreamer and USB camera SDKs, slow and leaky for a plain file.
      eye.capture.open(e.video, cv::CAP_FFMPEG);
      if (!eye.capture.isOpened()) eye.capture.open(e.video, cv::CAP_OPENCV_MJPEG);
    } else if (!eye.is_stream) {
      eye.capture.open(e.device, cv::CAP_V4L2);
    }
    if (!eye.is_stream && !eye.capture.isOpened()) throw std::runtime_error(eye.name + " cannot be opened");
    if (eye.is_file) {
      eye.fps = eye.capture.get(cv::CAP_PROP_FPS);
      if (!(eye.fps > 0 && eye.fps < 10000)) throw std::runtime_error(eye.name + ": the video has no frame rate");
      const double frames = eye.capture.get(cv::CAP_PROP_FRAME_COUNT);
      if (frames > 0) shortest = std::min(shortest, static_cast<std::int64_t>(std::floor((frames - 1) / eye.fps / rig_.dt)) + 1);
      continue;
    }
    all_files = false;
    eye.reader = std::make_shared<LiveReader>();
    if (!eye.is_stream) {
      eye.capture.set(cv::CAP_PROP_BUFFERSIZE, 1);  // the newest image, not a queue of old ones
      eye.reader->open = true;
    }
    // A stream is opened on its reader thread: no sender yet is a normal start (the stand-in, a drone taking off),
    // and opening one waits until images come or kStreamOpenTimeoutMs passes.
    LiveReader* reader_of_device = eye.is_stream ? nullptr : eye.reader.get();
    eye.reader->thread = std::thread([owned = eye.is_stream ? eye.reader : nullptr, reader_of_device,
                                      capture = &eye.capture, url = e.stream] {
      LiveReader* reader = owned ? owned.get() : reader_of_device;
      cv::VideoCapture stream;
      cv::VideoCapture& source = url.empty() ? *capture : stream;
      cv::Mat image;
      while (!reader->stop) {
        if (!url.empty() && !stream.isOpened()) {
          if (!stream.open(url, cv::CAP_FFMPEG, {cv::CAP_PROP_OPEN_TIMEOUT_MSEC, kStreamOpenTimeoutMs,
                                                  cv::CAP_PROP_READ_TIMEOUT_MSEC, kStreamReadTimeoutMs})) {
            ++reader->open_failures;
            std::this_thread::sleep_for(std::chrono::milliseconds(200));
            continue;
          }
          reader->open = true;
        }
        if (!source.read(image) || image.empty()) {
          if (!url.empty()) {  // cut, ended, or nothing decodable for kStreamReadTimeoutMs: open it again
            ++reader->breaks;
            reader->open = false;
            stream.release();
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(20));  // unplugged: try again, gently
          continue;
        }
        const auto read_at = std::chrono::steady_clock::now();
        std::lock_guard lock(reader->mutex);
        if (reader->recent.size() >= LiveReader::kKept) {
          image.copyTo(reader->recent.front().first);  // reuse the oldest buffer
          reader->recent.push_back(std::move(reader->recent.front()));
          reader->recent.pop_front();
          reader->recent.back().second = read_at;
        } else {
          reader->recent.emplace_back(image.clone(), read_at);
        }
        ++reader->serial;
      }
      reader->done = true;
    });
  }
  if (all_files && shortest != std::numeric_limits<std::int64_t>::max()) length_ = shortest;
  if (rig_.steps > 0) length_ = length_ < 0 ? rig_.steps : std::min(length_, rig_.steps);
  const std::size_t m = rig_.target_bodies.size();
  frame_.k = 0;
  frame_.agents = rig_.agents_start;
  frame_.ranges.assign(2 * m, std::numeric_limits<double>::quiet_NaN());
  frame_.range_valid.assign(2 * m, 0);
  frame_.detections.assign(2 * m, RangeDetection{});
  for (auto& st : step_times_) st.first = -1;
}

const Frame& CameraSource::frame() const {
  // Reading a step takes its images once: logically const (the step is what the cameras saw when it was read).
  if (!captured_) const_cast<CameraSource*>(this)->capture();
  return frame_;
}

bool CameraSource::take_live_image(Eye& eye, std::int64_t step, std::chrono::steady_clock::time_point now) {
  // Only a device's first step waits (up to frame_timeout: a device may need a moment after opening); later ones
  // never do, and a stream never does, so a stalled camera cannot slow the loop.
  const auto timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(rig_.camera.frame_timeout));
  const bool wait = eye.used_serial == 0 && !eye.is_stream;
  const auto deadline = now + (wait ? timeout : std::chrono::steady_clock::duration::zero());
  for (;;) {
    {
      std::lock_guard lock(eye.reader->mutex);
      // The image of `step`; failing that the newest before it (a camera slower than the loop), never a newer one.
      const cv::Mat* chosen = nullptr;
      std::int64_t chosen_step = -1;
      for (const auto& [image, read_at] : eye.reader->recent) {
        if (std::chrono::steady_clock::now() - read_at >= timeout) continue;
        const std::int64_t s = step_shown(read_at);
        if (s >= 0 && s <= step && s >= chosen_step) chosen = &image, chosen_step = s;
      }
      if (chosen) {
        chosen->copyTo(eye.image);
        eye.used_serial = eye.reader->serial;
        return true;
      }
    }
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

std::int64_t CameraSource::step_shown(std::chrono::steady_clock::time_point read_at) const {
  const auto taken = read_at - std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                   std::chrono::duration<double>(rig_.camera.latency));
  std::int64_t best = -1, earliest = std::numeric_limits<std::int64_t>::max();
  for (const auto& [k, at] : step_times_) {
    if (k < 0 || k > frame_.k) continue;
    earliest = std::min(earliest, k);
    if (at <= taken) best = std::max(best, k);
  }
  // Taken before the first step kept: of step 0 if that is the run's start (the world waited for it), else too old.
  if (best < 0 && earliest == 0) best = 0;
  return best;
}

void CameraSource::capture() {
  captured_ = true;
  const std::size_t m = rig_.target_bodies.size();
  const auto now = std::chrono::steady_clock::now();
  step_times_[static_cast<std::size_t>(frame_.k) % step_times_.size()] = {frame_.k, now};
  // Live cameras: the newest step both have an image of (each image's step from when it was read, less the
  // rig's latency). Ranged together, the two cameras' ranges describe one moment, as (9) needs; the loop pairs
  // them with the agents' positions of that step (Frame::range_age).
  const auto timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(rig_.camera.frame_timeout));
  std::int64_t shown_step = frame_.k;
  bool live = false;
  for (Eye& eye : eyes_) {
    if (!eye.reader) continue;
    live = true;
    std::int64_t newest = -1;
    std::lock_guard lock(eye.reader->mutex);
    for (const auto& [image, read_at] : eye.reader->recent)
      if (now - read_at < timeout) newest = std::max(newest, step_shown(read_at));
    if (newest >= 0) shown_step = std::min(shown_step, newest);
  }
  frame_.range_age = static_cast<int>(frame_.k - shown_step);
  // The step a live image shows is guessed from the rig's latency in seconds: good to a step either way (measured
  // with the stand-in's stream: idle, 87 % of the images matched to their own step; with the machine's cores busy,
  // 40 % one step late).
  frame_.range_age_spread = live ? 1 : 0;
  std::fill(frame_.ranges.begin(), frame_.ranges.end(), std::numeric_limits<double>::quiet_NaN());
  std::fill(frame_.range_valid.begin(), frame_.range_valid.end(), 0);
  std::fill(frame_.detections.begin(), frame_.detections.end(), RangeDetection{});
  const double t = static_cast<double>(frame_.k) * rig_.dt;
  for (int i = 0; i < 2; ++i) {
    Eye& eye = eyes_[i];
    bool got = false;
    if (eye.is_file) {
      // The image shown at time t: skip the ones between loop steps (the video usually runs faster).
      const auto wanted = static_cast<std::int64_t>(std::llround(t * eye.fps));
      while (eye.next_index < wanted && eye.capture.grab()) ++eye.next_index;
      got = eye.next_index == wanted && eye.capture.read(eye.image);
      if (got) ++eye.next_index;
    } else {
      got = take_live_image(eye, shown_step, now);
    }
    if (!got || eye.image.empty()) {
      ++counts_.frames_missing;
      eye.stalled = true;
      eye.image_k = -1;
      eye.found.clear();
      continue;  // this agent's ranges stay missing
    }
    if (eye.calibrated.area() > 0 && eye.image.size() != eye.calibrated) {
      // Intrinsics are for one image size: another (a stream's other mode, a scaled video) ranges wrongly.
      ++counts_.wrong_size;
      eye.wrong_size = eye.image.size();
      eye.stalled = true;
      eye.image_k = -1;
      eye.found.clear();
      continue;
    }
    eye.wrong_size = cv::Size();
    eye.stalled = false;
    eye.image_k = frame_.k;
    ++counts_.frames;
    MarkerCarriers::Tally tally;
    std::vector<MarkerSighting> sightings = eye.ranger->measure(eye.image);
    if (!sightings.empty() || eye.ranger->rejected() == 0) {
      eye.undecoded_images = 0;
      eye.other_dictionary.clear();
    } else if (++eye.undecoded_images >= kUndecodedImages && frame_.k >= eye.probe_after) {
      // Squares, and none of them a marker of the rig's dictionary: markers of another, most likely.
      eye.other_dictionary = eye.ranger->other_dictionary(eye.image);
      eye.probe_after = frame_.k + kDictionaryProbeSteps;
    }
    carriers_->locate(sightings, fixes_, tally);
    counts_.unknown_markers += tally.unknown;
    counts_.absurd += tally.absurd;
    for (std::size_t j = 0; j < m; ++j) {
      const MarkerCarriers::Fix& fix = fixes_[j];
      if (fix.faces == 0) continue;
      frame_.ranges[i * m + j] = fix.centre.norm();  // l_ij (7), measured instead of computed from poses
      frame_.range_valid[i * m + j] = 1;
      frame_.detections[i * m + j] = MarkerCarriers::detection(fix);
      ++counts_.sightings;
    }
    carriers_->outlines(sightings, fixes_, eye.found);
  }
}

bool CameraSource::started() const {
  for (const Eye& eye : eyes_)
    if (eye.reader) {
      std::lock_guard lock(eye.reader->mutex);
      if (eye.reader->serial == 0) return false;
    }
  return true;
}

CameraCounts CameraSource::counts() const {
  CameraCounts c = counts_;
  for (const Eye& eye : eyes_)
    if (eye.reader) {
      c.stream_breaks += eye.reader->breaks.load();
      c.stream_open_failures += eye.reader->open_failures.load();
    }
  return c;
}

void CameraSource::newest_images(std::vector<CameraImage>& out) {
  for (int i = 0; i < 2; ++i) {
    Eye& eye = eyes_[i];
    if (eye.image_k < 0 || eye.image_k == eye.given_k) continue;
    CameraImage image;
    image.agent = i;
    image.t = static_cast<double>(eye.image_k) * rig_.dt;
    std::vector<unsigned char> bytes;
    const cv::Mat drawn = annotate_camera_image(eye.image, i, eye.image_k, eye.found, rig_.target_bodies.size());
    if (!cv::imencode(".jpg", drawn, bytes, {cv::IMWRITE_JPEG_QUALITY, 80})) continue;
    image.jpeg.assign(bytes.begin(), bytes.end());
    eye.given_k = eye.image_k;
    out.push_back(std::move(image));
  }
}

CameraSource::~CameraSource() {
  for (Eye& eye : eyes_)
    if (eye.reader) eye.reader->stop = true;
  for (Eye& eye : eyes_) {
    if (!eye.reader) continue;
    if (!eye.is_stream) {
      eye.reader->thread.join();  // a read blocked in the driver returns within the V4L2 backend's own timeout
      continue;
    }
    // A stream's reader returns once its read or open times out; give it a moment, then let it finish alone.
    for (int i = 0; i < 50 && !eye.reader->done; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (eye.reader->done) eye.reader->thread.join();
    else eye.reader->thread.detach();
  }
}

void CameraSource::apply(const std::array<Vec3, 2>& commands) {
  for (int i = 0; i < 2; ++i) {
    // Dead reckoning from the commands (stated in docs/sources.md): the vehicle is assumed to fly what it was told.
    const Vec3 u = commands[i].allFinite() ? commands[i] : Vec3::Zero();
    frame_.agents[i] += u;        // x_i(k+1) = x_i(k) + u_i(k) (8)
    frame_.displacements[i] = u;  // w_i(k)
  }
  ++frame_.k;
  frame_.t = static_cast<double>(frame_.k) * rig_.dt;
  captured_ = false;  // taken when the step is read
}

void CameraSource::restart() {
  for (Eye& eye : eyes_) {
    if (eye.is_file && eye.capture.set(cv::CAP_PROP_POS_FRAMES, 0)) eye.next_index = 0;
    eye.undecoded_images = 0;
    eye.probe_after = 0;
    eye.other_dictionary.clear();
  }
  frame_.k = 0;
  frame_.t = 0.0;
  frame_.agents = rig_.agents_start;
  frame_.displacements = {Vec3::Zero(), Vec3::Zero()};
  for (auto& st : step_times_) st.first = -1;
  captured_ = false;
}

std::string CameraSource::describe() const {
  return "cameras: " + eyes_[0].name + ", " + eyes_[1].name + "; " + std::to_string(rig_.target_bodies.size()) +
         " markers of " + rig_.camera.dictionary;
}

nlohmann::json CameraSource::status() const {
  const CameraCounts c = counts();
  nlohmann::json j = {{"frames", c.frames}, {"frames_missing", c.frames_missing}, {"sightings", c.sightings},
                      {"unknown_markers", c.unknown_markers}, {"absurd_poses", c.absurd}};
  if (c.wrong_size) j["wrong_size"] = c.wrong_size;
  if (eyes_[0].is_stream || eyes_[1].is_stream) {
    j["stream_breaks"] = c.stream_breaks;
    j["stream_open_failures"] = c.stream_open_failures;
  }
  // Per agent, the targets its camera had an image of but did not see this step, for the person aiming it.
  const std::size_t m = rig_.target_bodies.size();
  nlohmann::json not_seen = nlohmann::json::array();
  for (std::size_t i = 0; i < 2; ++i) {
    nlohmann::json names = nlohmann::json::array();
    if (!eyes_[i].stalled && frame_.range_valid.size() == 2 * m)
      for (std::size_t t = 0; t < m; ++t)
        if (!frame_.range_valid[i * m + t]) names.push_back(rig_.target_bodies[t]);
    not_seen.push_back(std::move(names));
  }
  j["not_seen"] = std::move(not_seen);
  std::string warning;  // each camera's trouble, both when both have one
  for (const Eye& eye : eyes_) {
    std::string w;
    if (eye.is_stream && !eye.reader->open) w = eye.name + ": no stream (waiting for the sender)";
    else if (eye.wrong_size.area() > 0)
      w = eye.name + " sends " + std::to_string(eye.wrong_size.width) + " x " + std::to_string(eye.wrong_size.height) +
          " images; its intrinsics are for " + std::to_string(eye.calibrated.width) + " x " + std::to_string(eye.calibrated.height);
    else if (eye.stalled) w = eye.name + " delivered no image for the last step";
    else if (!eye.other_dictionary.empty())
      w = eye.name + " sees markers of " + eye.other_dictionary + " and none of " + rig_.camera.dictionary +
          ", the rig's camera.dictionary";
    if (!w.empty()) warning += (warning.empty() ? "" : "; ") + w;
  }
  if (!warning.empty()) j["warning"] = warning;
  return j;
}

}  // namespace encircle
