// Marker detection and ranging (issue 4's target: at least 60 frames per second at 640x480 on one core), from a
// video file: each iteration decodes the next image and ranges the markers in it. Baseline in the same run:
// decoding alone, so that the detector's own share is the difference.
#include "../tests/marker_render.h"
#include "core/closed_loop.h"
#include "sensors/camera_source.h"
#include "sensors/simulator.h"

#include <benchmark/benchmark.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <filesystem>
#include <unistd.h>

namespace {

const cv::Mat kCamera = encircle::test::pinhole();

/// 120 frames of two markers moving between 1 and 5 m, MJPG, written once per process.
const std::string& video() {
  static const std::string path = [] {
    const auto p = std::filesystem::temp_directory_path() / ("encircle_camera_bench_" + std::to_string(::getpid()) + ".avi");
    cv::VideoWriter w(p.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30.0, cv::Size(640, 480), false);
    for (int f = 0; f < 120; ++f) {
      const double d = 1.0 + 4.0 * f / 119.0;
      w.write(encircle::test::render_markers({{3, encircle::Vec3(-0.3, 0, d), 0.2, 0}, {7, encircle::Vec3(0.4, 0.1, 6.0 - d), -0.2, 0.1}},
                                             0.3, kCamera, 640, 480, 0.8, 4.0, static_cast<unsigned>(f + 1)));
    }
    return p.string();
  }();
  return path;
}

/// The video's next image, from its first again after the last.
void next_image(cv::VideoCapture& capture, cv::Mat& image) {
  if (capture.read(image)) return;
  capture.set(cv::CAP_PROP_POS_FRAMES, 0);
  capture.read(image);
}

void DecodeOnly(benchmark::State& state) {
  cv::setNumThreads(1);
  cv::VideoCapture capture(video());
  cv::Mat image;
  for (auto _ : state) {
    next_image(capture, image);
    benchmark::DoNotOptimize(image.data);
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(DecodeOnly)->Unit(benchmark::kMillisecond)->UseRealTime();

void DecodeDetectAndRange(benchmark::State& state) {
  cv::setNumThreads(1);  // "on one core"
  cv::VideoCapture capture(video());
  encircle::MarkerRanger ranger(cv::aruco::DICT_4X4_50, 0.3, {kCamera, cv::Mat::zeros(1, 5, CV_64F), cv::Size()});
  cv::Mat image;
  std::size_t seen = 0;
  for (auto _ : state) {
    next_image(capture, image);
    seen += ranger.measure(image).size();
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["markers_per_frame"] = static_cast<double>(seen) / static_cast<double>(state.iterations());
}
BENCHMARK(DecodeDetectAndRange)->Unit(benchmark::kMillisecond)->UseRealTime();

/// A rig that names the wrong dictionary looks for the markers among the other families (CameraSource, at most
/// once per 50 steps): the cost of one such look, decoding included, against DecodeDetectAndRange.
void DecodeAndLookForAnotherDictionary(benchmark::State& state) {
  cv::setNumThreads(1);
  cv::VideoCapture capture(video());
  const encircle::MarkerRanger ranger(cv::aruco::DICT_5X5_50, 0.3, {kCamera, cv::Mat::zeros(1, 5, CV_64F), cv::Size()});
  cv::Mat image;
  std::size_t named = 0;
  for (auto _ : state) {
    next_image(capture, image);
    named += !ranger.other_dictionary(image).empty();
  }
  state.counters["named_share"] = static_cast<double>(named) / static_cast<double>(state.iterations());
}
BENCHMARK(DecodeAndLookForAnotherDictionary)->Unit(benchmark::kMillisecond)->UseRealTime();

/// The dearest look: squares that are no marker of any family (plain black squares on white cards), so that all
/// eight families are tried.
void LookForAnotherDictionaryAmongPlainSquares(benchmark::State& state) {
  cv::setNumThreads(1);
  const encircle::MarkerRanger ranger(cv::aruco::DICT_5X5_50, 0.3, {kCamera, cv::Mat::zeros(1, 5, CV_64F), cv::Size()});
  cv::Mat image(480, 640, CV_8UC1, cv::Scalar(110));
  for (int c = 0; c < 3; ++c) {
    const cv::Point at(60 + 200 * c, 160);
    cv::rectangle(image, cv::Rect(at, cv::Size(150, 150)), cv::Scalar(235), cv::FILLED);
    cv::rectangle(image, cv::Rect(at + cv::Point(25, 25), cv::Size(100, 100)), cv::Scalar(20), cv::FILLED);
  }
  std::size_t named = 0;
  for (auto _ : state) named += !ranger.other_dictionary(image).empty();
  state.counters["named_share"] = static_cast<double>(named) / static_cast<double>(state.iterations());
}
BENCHMARK(LookForAnotherDictionaryAmongPlainSquares)->Unit(benchmark::kMillisecond)->UseRealTime();

/// What MarkerRanger did before its corners came from the edges: cv::aruco's own sub-pixel corner step.
void DecodeDetectAndRangeWithArucoSubpix(benchmark::State& state) {
  cv::setNumThreads(1);
  cv::VideoCapture capture(video());
  const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  auto parameters = cv::aruco::DetectorParameters::create();
  parameters->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  const cv::Mat no_distortion = cv::Mat::zeros(1, 5, CV_64F);
  cv::Mat image, gray;
  std::size_t seen = 0;
  for (auto _ : state) {
    next_image(capture, image);
    if (image.channels() == 1) gray = image;
    else cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    std::vector<cv::Vec3d> rvecs, tvecs;
    cv::aruco::detectMarkers(gray, dictionary, corners, ids, parameters);
    if (!ids.empty()) cv::aruco::estimatePoseSingleMarkers(corners, 0.3f, kCamera, no_distortion, rvecs, tvecs);
    seen += ids.size();
  }
  state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["markers_per_frame"] = static_cast<double>(seen) / static_cast<double>(state.iterations());
}
BENCHMARK(DecodeDetectAndRangeWithArucoSubpix)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  std::filesystem::remove(video());
  return 0;
}

// ---- The simulated camera in the loop (issue 16): render + detect + range per agent per step, against detection
// alone on the same rendered views. Target: the headless camera loop at 10 steps per second or more on one core.

namespace camera_loop {

encircle::Scenario paper_camera() {
  return encircle::load_scenario(std::string(ENCIRCLE_SOURCE_DIR) + "/scenarios/paper-camera.json");
}

/// The views of the first 60 steps of the paper-camera run, both agents: the same images the loop ranged.
const std::vector<cv::Mat>& views() {
  static const std::vector<cv::Mat> images = [] {
    std::vector<cv::Mat> out;
    const encircle::Scenario s = paper_camera();
    encircle::Simulator sim(s);
    encircle::ClosedLoop closed(s.gains, {s.center_estimate, s.target_weights()});
    for (int k = 0; k < 60; ++k) {
      closed.step(sim);
      for (int i = 0; i < 2; ++i) out.push_back(sim.camera()->image(i).clone());
    }
    return out;
  }();
  return images;
}

}  // namespace camera_loop

void CameraLoopStep(benchmark::State& state) {
  cv::setNumThreads(1);
  const encircle::Scenario s = camera_loop::paper_camera();
  auto sim = std::make_unique<encircle::Simulator>(s);
  auto closed = std::make_unique<encircle::ClosedLoop>(s.gains, encircle::LoopSetup{s.center_estimate, s.target_weights()});
  std::int64_t k = 0;
  for (auto _ : state) {
    if (++k == s.steps) {  // start the run again, so every iteration is a step of the paper-camera run
      state.PauseTiming();
      sim = std::make_unique<encircle::Simulator>(s);
      closed = std::make_unique<encircle::ClosedLoop>(s.gains, encircle::LoopSetup{s.center_estimate, s.target_weights()});
      k = 0;
      state.ResumeTiming();
    }
    closed->step(*sim);
  }
  state.counters["steps_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(CameraLoopStep)->Unit(benchmark::kMillisecond)->UseRealTime();

void DetectOnlyOnTheLoopsViews(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto& images = camera_loop::views();
  const encircle::CameraSensorSpec spec;
  encircle::MarkerRanger ranger(*encircle::aruco_dictionary(spec.dictionary), spec.marker_size,
                                {encircle::render::pinhole(spec.width, spec.height, spec.fov_deg), cv::Mat::zeros(1, 5, CV_64F), cv::Size()});
  std::size_t i = 0, seen = 0;
  for (auto _ : state) {
    seen += ranger.measure(images[i]).size();
    i = (i + 1) % images.size();
  }
  state.counters["images_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["markers_per_image"] = static_cast<double>(seen) / static_cast<double>(state.iterations());
}
BENCHMARK(DetectOnlyOnTheLoopsViews)->Unit(benchmark::kMillisecond)->UseRealTime();
