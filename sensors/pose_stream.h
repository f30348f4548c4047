#pragma once
// Pose streams from an external SLAM or motion-capture process (issue 4, docs/sources.md): one JSON line per
// pose, `{"body": "agent1", "t": 12.31, "p": [x, y, z]}`, and per body a time-ordered buffer that is resampled
// onto the loop's clock by interpolation only. Late, duplicated and out-of-order poses are counted, not used.
#include "core/types.h"
#include "sensors/range_source.h"

#include <atomic>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace encircle {

constexpr std::size_t kMaxPoseLineBytes = 1024;  ///< a longer datagram or line is refused unread
constexpr std::size_t kMaxBodyNameBytes = 64;

struct PosePacket {
  std::string body;  ///< [A-Za-z0-9_.-]{1,64}
  double t = 0.0;    ///< seconds on the sender's clock, finite, 0 <= t < 1e10
  Vec3 p = Vec3::Zero();  ///< metres, each |coordinate| <= kMaxMetres
};

/// Parses one line; on failure returns nullopt and says why in `error` (never throws).
std::optional<PosePacket> parse_pose_packet(std::string_view line, std::string& error);

/// One body's recent poses in time order.
class PoseTrack {
 public:
  enum class Added { used, duplicate, out_of_order };
  /// `horizon`: poses older than the newest by more than this are forgotten (bounded memory).
  explicit PoseTrack(double horizon = 10.0, std::size_t max_poses = 100'000) : horizon_(horizon), max_poses_(max_poses) {}

  Added add(double t, const Vec3& p);
  /// Position at `t` by linear interpolation between the poses around it; none outside the poses held, or
  /// across a gap longer than `max_gap` (never extrapolates).
  std::optional<Vec3> at(double t, double max_gap) const;
  std::optional<double> newest() const { return poses_.empty() ? std::nullopt : std::optional(poses_.back().t); }
  std::optional<double> oldest() const { return poses_.empty() ? std::nullopt : std::optional(poses_.front().t); }
  std::size_t size() const { return poses_.size(); }

 private:
  struct Pose { double t; Vec3 p; };
  double horizon_;
  std::size_t max_poses_;
  std::deque<Pose> poses_;
};

struct PoseStreamConfig {
  std::string agents[2] = {"agent1", "agent2"};
  std::vector<std::string> targets{"target1"};
  double dt = 1.0 / 7.0;   ///< loop period on the sender's clock [s] (the paper's experiment ran at about 7 Hz)
  double max_gap = 0.5;    ///< no interpolation across a longer gap between two poses of a body [s]
  /// A body whose newest pose is this far behind the newest of any body is silent: ready() stops waiting for it.
  double silence_timeout = 1.0;
  double range_sigma = 0.0;  ///< Gaussian noise added to each range [m]
  std::uint64_t seed = 1;
};

struct PoseStreamCounts {
  std::uint64_t received = 0;      ///< lines that arrived
  std::uint64_t used = 0;          ///< poses stored (preloaded ones from files included)
  std::uint64_t malformed = 0;     ///< lines refused by the parser (or datagrams over the size limit)
  std::uint64_t unknown_body = 0;  ///< well-formed poses of a body not in the configuration
  std::uint64_t duplicate = 0;     ///< a time already seen for that body
  std::uint64_t out_of_order = 0;  ///< older than that body's newest pose
  std::uint64_t late = 0;          ///< older than a step the loop has already sampled
};

/// Frames from live pose streams: step k samples every body at start + k dt, where start is the first time at
/// which every body has a pose. A body without a pose around that time gives missing ranges (an agent: a frame
/// the loop rejects), never extrapolated or frozen ones. Open loop: the agents fly themselves.
class PoseStreamSource final : public RangeSource {
 public:
  explicit PoseStreamSource(PoseStreamConfig config);

  /// One line from the network or a file. Thread-safe; never throws.
  void ingest(std::string_view line);
  void count_malformed(const std::string& why);

  /// Recorded poses of one body (a TUM file): sender time = time_offset + the file's own time. Throws
  /// std::invalid_argument for a body not in the configuration.
  void preload(const std::string& body, const std::vector<double>& t, const std::vector<Vec3>& p, double time_offset);

  const Frame& frame() const override;  ///< resampled on each call from what has arrived so far
  /// True when every body has a pose at or after this step's time, or is silent (see silence_timeout): the
  /// step can be sampled without waiting longer.
  bool ready() const override;
  /// Starts again at step 0: recorded poses from their beginning, live ones from the next that arrive.
  void restart();
  /// Steps whose time every body's poses already reach (0 before step 0 is known).
  std::int64_t steps_covered() const;
  void apply(const std::array<Vec3, 2>& commands) override;
  std::string describe() const override;

  PoseStreamCounts counts() const;
  std::string last_error() const;        ///< the latest refusal, for a person
  /// Live bodies the loop is going without, for a person setting a rig up: those never heard from (step 0 waits
  /// for them), and those the current step has no pose of that are silence_timeout behind the newest live pose
  /// (their ranges are missing, see ready()). Bodies from files are never listed: a file ends, the run with it.
  std::vector<std::string> silent() const;
  std::optional<double> start() const;   ///< sender time of step 0, once known

 private:
  void sample() const;  // mutex held
  PoseStreamConfig config_;
  mutable std::mutex mutex_;
  std::vector<std::string> names_;       ///< agent1, agent2, then the targets
  std::vector<PoseTrack> tracks_;
  std::vector<bool> preloaded_;          ///< per body: its track is a whole file, kept on restart
  mutable std::optional<double> start_;
  std::int64_t k_ = 0;
  mutable double sampled_until_ = -1.0;  ///< the latest time a frame was sampled at
  mutable Frame frame_;
  std::array<std::optional<Vec3>, 2> previous_agents_;  ///< x_i at step k-1, for w_i
  PoseStreamCounts counts_;
  std::string last_error_;
};

/// Receives pose datagrams on a UDP port (one JSON line each, at most kMaxPoseLineBytes) on its own thread and
/// feeds them to a PoseStreamSource. Stops and joins in the destructor.
class UdpPoseReceiver {
 public:
  /// Binds host:port (port 0: any free one); throws std::runtime_error naming the address when it cannot.
  UdpPoseReceiver(PoseStreamSource& sink, const std::string& host, unsigned short port);
  ~UdpPoseReceiver();
  UdpPoseReceiver(const UdpPoseReceiver&) = delete;
  UdpPoseReceiver& operator=(const UdpPoseReceiver&) = delete;
  unsigned short port() const { return port_; }

 private:
  void run();
  PoseStreamSource& sink_;
  int fd_ = -1;
  unsigned short port_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace encircle
