// Pose streams (issue 4): the UDP packet format, and resampling one body's poses without extrapolating.
#include "sensors/pose_stream.h"
#include "sensors/tum.h"
#include "test_support.h"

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

}  // namespace
}  // namespace encircle
