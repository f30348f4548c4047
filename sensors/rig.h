#pragma once
// Rig files (docs/sources.md): a range source outside the simulator, with what the loop needs to run on it.
// Two types: "pose_stream" (ranges from every body's pose, as in the paper's flight: live UDP JSON lines and/or
// TUM files) and "camera" (ranges to ArUco markers seen by a camera on each agent). Either may send the loop's
// commands out ("commands", read by uplink/). Unknown keys are errors, as in scenario files.
#include "core/gains.h"
#include "core/types.h"
#include "net/udp_address.h"

#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace encircle {

struct PoseFileSpec {
  std::string body;
  std::filesystem::path path;  ///< TUM; relative paths are taken from the rig file's folder
  double time_offset = 0.0;    ///< the file's first pose is at this sender time [s]
};

struct CameraSpec {
  struct Eye {
    std::string video;                ///< a video file (relative to the rig file) ...
    int device = -1;                  ///< ... or a camera device index (>= 0) ...
    std::string stream;               ///< ... or a stream URL OpenCV's FFmpeg reads (udp://, rtsp://, http://, tcp://)
    std::filesystem::path intrinsics; ///< OpenCV YAML with camera_matrix and distortion_coefficients
  };
  std::array<Eye, 2> agents;
  std::string dictionary = "DICT_4X4_50";
  double marker_size = 0.15;          ///< black square's side [m]
  std::vector<std::vector<int>> marker_ids;  ///< per target, the markers on it (one, or a carrier's faces)
  double carrier_size = 0.0;          ///< edge of the cube the markers are on [m]; 0: flat markers, ranged to their centre
  std::string displacements = "commands";  ///< agent displacements: "commands" (x_i += u_i) or "pose_stream"
  double frame_timeout = 1.0;         ///< a camera that delivers nothing this long is reported stalled [s]
  /// Devices and streams: an image is ready this long after it was taken [s] (exposure, encoding, network,
  /// decoding). It tells which step an image shows; the two cameras' images of one step are ranged together.
  double latency = 0.0;
  /// "pose_stream": the pose stream also carries each target's pose, under its name in "targets" (a motion-capture
  /// system watching the group, or the stand-in). It is the truth the run is measured against (range error, AS
  /// error, clearance), never what the loop is given. Empty: no truth.
  std::string truth;
};

struct Rig {
  enum class Type { pose_stream, camera };
  Type type = Type::pose_stream;
  std::string name;
  std::string description;
  double dt = 1.0 / 7.0;              ///< seconds per loop step (the paper's experiment ran at about 7 Hz)
  std::int64_t steps = 0;             ///< 0: until the pose files end, or no end for live input
  std::array<std::string, 2> agent_bodies{"agent1", "agent2"};
  std::vector<std::string> target_bodies;  ///< pose_stream: body names; camera: one entry per marker
  double max_gap = 0.5;               ///< no interpolation across a longer gap between two poses [s]
  double silence_timeout = 1.0;       ///< a step waits at most this long for a silent body, then goes ahead [s]
  std::optional<UdpAddress> listen;   ///< live poses: where they are received
  std::vector<PoseFileSpec> files;    ///< recorded poses
  double range_sigma = 0.0;           ///< Gaussian noise added to each range [m]
  std::uint64_t seed = 1;
  std::array<Vec3, 2> agents_start{Vec3(0, 3, 0.5), Vec3(0, 6, 0.5)};  ///< camera with displacements from commands
  Vec3 center_estimate = Vec3::Zero();
  Gains gains;
  CameraSpec camera;
  nlohmann::json commands;            ///< the "commands" block, null when the commands stay inside
  nlohmann::json document;            ///< the file as read, for log headers
  std::filesystem::path file;
};

constexpr std::uintmax_t kMaxRigBytes = 1u << 20;

/// The host a camera stream URL names ("" for none, as in udp://@:11111, which listens on every address).
std::string stream_host(const std::string& url);

/// Reads and validates a rig file; throws json_read::Error naming the file and the JSON path.
Rig load_rig(const std::filesystem::path& file);
Rig parse_rig(const nlohmann::json& doc, const std::string& origin, const std::filesystem::path& base);

}  // namespace encircle
