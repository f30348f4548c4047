#include "sensors/rig_source.h"

#include "sensors/tum.h"

namespace encircle {

std::vector<std::string> network_reach(const Rig& rig) {
  std::vector<std::string> out;
  if (rig.listen && !rig.listen->loopback()) out.push_back("listens on " + rig.listen->text());
  if (rig.type == Rig::Type::camera)
    for (const CameraSpec::Eye& eye : rig.camera.agents) {
      if (eye.stream.empty()) continue;
      const std::string host = stream_host(eye.stream);
      if (host.empty()) out.push_back("listens for a camera stream on every address (" + eye.stream + ")");
      else if (host.rfind("127.", 0) != 0 && host != "localhost" && host != "::1")
        out.push_back("reads a camera stream from " + host);
    }
  if (!rig.commands.is_null()) {
    const CommandOutputConfig c = parse_command_output(rig.commands, "commands");
    std::vector<UdpAddress> to;
    if (c.format == CommandOutputConfig::Format::json) to.push_back(c.to);
    else to.assign(c.tellos.begin(), c.tellos.end());
    for (const auto& a : to)
      if (!a.loopback()) out.push_back("sends commands to " + a.text());
  }
  return out;
}

RigSource::RigSource(const Rig& rig) : rig_(rig) {
  const bool needs_poses = rig_.type == Rig::Type::pose_stream || rig_.camera.displacements == "pose_stream";
  if (needs_poses) {
    PoseStreamConfig config;
    config.agents[0] = rig_.agent_bodies[0];
    config.agents[1] = rig_.agent_bodies[1];
    // A camera rig's pose stream carries the agents, and the targets only as the truth (camera.truth).
    const bool targets_in_stream = rig_.type == Rig::Type::pose_stream || !rig_.camera.truth.empty();
    config.targets = targets_in_stream ? rig_.target_bodies : std::vector<std::string>{};
    config.dt = rig_.dt;
    config.max_gap = rig_.max_gap;
    config.silence_timeout = rig_.silence_timeout;
    config.range_sigma = rig_.range_sigma;
    config.seed = rig_.seed;
    poses_ = std::make_unique<PoseStreamSource>(config);
    for (const PoseFileSpec& f : rig_.files) {
      if (rig_.type == Rig::Type::camera && rig_.camera.truth.empty() && f.body != rig_.agent_bodies[0] &&
          f.body != rig_.agent_bodies[1])
        throw RigError("files." + f.body + ": a camera rig's pose files are the agents' own (or the targets' with "
                       "\"camera\": {\"truth\": \"pose_stream\"})");
      try {
        const Trajectory tr = load_tum(f.path);
        poses_->preload(f.body, tr.t, tr.p, f.time_offset);
      } catch (const TrajectoryError& e) {
        throw RigError("files." + f.body + ": " + e.what());
      }
    }
    if (rig_.listen) {
      try {
        receiver_ = std::make_unique<UdpPoseReceiver>(*poses_, rig_.listen->host, rig_.listen->port);
      } catch (const std::runtime_error& e) {
        throw RigError(std::string("listen: ") + e.what());
      }
    } else if (rig_.type == Rig::Type::pose_stream) {
      length_ = poses_->steps_covered();  // recorded poses only: the run ends with the shortest file
      if (length_ <= 0) throw RigError("files: the pose files have no time in common (see time_offset)");
    }
  }
  if (rig_.type == Rig::Type::camera) {
    try {
      cameras_ = std::make_unique<CameraSource>(rig_);
    } catch (const std::runtime_error& e) {
      throw RigError(e.what());
    } catch (const cv::Exception& e) {
      throw RigError("camera: " + e.msg);
    }
    length_ = cameras_->length();
  }
  if (rig_.steps > 0) length_ = length_ < 0 ? rig_.steps : std::min(length_, rig_.steps);
  if (!rig_.commands.is_null()) {
    try {
      commands_ = std::make_unique<CommandSink>(parse_command_output(rig_.commands, "commands"));
    } catch (const std::runtime_error& e) {
      throw RigError(e.what());
    }
  }
}

RigSource::~RigSource() = default;

const Frame& RigSource::frame() const {
  if (!cameras_) return poses_->frame();
  if (!poses_) return cameras_->frame();
  // Ranges from the cameras, where the agents are from their own pose stream (SLAM, mocap).
  merged_ = cameras_->frame();
  const Frame& p = poses_->frame();
  merged_.agents = p.agents;
  merged_.displacements = p.displacements;
  // The truth, when the stream has it (camera.truth); the ranges stay the cameras'.
  merged_.has_truth = p.has_truth;
  merged_.agents_true = p.agents_true;
  merged_.targets_true = p.targets_true;
  merged_.center_true = p.center_true;
  merged_.center_displacement_true = p.center_displacement_true;
  return merged_;
}

void RigSource::apply(const std::array<Vec3, 2>& commands) {
  if (commands_) {
    // Before every body's first pose there is no step yet (agents unknown): nothing to fly.
    const Frame& f = frame();
    if (f.agents[0].allFinite() && f.agents[1].allFinite()) commands_->send({f.k, f.t, rig_.dt, commands});
  }
  if (poses_) poses_->apply(commands);
  if (cameras_) cameras_->apply(commands);
}

bool RigSource::ready() const { return !poses_ || poses_->ready(); }
bool RigSource::started() const {
  return (!poses_ || poses_->start().has_value()) && (!cameras_ || cameras_->started());
}

std::string RigSource::describe() const {
  std::string s = "rig " + rig_.name + ": ";
  if (cameras_) s += cameras_->describe();
  if (poses_) {
    if (cameras_) s += "; agents from a ";
    s += poses_->describe();
    if (receiver_) s += " (udp " + rig_.listen->host + ":" + std::to_string(receiver_->port()) + ")";
    if (!rig_.files.empty()) s += " (" + std::to_string(rig_.files.size()) + " pose files)";
  }
  if (commands_) s += "; " + commands_->describe();
  return s;
}

nlohmann::json RigSource::status() const {
  nlohmann::json j = nlohmann::json::object();
  j["started"] = started();
  if (poses_) {
    const PoseStreamCounts c = poses_->counts();
    j["poses"] = {{"received", c.received}, {"used", c.used}, {"malformed", c.malformed},
                  {"unknown_body", c.unknown_body}, {"duplicate", c.duplicate}, {"out_of_order", c.out_of_order},
                  {"late", c.late}};
    const std::string why = poses_->last_error();
    if (!why.empty()) j["poses"]["last_error"] = why;
    j["poses"]["silent"] = poses_->silent();
  }
  if (cameras_) j["cameras"] = cameras_->status();
  if (commands_) {
    const CommandSinkCounts c = commands_->counts();
    j["commands"] = {{"sent", c.sent}, {"failed", c.failed}, {"not_finite", c.not_finite}};
  }
  return j;
}

void RigSource::restart() {
  if (poses_) poses_->restart();
  if (cameras_) cameras_->restart();
}

unsigned short RigSource::listen_port() const { return receiver_ ? receiver_->port() : 0; }

}  // namespace encircle
