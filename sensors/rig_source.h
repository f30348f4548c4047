#pragma once
// A rig (sensors/rig.h) assembled into one range source: its pose stream (live UDP receiver and/or TUM files)
// or its cameras, plus the command output (uplink/) that sends each step's u_1, u_2 to whatever flies the agents.
#include "sensors/camera_source.h"
#include "sensors/pose_stream.h"
#include "sensors/range_source.h"
#include "sensors/rig.h"
#include "uplink/command_sink.h"

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace encircle {

/// Why a rig could not start: a missing file, a port in use, a camera that does not open. what() names it.
class RigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What of `rig` reaches beyond this machine: "listens on 0.0.0.0:9870", "sends commands to 192.168.10.11:8889".
/// Empty when it only listens and sends on loopback. Such a rig starts only when the operator said so on the
/// command line (serve --rig FILE, or --allow-network-rigs): a web page must never make the server transmit.
std::vector<std::string> network_reach(const Rig& rig);

class RigSource final : public RangeSource {
 public:
  /// Opens every input and output the rig names; throws RigError naming the first that fails.
  explicit RigSource(const Rig& rig);
  ~RigSource() override;

  const Frame& frame() const override;
  /// Sends the commands out (when the rig has an output), then advances its inputs.
  void apply(const std::array<Vec3, 2>& commands) override;
  bool ready() const override;
  bool started() const override;
  std::int64_t length() const override { return length_; }
  std::string describe() const override;
  nlohmann::json status() const override;
  void newest_images(std::vector<CameraImage>& out) override {
    if (cameras_) cameras_->newest_images(out);
  }

  /// The UDP port poses are received on (0 when the rig has no live input); useful when the rig asked for port 0.
  unsigned short listen_port() const;
  /// Step 0 again on the same sockets and cameras (a reset in the dashboard).
  void restart();
  const Rig& rig() const { return rig_; }

 private:
  Rig rig_;
  std::unique_ptr<PoseStreamSource> poses_;
  std::unique_ptr<UdpPoseReceiver> receiver_;
  std::unique_ptr<CameraSource> cameras_;
  std::unique_ptr<CommandSink> commands_;
  std::int64_t length_ = -1;
  mutable Frame merged_;  ///< camera rig with agents from a pose stream
};

}  // namespace encircle
