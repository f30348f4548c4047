// Pose streams (issue 4): the UDP packet format, and resampling one body's poses without extrapolating.
#include "sensors/pose_stream.h"
#include "sensors/tum.h"
#include "test_support.h"
#include "udp_support.h"

#include <thread>

namespace encircle {
namespace {

TEST(PosePacket, ParsesTheDocumentedLine) {
  std::string error;
  const auto p = parse_pose_packet(R"({"body": "agent1", "t": 12.31, "p": [1.5, -2, 0.5]})", error);
  ASSERT_TRUE(p) << error;
  EXPECT_EQ(p->body, "agent1");
  EXPECT_DOUBLE_EQ(p->t, 12.31);
  EXPECT_EIGEN_NEAR(p->p, Vec3(1.5, -2, 0.5), 0.0);
}

TEST(PosePacket, EachBadPacketSaysWhy) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"{not json", "not valid JSON"},
      {"[1, 2, 3]", "a pose must be a JSON object"},
      {R"({"t": 1, "p": [0, 0, 0]})", "missing \"body\""},
      {R"({"body": "", "t": 1, "p": [0, 0, 0]})", "body must be 1-64 characters"},
      {R"({"body": "a b", "t": 1, "p": [0, 0, 0]})", "body must be 1-64 characters"},
      {R"({"body": "agent1", "p": [0, 0, 0]})", "body agent1: \"t\" must be a time"},
      {R"({"body": "agent1", "t": -1, "p": [0, 0, 0]})", "body agent1: \"t\" must be a time"},
      {R"({"body": "agent1", "t": 1, "p": [0, 0]})", "body agent1: \"p\" must be [x, y, z]"},
      {R"({"body": "agent1", "t": 1, "p": [0, 0, 1e300]})", "within 1000 km"},
      {R"({"body": "agent1", "t": 1, "p": [0, "0", 0]})", "three finite numbers"},
      {R"({"body": "agent1", "t": 1, "p": [0, 0, 0], "q": [0, 0, 0, 1]})", "unknown key \"q\""},
      {std::string(2000, ' '), "pose line of 2000 bytes; the limit is 1024"},
  };
  for (const auto& [line, expected] : cases) {
    std::string error;
    EXPECT_FALSE(parse_pose_packet(line, error)) << line;
    EXPECT_NE(error.find(expected), std::string::npos) << line << "\ngot: " << error;
  }
}

TEST(PoseTrack, InterpolatesNeverExtrapolatesAndCountsDisorder) {
  PoseTrack track;
  EXPECT_EQ(track.add(1.0, Vec3(0, 0, 0)), PoseTrack::Added::used);
  EXPECT_EQ(track.add(1.1, Vec3(1, 2, 0)), PoseTrack::Added::used);
  EXPECT_EQ(track.add(1.1, Vec3(9, 9, 9)), PoseTrack::Added::duplicate);
  EXPECT_EQ(track.add(1.05, Vec3(9, 9, 9)), PoseTrack::Added::out_of_order);
  EXPECT_EIGEN_NEAR(*track.at(1.025, 1.0), Vec3(0.25, 0.5, 0), 1e-12);
  EXPECT_EIGEN_NEAR(*track.at(1.1, 1.0), Vec3(1, 2, 0), 0.0);
  EXPECT_FALSE(track.at(1.2, 1.0));   // after the newest pose: no extrapolation
  EXPECT_FALSE(track.at(0.9, 1.0));   // before the oldest
  EXPECT_FALSE(track.at(1.05, 0.05)); // across a gap longer than allowed
  // Bounded: poses older than the horizon are forgotten.
  PoseTrack bounded(1.0, 1000);
  for (int i = 0; i < 10000; ++i) bounded.add(0.01 * i, Vec3::Zero());
  EXPECT_LE(bounded.size(), 102u);
  EXPECT_FALSE(bounded.at(10.0, 1.0));
  EXPECT_TRUE(bounded.at(99.5, 1.0));
}

