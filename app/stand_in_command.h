#pragma once
#include <string>
#include <vector>

namespace encircle {

/// `encircle stand-in`: a simulated world on the far side of UDP, standing in for a motion-capture system and
/// the drones' flight stack, so that a pose-stream rig can be run closed loop without hardware.
int stand_in_command(const std::vector<std::string>& args);

/// The GStreamer pipeline (for cv::VideoWriter with cv::CAP_GSTREAMER) that sends grey images as a Tello sends its
/// camera: H.264 byte stream in 1460-byte UDP datagrams to host:port. OpenCV's FFmpeg writer does not write to
/// udp:// (docs/sources.md), so GStreamer encodes: zero-latency x264, a key frame at least every 10 images, and the
/// parameter sets before each one (config-interval=-1), so that a reader that starts late, or loses datagrams,
/// decodes again within a second.
std::string tello_h264_pipeline(const std::string& host, int port);

}  // namespace encircle