TEST(PoseTrack, ResamplesARealFlightOntoASlowerLoopExactly) {
  // EuRoC V1_02 at 200 Hz onto a 7 Hz loop, as the paper's experiment: each sample equals the TUM interpolation.
  const Trajectory tr = load_tum(test::source_dir() + "/tests/data/trajectories/V102_groundtruth_tum.txt");
  PoseTrack track(1e9, 1'000'000);
  for (std::size_t i = 0; i < tr.t.size(); ++i) track.add(tr.t[i], tr.p[i]);
  double worst = 0.0;
  int samples = 0;
  for (double t = 0.0; t <= tr.duration(); t += 1.0 / 7.0, ++samples)
    worst = std::max(worst, (*track.at(t, 0.1) - *tr.at(t, 0.1)).norm());
  EXPECT_GT(samples, 500);
  EXPECT_LT(worst, 1e-9);
}

/// Sends datagrams to 127.0.0.1:port.
std::string pose_line(const std::string& body, double t, const Vec3& p) {
  char buf[160];
  std::snprintf(buf, sizeof buf, R"({"body": "%s", "t": %.6f, "p": [%.17g, %.17g, %.17g]})", body.c_str(), t, p.x(),
                p.y(), p.z());
  return buf;
}

TEST(PoseStreamSource, ALiveUdpStreamWithDropsReorderingAndJunkGivesExactRanges) {
  // Three bodies moving linearly (so interpolation is exact) at 100 Hz for 3 s of sender time, sampled at 7 Hz.
  auto agent1 = [](double t) { return Vec3(0.5 * t, 3.0, 0.5); };
  auto agent2 = [](double t) { return Vec3(-0.2 * t, -3.0, 0.5 + 0.1 * t); };
  auto target = [](double t) { return Vec3(2.0 + 0.1 * t, 0.3 * t, 0.5); };
  PoseStreamConfig config;
  config.dt = 1.0 / 7.0;
  config.max_gap = 0.05;  // two missing poses in a row (30 ms) are bridged, not more
  PoseStreamSource source(config);
  UdpPoseReceiver receiver(source, "127.0.0.1", 0);
  test::LoopbackUdp udp;
  std::vector<std::string> datagrams;
  for (int n = 0; n <= 300; ++n) {
    const double t = 10.0 + 0.01 * n;
    datagrams.push_back(pose_line("agent1", t, agent1(t)));
    datagrams.push_back(pose_line("agent2", t, agent2(t)));
    if (n % 7 != 3) datagrams.push_back(pose_line("target1", t, target(t)));  // dropped: every 7th target pose
  }
  // Reordered: ten pairs of neighbouring agent-1 poses swapped (the older arrives second: out of order).
  int swapped = 0;
  for (std::size_t i = 30; i + 3 < datagrams.size() && swapped < 10; i += 60, ++swapped) std::swap(datagrams[i], datagrams[i + 3]);
  datagrams.insert(datagrams.begin() + 100, datagrams[99]);            // a duplicate
  datagrams.insert(datagrams.begin() + 50, "{\"body\": \"agent1\", \"t\": oops}");  // malformed
  datagrams.insert(datagrams.begin() + 60, pose_line("drone7", 10.5, Vec3::Zero()));   // unknown body
  datagrams.insert(datagrams.begin() + 70, std::string(3000, 'x'));                       // oversize datagram
  for (std::size_t i = 0; i < datagrams.size(); ++i) {
    udp.send_to(receiver.port(), datagrams[i]);
    if (i % 50 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));  // loopback buffers are finite
  }
  for (int i = 0; i < 200 && source.counts().received < datagrams.size(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  const PoseStreamCounts c = source.counts();
  EXPECT_EQ(c.received, datagrams.size());
  EXPECT_EQ(c.malformed, 2u);
  EXPECT_EQ(c.unknown_body, 1u);
  EXPECT_EQ(c.duplicate, 1u);
  EXPECT_EQ(c.out_of_order, 10u);
  ASSERT_TRUE(source.start());
  EXPECT_DOUBLE_EQ(*source.start(), 10.0);

  double worst = 0.0;
  int measured = 0, missing = 0;
  for (int k = 0; 10.0 + k * config.dt <= 13.0; ++k) {
    const Frame& f = source.frame();
    const double t = 10.0 + k * config.dt;
    ASSERT_EQ(f.k, k);
    if (!f.agents[0].allFinite()) {
      ++missing;  // an agent pose out of order was dropped: a gap the interpolation does not bridge
    } else {
      for (int i = 0; i < 2; ++i) {
        if (!f.range_valid[i]) {
          ++missing;
          continue;
        }
        const Vec3 x = i == 0 ? agent1(t) : agent2(t);
        worst = std::max(worst, std::fabs(f.ranges[i] - (x - target(t)).norm()));
        ++measured;
      }
      if (k > 0) {
        EXPECT_EIGEN_NEAR(f.displacements[0], agent1(t) - agent1(t - config.dt), 1e-9);
      }
    }
    source.apply({Vec3::Zero(), Vec3::Zero()});
  }
  std::printf("udp stream: %llu datagrams, %d ranges measured, %d missing, worst range error %.2e m\n",
              static_cast<unsigned long long>(c.received), measured, missing, worst);
  EXPECT_GT(measured, 30);
  EXPECT_LT(worst, 1e-9);
  // After the stream ends the bodies go silent: ranges are missing, not frozen at the last value.
  for (int k = 0; k < 5; ++k) source.apply({Vec3::Zero(), Vec3::Zero()});
  const Frame& after = source.frame();
  EXPECT_FALSE(after.agents[0].allFinite());
  EXPECT_EQ(after.range_valid[0], 0);
}

TEST(PoseStreamSource, NamesTheBodiesItIsGoingWithout) {
  PoseStreamConfig config;
  config.targets = {"target1", "target2"};
  config.dt = 0.1;
  config.silence_timeout = 0.5;
  PoseStreamSource source(config);
  auto pose = [&](const char* body, double t) {
    source.ingest(std::string("{\"body\": \"") + body + "\", \"t\": " + std::to_string(t) + ", \"p\": [0, 1, 0]}");
  };
  using Names = std::vector<std::string>;
  EXPECT_EQ(source.silent(), (Names{"agent1", "agent2", "target1", "target2"}));
  pose("agent1", 1.0);
  pose("target2", 1.0);
  EXPECT_EQ(source.silent(), (Names{"agent2", "target1"}));  // never heard from: no step 0 yet
  EXPECT_FALSE(source.start());
  pose("agent2", 1.0);
  pose("target1", 1.0);
  EXPECT_TRUE(source.silent().empty());
  ASSERT_TRUE(source.start());
  // target1 stops at 1.2 while the others go on to 3.0; the loop steps along at 0.1 s.
  for (int n = 1; n <= 20; ++n) {
    const double t = 1.0 + 0.1 * n;
    for (const char* body : {"agent1", "agent2", "target2"}) pose(body, t);
    if (t <= 1.2 + 1e-9) pose("target1", t);
  }
  for (int k = 1; k <= 12; ++k) {
    source.apply({Vec3::Zero(), Vec3::Zero()});
    const double step_time = 1.0 + 0.1 * k;
    // Listed once this step has no pose of it (after 1.2 s) and the others are 0.5 s ahead of it (always here).
    EXPECT_EQ(source.silent(), step_time > 1.2 + 1e-9 ? Names{"target1"} : Names{}) << "step " << k;
  }
  // Bodies from files are never listed, however far apart their files end.
  PoseStreamSource files(config);
  files.preload("agent1", {0, 10}, {Vec3::Zero(), Vec3::Zero()}, 0);
  files.preload("agent2", {0, 10}, {Vec3::Zero(), Vec3::Zero()}, 0);
  files.preload("target1", {0, 2}, {Vec3::Zero(), Vec3::Zero()}, 0);
  files.preload("target2", {0, 2}, {Vec3::Zero(), Vec3::Zero()}, 0);
  for (int k = 0; k < 30; ++k) files.apply({Vec3::Zero(), Vec3::Zero()});
  EXPECT_TRUE(files.silent().empty());
}

TEST(UdpPoseReceiver, AnAddressInUseIsNamed) {
  PoseStreamSource source(PoseStreamConfig{});
  UdpPoseReceiver first(source, "127.0.0.1", 0);
  try {
    UdpPoseReceiver second(source, "127.0.0.1", first.port());
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot listen for poses on udp 127.0.0.1:" + std::to_string(first.port())),
              std::string::npos) << e.what();
  }
  EXPECT_THROW(UdpPoseReceiver(source, "not-an-address", 0), std::runtime_error);
}

}  // namespace
}  // namespace encircle
