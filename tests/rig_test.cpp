// Rigs (issue 4): ranges from recorded and live pose streams and from cameras, and the commands going out.
#include "app/stand_in_command.h"
#include "marker_render.h"
#include "replay/log_reader.h"
#include "json/json_read.h"
#include "sensors/marker_edges.h"
#include "sensors/tum.h"
#include "sensors/rig_source.h"
#include "simulation_support.h"
#include "udp_support.h"

#include <opencv2/videoio.hpp>


#include <fstream>
#include <functional>
#include <thread>

namespace encircle {
namespace {

using nlohmann::json;

Rig rig_from(const json& doc, const std::filesystem::path& base = ".") { return parse_rig(doc, "test rig", base); }

TEST(RecordedPoses, TwoRatesOntoASevenHertzLoopGiveTheInterpolatedDistancesExactly) {
  // The shipped rig: agent 1 on TUM fr1/xyz (100 Hz), agent 2 and the target on EuRoC V1_02 (200 Hz).
  const Rig rig = load_rig(test::source_dir() + "/rigs/recorded-poses.json");
  RigSource source(rig);
  const std::string data = test::source_dir() + "/scenarios/data/trajectories/";
  const Trajectory fr1 = load_tum(data + "freiburg1_xyz-groundtruth.txt");
  const Trajectory v102 = load_tum(data + "V102_groundtruth_tum.txt");
  // The shortest stream (fr1, 30 s) ends the run; step 0 is at sender time 0, where every file has a pose.
  EXPECT_EQ(source.length(), static_cast<std::int64_t>(std::floor(fr1.duration() / rig.dt + 1e-9)) + 1);
  double worst = 0.0;
  int measured = 0;
  for (std::int64_t k = 0; k < source.length(); ++k) {
    const Frame& f = source.frame();
    ASSERT_EQ(f.k, k);
    const double t = k * rig.dt;
    const auto a1 = fr1.at(t, rig.max_gap), a2 = v102.at(t + 20.0, rig.max_gap), s = v102.at(t, rig.max_gap);
    ASSERT_TRUE(a1 && a2 && s) << "k " << k;
    ASSERT_TRUE(f.range_valid[0] && f.range_valid[1]) << "k " << k;
    worst = std::max({worst, std::fabs(f.ranges[0] - (*a1 - *s).norm()), std::fabs(f.ranges[1] - (*a2 - *s).norm())});
    EXPECT_TRUE(f.has_truth);
    EXPECT_EIGEN_NEAR(f.center_true, *s, 1e-12);
    if (k > 0) {
      EXPECT_EIGEN_NEAR(f.displacements[0], *a1 - *fr1.at(t - rig.dt, rig.max_gap), 1e-9);  // w_1 (7)
    }
    measured += 2;
    source.apply({Vec3::Zero(), Vec3::Zero()});
  }
  std::printf("recorded poses: %lld steps at 7 Hz from 100 Hz and 200 Hz files, %d ranges, worst error %.2e m\n",
              static_cast<long long>(source.length()), measured, worst);
  EXPECT_GT(measured, 400);
  EXPECT_LT(worst, 1e-9);
}

TEST(RecordedPoses, RangeNoiseIsSeededAndTheSameOnEachLook) {
  json doc = load_rig(test::source_dir() + "/rigs/recorded-poses.json").document;
  doc["range_sigma"] = 0.05;
  const Rig noisy = rig_from(doc, test::source_dir() + "/rigs");
  RigSource a(noisy), b(noisy), clean(load_rig(test::source_dir() + "/rigs/recorded-poses.json"));
  double sum2 = 0.0;
  int n = 0;
  for (int k = 0; k < 200; ++k) {
    const double first = a.frame().ranges[0];
    EXPECT_EQ(a.frame().ranges[0], first);   // looked at twice in one step: the same draw
    EXPECT_EQ(b.frame().ranges[0], first);   // same seed: the same run
    const double e = first - clean.frame().ranges[0];
    sum2 += e * e;
    ++n;
    for (RigSource* s : {&a, &b, &clean}) s->apply({Vec3::Zero(), Vec3::Zero()});
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.05, 0.01);
}

TEST(Rigs, EachMistakeInARigFileIsNamed) {
  const json good = {{"type", "pose_stream"}, {"targets", {"target1"}}, {"listen", "127.0.0.1:0"}};
  const std::vector<std::pair<std::function<void(json&)>, std::string>> cases = {
      {[](json& j) { j["type"] = "radar"; }, "type: \"radar\" is not a rig type"},
      {[](json& j) { j["colour"] = 1; }, "colour: unknown key"},
      {[](json& j) { j.erase("targets"); }, "missing required key \"targets\""},
      {[](json& j) { j["targets"] = {"a b"}; }, "targets[0]: a body name is 1-64"},
      {[](json& j) { j["targets"] = {"agent1"}; }, "targets[0]: body \"agent1\" is named twice"},
      {[](json& j) { j["listen"] = "localhost:9870"; }, "listen: \"localhost\" is not an IPv4 address"},
      {[](json& j) { j["listen"] = "127.0.0.1:70000"; }, "is not a port"},
      {[](json& j) { j.erase("listen"); }, "this rig has neither"},
      {[](json& j) { j["files"] = {{"drone9", {{"path", "x.tum"}}}}; }, "files.drone9: \"drone9\" is not one of"},
      {[](json& j) { j["files"] = {{"agent1", {{"path", "x.tum"}, {"format", "csv"}}}}; }, "only pose file format"},
      {[](json& j) { j["dt"] = 0; }, "dt: "},
      {[](json& j) { j["gains"] = {{"beta", "x"}}; }, "gains.beta: expected a number"},
      {[](json& j) { j["camera"] = json::object(); }, "camera: belongs to a rig of \"type\": \"camera\""},
  };
  for (const auto& [mutate, expected] : cases) {
    json doc = good;
    mutate(doc);
    try {
      rig_from(doc);
      ADD_FAILURE() << doc.dump() << " was accepted";
    } catch (const json_read::Error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << doc.dump() << "\ngot: " << e.what();
    }
  }
  // Problems that show only when the rig starts: a missing pose file, a port in use, a bad command output.
  auto start_error = [](const json& doc) {
    try {
      RigSource s(rig_from(doc));
      return std::string("started");
    } catch (const RigError& e) {
      return std::string(e.what());
    }
  };
  json missing = {{"type", "pose_stream"}, {"targets", {"t"}}, {"files", {{"t", {{"path", "/nonexistent/t.tum"}}}}}};
  EXPECT_NE(start_error(missing).find("files.t: "), std::string::npos) << start_error(missing);
  RigSource first(rig_from(good));
  json taken = good;
  taken["listen"] = "127.0.0.1:" + std::to_string(first.listen_port());
  EXPECT_NE(start_error(taken).find("listen: cannot listen for poses on udp 127.0.0.1:"), std::string::npos);
  json bad_out = good;
  bad_out["commands"] = {{"format", "mavlink"}};
  EXPECT_NE(start_error(bad_out).find("commands.format: \"mavlink\" is not a command format"), std::string::npos)
      << start_error(bad_out);
  bad_out["commands"] = {{"format", "tello"}, {"tellos", {"127.0.0.1:8889"}}};
  EXPECT_NE(start_error(bad_out).find("commands.tellos: expected 2..2 entries"), std::string::npos) << start_error(bad_out);
}

TEST(CommandOutput, JsonLinesCarryStepTimeAndBothCommands) {
  test::LoopbackUdp flight_stack;
  CommandSink sink(parse_command_output({{"format", "json"}, {"to", "127.0.0.1:" + std::to_string(flight_stack.port())}}, "commands"));
  sink.send({12, 1.2, 0.1, {Vec3(0.01, -0.02, 0), Vec3(0.5, 0.25, -0.125)}});
  sink.send({13, 1.3, 0.1, {Vec3(NAN, 0, 0), Vec3::Zero()}});
  const json first = json::parse(flight_stack.receive());
  EXPECT_EQ(first["k"], 12);
  EXPECT_DOUBLE_EQ(first["t"].get<double>(), 1.2);
  EXPECT_DOUBLE_EQ(first["dt"].get<double>(), 0.1);
  EXPECT_EQ(first["u1"], json({0.01, -0.02, 0}));
  EXPECT_EQ(first["u2"], json({0.5, 0.25, -0.125}));
  const json second = json::parse(flight_stack.receive());
  EXPECT_EQ(second["u1"], json({0, 0, 0}));  // a command that is not finite goes out as "stay"
  EXPECT_EQ(sink.counts().sent, 2u);
  EXPECT_EQ(sink.counts().not_finite, 1u);
}

TEST(CommandOutput, TelloGetsSdkModeThenScaledClampedRcCommands) {
  // Two fake Tellos on loopback, each answering nothing (the sink must not wait for "ok").
  test::LoopbackUdp tello1, tello2;
  json config = {{"format", "tello"},
                 {"tellos", {"127.0.0.1:" + std::to_string(tello1.port()), "127.0.0.1:" + std::to_string(tello2.port())}},
                 {"rc_per_mps", 100},
                 {"max_rc", 40}};
  CommandSink sink(parse_command_output(config, "commands"));
  EXPECT_EQ(tello1.receive(), "command");
  EXPECT_EQ(tello2.receive(), "command");
  // dt 0.1 s: u_1 = (0.02, 0.01, -0.005) m is 0.2 m/s forward, 0.1 m/s left, 0.05 m/s down.
  sink.send({0, 0.0, 0.1, {Vec3(0.02, 0.01, -0.005), Vec3(1.0, -1.0, 0.5)}});
  EXPECT_EQ(tello1.receive(), "rc -10 20 -5 0");
  EXPECT_EQ(tello2.receive(), "rc 40 40 40 0");  // 10 m/s asked: clamped to max_rc
  sink.send({1, 0.1, 0.1, {Vec3(INFINITY, 0, 0), Vec3::Zero()}});
  EXPECT_EQ(tello1.receive(), "rc 0 0 0 0");
  EXPECT_EQ(tello2.receive(), "rc 0 0 0 0");
  EXPECT_EQ(tello_rc(Vec3(-0.004, 0.006, 0), 100, 50), "rc -1 0 0 0");  // rounding: -0.6 -> -1, 0.4 -> 0, never "-0"
}

TEST(CommandOutput, ARigSendsEachStepsCommandsOut) {
  test::LoopbackUdp flight_stack;
  json doc = load_rig(test::source_dir() + "/rigs/recorded-poses.json").document;
  doc["commands"] = {{"format", "json"}, {"to", "127.0.0.1:" + std::to_string(flight_stack.port())}};
  RigSource source(rig_from(doc, test::source_dir() + "/rigs"));
  ClosedLoop closed(Gains{}, {Vec3(0.5, 1.5, 1.0), {1.0}});
  for (int k = 0; k < 5; ++k) {
    const StepResult& r = closed.step(source);
    const json line = json::parse(flight_stack.receive());
    EXPECT_EQ(line["k"], k);
    EXPECT_NEAR(line["u1"][0].get<double>(), r.commands[0].x(), 1e-9);
    EXPECT_NEAR(line["u2"][2].get<double>(), r.commands[1].z(), 1e-9);
  }
  EXPECT_EQ(source.status()["commands"]["sent"], 5);
}


TEST(RecordedPoses, RunOnARigWritesALogThatReadsBackWithItsRig) {
  const auto dir = test::temp_dir("rig_log");
  const auto log = (dir / "flight.jsonl").string();
  const auto r = test::run("run --rig " + test::source_dir() + "/rigs/recorded-poses.json --out " + log + " --summary");
  ASSERT_EQ(r.code, 0) << r.err;
  const json summary = json::parse(r.out);
  EXPECT_EQ(summary["steps"], 211);
  EXPECT_TRUE(summary["errors_from_truth"]);
  const LogReader reader(log);
  EXPECT_EQ(reader.frame_count(), 211u);
  EXPECT_EQ(reader.header().source["kind"], "rig");
  EXPECT_EQ(reader.header().source["type"], "pose_stream");
  EXPECT_EQ(reader.header().targets, 1u);
  std::filesystem::remove_all(dir);
}

/// Two different UDP ports that were free a moment ago (bound to port 0 together, then closed): for two programs
/// that must agree on ports before either opens them. Another program may take one in between; the caller retries.
std::pair<unsigned short, unsigned short> free_udp_ports() {
  const test::LoopbackUdp a, b;
  return {a.port(), b.port()};
}

TEST(LiveRig, ClosedLoopOverUdpEncirclesExactlyAsTheSimulatorDoes) {
  // encircle stand-in plays motion capture and flight stack for the paper's scenario; encircle run flies it
  // through a live pose-stream rig: poses in, commands out, one UDP round trip per step.
  const auto dir = test::temp_dir("live_loop");
  const std::string scenario = test::source_dir() + "/scenarios/paper.json";
  const Scenario s = load_scenario(scenario);
  const std::string bin = ENCIRCLE_BINARY;
  test::Result r;
  for (int attempt = 0; attempt < 3; ++attempt) {
    const auto [poses, commands] = free_udp_ports();
    json rig = {{"type", "pose_stream"}, {"dt", s.dt}, {"targets", {"target1", "target2", "target3"}},
                {"listen", "127.0.0.1:" + std::to_string(poses)},
                {"commands", {{"format", "json"}, {"to", "127.0.0.1:" + std::to_string(commands)}}},
                {"center_estimate", {0, 0, 0.5}}, {"gains", s.document["gains"]}, {"silence_timeout", 5.0}};
    std::ofstream(dir / "rig.json") << rig.dump();
    r = test::shell(bin + " stand-in --scenario " + scenario + " --poses 127.0.0.1:" + std::to_string(poses) +
                    " --commands 127.0.0.1:" + std::to_string(commands) + " --steps 300 --timeout 60 > " +
                    (dir / "world.json").string() + " & " + bin + " run --rig " + (dir / "rig.json").string() +
                    " --steps 300 --summary; wait");
    if (r.err.find("cannot listen") == std::string::npos) break;  // a port was taken in between: new ones
  }
  ASSERT_EQ(r.code, 0) << r.err;
  const json live = json::parse(r.out);
  const json direct = json::parse(test::run("run --scenario " + scenario + " --steps 300 --summary").out);
  std::ifstream world_file(dir / "world.json");
  const json world = json::parse(world_file);
  std::printf("closed loop over udp: mean AS error %.6f m (simulator %.6f m), least clearance %.3f m, %d poses resent\n",
              live["as_error_mean"].get<double>(), direct["as_error_mean"].get<double>(),
              world["clearance_min"].get<double>(), world["poses_resent"].get<int>());
  EXPECT_EQ(world["steps"], 300);
  EXPECT_EQ(live["measured_steps"], 300);  // every step had every range
  EXPECT_NEAR(live["as_error_mean"].get<double>(), direct["as_error_mean"].get<double>(), 1e-9);
  EXPECT_NEAR(world["clearance_min"].get<double>(), direct["clearance_min"].get<double>(), 1e-9);
  EXPECT_GT(world["clearance_min"].get<double>(), s.gains.b);
  std::filesystem::remove_all(dir);
}

// ---- cameras ----
/// Two consecutive free UDP ports (a camera stand-in streams agent 2 on PORT+1): ports from the kernel's choice,
/// checked by binding both.
unsigned short free_udp_port_pair() {
  for (int attempt = 0; attempt < 50; ++attempt) {
    const test::LoopbackUdp a;
    const unsigned short p = a.port();
    if (p >= 65535) continue;
    const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in next{};
    next.sin_family = AF_INET;
    next.sin_port = htons(static_cast<unsigned short>(p + 1));
    next.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    const bool free = ::bind(fd, reinterpret_cast<sockaddr*>(&next), sizeof next) == 0;
    ::close(fd);
    if (free) return p;
  }
  return 0;
}

TEST(LiveCameraRig, TheStandInsH264StreamsCloseTheLoop) {
  // encircle stand-in renders each agent's view and streams it as H.264 over UDP, as a Tello does; the shipped
  // rig ranges the markers in the two streams, takes the agents' positions from the stand-in's poses and sends
  // the commands back. 200 steps in real time (20 s). The stand-in's target poses are the rig's truth
  // (camera.truth), so the run is measured as a simulated one is.
#if defined(__SANITIZE_ADDRESS__)
  // GStreamer keeps GLib allocations to the end of the process, which LeakSanitizer reports as leaks of the
  // stand-in (checked: a 20-image H.264 writer alone exits with 16 kB "leaked" from g_malloc).
  GTEST_SKIP() << "the stand-in's GStreamer writer is not LeakSanitizer-clean; the plain run has this test";
#endif
  const auto dir = test::temp_dir("camera_loop");
  const std::string scenario = test::source_dir() + "/scenarios/paper-camera.json";
  const std::string bin = ENCIRCLE_BINARY;
  json rig;
  {
    std::ifstream in(test::source_dir() + "/rigs/camera-standin.json");
    rig = json::parse(in);
  }
  rig["camera"]["agents"][0]["intrinsics"] = rig["camera"]["agents"][1]["intrinsics"] =
      test::source_dir() + "/rigs/standin-camera.yaml";
  test::Result r;
  for (int attempt = 0; attempt < 3; ++attempt) {
    const auto [poses, commands] = free_udp_ports();
    const unsigned short cameras = free_udp_port_pair();
    ASSERT_NE(cameras, 0);
    rig["listen"] = "127.0.0.1:" + std::to_string(poses);
    rig["commands"]["to"] = "127.0.0.1:" + std::to_string(commands);
    rig["camera"]["agents"][0]["stream"] = "udp://127.0.0.1:" + std::to_string(cameras);
    rig["camera"]["agents"][1]["stream"] = "udp://127.0.0.1:" + std::to_string(cameras + 1);
    std::ofstream(dir / "rig.json") << rig.dump();
    r = test::shell(bin + " stand-in --scenario " + scenario + " --poses 127.0.0.1:" + std::to_string(poses) +
                    " --commands 127.0.0.1:" + std::to_string(commands) + " --cameras 127.0.0.1:" +
                    std::to_string(cameras) + " --steps 200 --timeout 60 > " + (dir / "world.json").string() + " & " +
                    bin + " run --rig " + (dir / "rig.json").string() + " --steps 200 --summary --out " +
                    (dir / "run.jsonl").string() + "; wait");
    if (r.err.find("cannot listen") == std::string::npos) break;  // a port was taken in between: new ones
  }
  ASSERT_EQ(r.code, 0) << r.err.substr(r.err.size() > 4000 ? r.err.size() - 4000 : 0);
  const json live = json::parse(r.out);
  std::ifstream world_file(dir / "world.json");
  const json world = json::parse(world_file);
  const json& cameras = live["source_status"]["cameras"];
  const double share = cameras["sightings"].get<double>() / (3.0 * std::max(1.0, cameras["frames"].get<double>()));
  const auto number = [&](const char* key) { return live.contains(key) && live[key].is_number() ? live[key].get<double>() : NAN; };
  std::printf("camera loop over H.264: %d images sent, %d ranged, %.0f %% of sightings, %d corrected steps, range "
              "error median %.2f %% (95 %%: %.2f %%), %.0f %% missing, mean AS %.3f m, %.1f steps a second, least "
              "clearance %.3f m, %d stream breaks\n",
              world["camera_images_sent"].get<int>(), cameras["frames"].get<int>(), 100 * share,
              live["measured_steps"].get<int>(), 100 * number("range_error_median"),
              100 * number("range_error_p95"), 100 * number("ranges_missing_share"),
              live["as_error_mean"].get<double>(), live["steps_per_second"].get<double>(),
              world["clearance_min"].get<double>(), cameras["stream_breaks"].get<int>());
  EXPECT_EQ(world["steps"], 200);
  EXPECT_GE(world["camera_images_sent"].get<int>(), 400);  // both cameras, every step, and while waiting
  EXPECT_GT(cameras["frames"].get<int>(), 300);            // the rig decoded and ranged them
  EXPECT_GT(cameras["sightings"].get<int>(), 300);          // of 1200 possible; 72-80 % measured
  EXPECT_GT(live["measured_steps"].get<int>(), 0);
  // Measured against the stand-in's truth, at the step each image shows.
  EXPECT_TRUE(live["errors_from_truth"].get<bool>());
  EXPECT_LT(number("range_error_median"), 0.02);
  // The step rate is printed, not asserted (a timing; docs/performance.md has it): that the streams never stall the
  // loop is the stand-in's 200 steps above, each waiting for its command.
  // The log says how old each step's ranges were: the stream's latency, matched to the agents' positions.
  int aged = 0;
  std::ifstream log(dir / "run.jsonl");
  for (std::string text; std::getline(log, text);) {
    const json line = json::parse(text, nullptr, false);
    if (line.is_object() && line.value("type", "") == "frame" && line.value("range_age", 0) > 0) ++aged;
  }
  EXPECT_GT(aged, 100);
  // The AS error and clearance are printed, not asserted: they depend on how late a loaded machine reads the
  // images. The sightings asserted above failed 2 runs in 6 on 2026-12-21 (64 and 88: the images read a step later
  // than the rig's latency says, and a wrong pairing at the start threw C_hat away), until the loop paired a live
  // camera's ranges with the step that fits the targets (docs/decisions.md, "An age that is a guess"). Measured
  // 2026-12-23, 200 steps, since the guard bounds the targets over the images' age by their displacement seen
  // over as many steps: idle (6 runs) 77-80 % of the sightings, range error median 0.51-0.55 %, mean AS
  // 0.078-0.099 m, 8.1-8.3 steps a second; with four busy loops on the two cores (3 runs) 72-75 %, 1.16-1.25 %,
  // 0.40-1.07 m, 7.0-7.1 steps a second; least clearance 0.95-1.42 m.
  std::filesystem::remove_all(dir);
}

TEST(LiveCameraRig, ASilentOrGarbageStreamIsWaitedForWithoutBlockingAndCounted) {
  const auto dir = test::temp_dir("camera_garbage");
  const unsigned short port = free_udp_port_pair();
  ASSERT_NE(port, 0);
  json rig = {{"type", "camera"}, {"dt", 0.1}, {"targets", {"t1"}},
              {"camera", {{"agents", {{{"stream", "udp://127.0.0.1:" + std::to_string(port)}, {"intrinsics", test::source_dir() + "/rigs/standin-camera.yaml"}},
                                      {{"stream", "udp://127.0.0.1:" + std::to_string(port + 1)}, {"intrinsics", test::source_dir() + "/rigs/standin-camera.yaml"}}}},
                          {"marker_ids", {{0, 1, 2, 3, 4}}}, {"carrier_size", 0.3}, {"marker_size", 0.2},
                          {"dictionary", "DICT_4X4_250"}}}};
  const Rig parsed = parse_rig(rig, "rig.json", dir);
  const auto opened_at = std::chrono::steady_clock::now();
  {
    RigSource source(parsed);
    EXPECT_LT(std::chrono::steady_clock::now() - opened_at, std::chrono::seconds(1));  // never waits for a sender
    EXPECT_FALSE(source.started());
    EXPECT_NE(source.status()["cameras"].value("warning", "").find("waiting for the sender"), std::string::npos)
        << source.status().dump();
    // Garbage on both ports for a second: nothing decodes, nothing crashes, the loop is never held up.
    const test::LoopbackUdp sender;
    cv::RNG rng(3);
    std::string junk(1460, '\0');
    for (int i = 0; i < 200; ++i) {
      for (char& c : junk) c = static_cast<char>(rng.uniform(0, 256));
      if (i % 20 == 0) junk.replace(0, 5, std::string("\0\0\0\1\x67", 5));  // a start code and an SPS type, of nonsense
      sender.send_to(port, junk);
      sender.send_to(static_cast<unsigned short>(port + 1), junk);
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    const auto step_at = std::chrono::steady_clock::now();
    const Frame& f = source.frame();
    EXPECT_LT(std::chrono::steady_clock::now() - step_at, std::chrono::milliseconds(200));
    EXPECT_FALSE(f.range_ok(0, 0));
    EXPECT_FALSE(source.started());
  }
  // Closing does not wait for a reader blocked on the silent stream.
  EXPECT_LT(std::chrono::steady_clock::now() - opened_at, std::chrono::seconds(4));
  std::filesystem::remove_all(dir);
}

TEST(LiveCameraRig, AStreamCutMidRunIsFlaggedAndResumes) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "this test's GStreamer writer is not LeakSanitizer-clean (GLib); the plain run has it";
#endif
  // A Tello-like H.264 stream of a marker cube's face at 2 m, written here; it stops for 3 s and starts again.
  const auto dir = test::temp_dir("camera_cut");
  const unsigned short port = free_udp_port_pair();
  ASSERT_NE(port, 0);
  const std::string yaml = test::source_dir() + "/rigs/standin-camera.yaml";
  json rig = {{"type", "camera"}, {"dt", 0.1}, {"targets", {"t1"}},
              {"camera", {{"agents", {{{"stream", "udp://127.0.0.1:" + std::to_string(port)}, {"intrinsics", yaml}},
                                      {{"stream", "udp://127.0.0.1:" + std::to_string(port + 1)}, {"intrinsics", yaml}}}},
                          {"marker_ids", {3}}, {"marker_size", 0.2}, {"frame_timeout", 0.5}}}};
  RigSource source(parse_rig(rig, "rig.json", dir));
  std::array<cv::VideoWriter, 2> writers;
  for (int i = 0; i < 2; ++i) {
    writers[i].open(tello_h264_pipeline("127.0.0.1", port + i), cv::CAP_GSTREAMER, 0, 10.0, cv::Size(640, 480), false);
    ASSERT_TRUE(writers[i].isOpened()) << "GStreamer's x264enc, h264parse, chopmydata and udpsink (scripts/dev deps)";
  }
  cv::Mat k;
  cv::FileStorage(yaml, cv::FileStorage::READ)["camera_matrix"] >> k;
  const cv::Mat image = test::render_markers({{3, Vec3(0.1, 0, 2.0), 0.2, 0}}, 0.2, k, 640, 480);
  auto stream_for = [&](double seconds, const std::function<bool()>& done) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < until) {
      for (auto& w : writers) w.write(image);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (done && done()) return true;
    }
    return false;
  };
  ASSERT_TRUE(stream_for(10, [&] { return source.started(); })) << source.status().dump();
  int ranged = 0;
  stream_for(3.0, [&] {  // about 1 s; more when the machine is loaded and the decoder drops images
    ranged += source.frame().range_ok(0, 0);
    source.apply({Vec3::Zero(), Vec3::Zero()});
    return ranged > 3;
  });
  EXPECT_GT(ranged, 3);
  // The cut, of both streams: each flagged on the first step after its frame_timeout (which of the two comes
  // first is the readers' timing).
  const auto cut = std::chrono::steady_clock::now();
  std::string warning;
  const auto both_flagged = [&] {
    return warning.find("agent 1's camera") != std::string::npos && warning.find("agent 2's camera") != std::string::npos;
  };
  while (std::chrono::steady_clock::now() - cut < std::chrono::seconds(3)) {
    source.frame();
    warning = source.status()["cameras"].value("warning", "");
    if (both_flagged()) break;
    source.apply({Vec3::Zero(), Vec3::Zero()});
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_LT(std::chrono::steady_clock::now() - cut, std::chrono::seconds(1)) << warning;
  EXPECT_TRUE(both_flagged()) << warning;
  std::this_thread::sleep_for(std::chrono::seconds(3));  // long enough for the reader to give the stream up
  // It resumes: ranges again, the break counted.
  ranged = 0;
  stream_for(15, [&] {
    ranged += source.frame().range_ok(0, 0) && source.frame().range_ok(1, 0);
    source.apply({Vec3::Zero(), Vec3::Zero()});
    return ranged >= 3;
  });
  EXPECT_GE(ranged, 3) << source.status().dump();
  EXPECT_GE(source.status()["cameras"].value("stream_breaks", 0), 1) << source.status().dump();
  std::filesystem::remove_all(dir);
}

TEST(CameraRigFile, StreamsAndCarriersAreCheckedAndNamed) {
  const auto dir = test::temp_dir("camera_streams");
  auto error_for = [&](const std::function<void(json&)>& mutate) {
    json rig = {{"type", "camera"}, {"targets", {"t1", "t2"}},
                {"camera", {{"agents", {{{"stream", "udp://127.0.0.1:11111"}, {"intrinsics", "cam.yaml"}},
                                        {{"stream", "rtsp://127.0.0.1/cam"}, {"intrinsics", "cam.yaml"}}}},
                            {"marker_ids", {{0, 1, 2}, 7}}, {"carrier_size", 0.3}, {"marker_size", 0.2}}}};
    mutate(rig);
    try {
      const Rig r = parse_rig(rig, "rig.json", dir);
      return std::string("parsed, reach: ") + (network_reach(r).empty() ? "" : network_reach(r)[0]);
    } catch (const json_read::Error& e) {
      return std::string(e.what());
    }
  };
  EXPECT_EQ(error_for([](json&) {}), "parsed, reach: ");
  const std::vector<std::pair<std::function<void(json&)>, std::string>> cases = {
      {[](json& j) { j["camera"]["agents"][0]["stream"] = "file:///etc/passwd"; }, "camera.agents[0].stream: \"file:///etc/passwd\" is not a stream URL"},
      {[](json& j) { j["camera"]["agents"][0]["stream"] = "concat:a|b"; }, "is not a stream URL"},
      {[](json& j) { j["camera"]["agents"][0]["stream"] = "udp://" + std::string(2000, 'a'); }, "the limit is 1024"},
      {[](json& j) { j["camera"]["agents"][0]["video"] = "a.avi"; }, "give one of \"video\""},
      {[](json& j) { j["camera"]["marker_ids"] = {{0, 1}, 1}; }, "camera.marker_ids[1]: marker id 1 is used twice"},
      {[](json& j) { j["camera"]["marker_ids"] = {json::array(), 1}; }, "camera.marker_ids[0]: expected 1..6 entries"},
      {[](json& j) { j["camera"]["carrier_size"] = 0.1; }, "camera.carrier_size: a carrier of 0.1 m cannot hold a marker of 0.2 m"},
      {[](json& j) { j["camera"]["latency"] = -1; }, "camera.latency"},
      {[](json& j) { j["camera"]["truth"] = "mocap"; }, "camera.truth: \"mocap\" is not \"pose_stream\""},
      {[](json& j) { j["camera"]["truth"] = "pose_stream"; },
       "camera.truth: the targets' truth comes from the pose stream, so the agents must as well"},
      {[](json& j) {
         j["camera"]["truth"] = j["camera"]["displacements"] = "pose_stream";
         j["listen"] = "127.0.0.1:0";
       }, "parsed, reach: "},
      {[](json& j) { j["camera"]["agents"][1]["stream"] = "rtsp://192.168.10.1/cam"; }, "parsed, reach: reads a camera stream from 192.168.10.1"},
      {[](json& j) { j["camera"]["agents"][0]["stream"] = "udp://@:11111"; }, "parsed, reach: listens for a camera stream on every address"},
  };
  for (const auto& [mutate, expected] : cases) {
    const std::string got = error_for(mutate);
    EXPECT_NE(got.find(expected), std::string::npos) << "expected: " << expected << "\ngot: " << got;
  }
  std::filesystem::remove_all(dir);
}


void write_intrinsics(const std::filesystem::path& file, const cv::Mat& k) {
  cv::FileStorage fs(file.string(), cv::FileStorage::WRITE);
  fs << "image_width" << 640 << "image_height" << 480 << "camera_matrix" << k
     << "distortion_coefficients" << cv::Mat::zeros(1, 5, CV_64F);
}

/// The corners cv::aruco finds of the one marker in `image`, unrefined; empty unless exactly one is found.
std::vector<cv::Point2f> detected_corners(const cv::Mat& image) {
  static const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  auto parameters = cv::aruco::DetectorParameters::create();
  parameters->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(image, dictionary, corners, ids, parameters);
  return ids.size() == 1 ? corners[0] : std::vector<cv::Point2f>{};
}

double worst_distance(const std::vector<cv::Point2f>& found, const std::vector<cv::Point2d>& truth) {
  double worst = 0;
  for (std::size_t c = 0; c < truth.size(); ++c) worst = std::max(worst, cv::norm(cv::Point2d(found[c]) - truth[c]));
  return worst;
}

TEST(MarkerRanger, CornersFromTheEdgesAreWithinATenthOfAPixel) {
  // A 0.2 m marker, tilted, at 2 and 4.5 m (about 60 and 27 px wide), blurred like a camera's image, no noise: the
  // refined corners against the projection of the true ones.
  const cv::Mat k = test::pinhole();
  for (const double d : {2.0, 4.5}) {
    const test::MarkerPlacement m{5, Vec3(0.1 * d, -0.05 * d, d), 0.25, -0.15};
    const cv::Mat image = test::render_markers({m}, 0.2, k, 640, 480, 0.8, 0.0);
    const std::vector<cv::Point2f> detected = detected_corners(image);
    ASSERT_EQ(detected.size(), 4u);
    std::vector<cv::Point2f> refined = detected;
    ASSERT_TRUE(refine_corners_by_edges(image, refined, 6));
    const std::vector<cv::Point2d> truth = test::project(test::marker_corners(m, 0.2), k);
    const double worst_before = worst_distance(detected, truth), worst_after = worst_distance(refined, truth);
    std::printf("marker at %.1f m: worst corner %.3f px as detected, %.3f px from the edges\n", d, worst_before, worst_after);
    EXPECT_LT(worst_after, 0.1) << d << " m";
  }
  // A marker cut by the image border cannot be refined; the corners are left as they were.
  std::vector<cv::Point2f> cut = {{-5, 10}, {30, 10}, {30, 45}, {-5, 45}};
  const std::vector<cv::Point2f> before = cut;
  EXPECT_FALSE(refine_corners_by_edges(cv::Mat(480, 640, CV_8UC1, cv::Scalar(200)), cut, 6));
  EXPECT_EQ(cut, before);
}

TEST(MarkerRanger, ALensThatBendsTheEdgesIsUndoneBeforeTheLinesAreFitted) {
  // A wide-angle lens's barrel distortion (k1 = -0.3, k2 = 0.1) and a 0.2 m marker near the image's corner, where
  // it bends the edges most.
  const cv::Mat k = test::pinhole();
  const cv::Mat lens = (cv::Mat_<double>(1, 5) << -0.3, 0.1, 0, 0, 0);
  const test::MarkerPlacement m{5, Vec3(-1.0, -0.7, 2.5), 0.2, 0.1};
  const cv::Mat image = test::distort(test::render_markers({m}, 0.2, k, 640, 480, 0.8, 0.0), k, lens);
  const std::vector<cv::Point2f> detected = detected_corners(image);
  ASSERT_EQ(detected.size(), 4u);
  const std::vector<cv::Point2d> truth = test::project(test::marker_corners(m, 0.2), k, lens);
  auto worst = [&](const std::vector<cv::Point2f>& c) { return worst_distance(c, truth); };
  std::vector<cv::Point2f> with_lens = detected, as_if_none = detected;
  ASSERT_TRUE(refine_corners_by_edges(image, with_lens, 6, k, lens));
  ASSERT_TRUE(refine_corners_by_edges(image, as_if_none, 6));
  MarkerRanger ranger(cv::aruco::DICT_4X4_50, 0.2, {k, lens, cv::Size()});
  const auto sightings = ranger.measure(image);
  ASSERT_EQ(sightings.size(), 1u);
  const double range_error = std::fabs(sightings[0].range - m.position.norm()) / m.position.norm();
  std::printf("through a lens: worst corner %.3f px with the lens undone, %.3f px with straight lines in the image; "
              "range error %.2f %%\n", worst(with_lens), worst(as_if_none), 100 * range_error);
  EXPECT_LT(worst(with_lens), 0.1);
  EXPECT_LT(worst(with_lens), worst(as_if_none));
  EXPECT_LT(range_error, 0.005);
}

TEST(MarkerRanger, RangesFromRenderedImagesAreWithinOnePercentFromOneToFiveMetres) {
  const cv::Mat k = test::pinhole();
  // A 56 degree camera and a 0.3 m card (A3 paper) or a 0.2 m one: at 5 m the marker is 36 or 24 px wide.
  // Beside it, on the same views, cv::aruco's own sub-pixel corners, which MarkerRanger used before.
  const cv::Mat no_distortion = cv::Mat::zeros(1, 5, CV_64F);
  const auto dictionary = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  auto subpix = cv::aruco::DetectorParameters::create();
  subpix->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  for (const double side : {0.3, 0.2}) {
    MarkerRanger ranger(cv::aruco::DICT_4X4_50, side, {k, no_distortion, cv::Size()});
    double worst = 0.0, sum = 0.0, aruco_worst = 0.0, aruco_sum = 0.0;
    int seen = 0, shown = 0;
    for (double d = 1.0; d <= 5.0 + 1e-9; d += 0.25) {
      for (int variant = 0; variant < 4; ++variant, ++shown) {
        // Off-centre, tilted up to 17 degrees, blurred and noisy: what a drone's camera sees of a card.
        const Vec3 direction = Vec3(0.12 * (variant - 1.5), 0.08 * ((variant % 2) ? 1 : -1), 1.0).normalized();
        const test::MarkerPlacement m{5, d * direction, 0.3 * (variant - 1.5) / 1.5, 0.2 * ((variant % 3) - 1)};
        const cv::Mat image = test::render_markers({m}, side, k, 640, 480, 0.8, 4.0, static_cast<unsigned>(shown + 1));
        const auto sightings = ranger.measure(image);
        ASSERT_EQ(sightings.size(), 1u) << "not seen at " << d << " m, variant " << variant;
        EXPECT_EQ(sightings[0].id, 5);
        const double relative = std::fabs(sightings[0].range - d) / d;
        worst = std::max(worst, relative);
        sum += relative;
        EXPECT_LT(relative, 0.01) << side << " m marker at " << d << " m, variant " << variant << ": " << sightings[0].range;
        ++seen;
        std::vector<std::vector<cv::Point2f>> corners;
        std::vector<int> ids;
        std::vector<cv::Vec3d> rvecs, tvecs;
        cv::aruco::detectMarkers(image, dictionary, corners, ids, subpix);
        ASSERT_EQ(ids.size(), 1u);
        cv::aruco::estimatePoseSingleMarkers(corners, static_cast<float>(side), k, no_distortion, rvecs, tvecs);
        const double aruco_relative = std::fabs(cv::norm(tvecs[0]) - d) / d;
        aruco_worst = std::max(aruco_worst, aruco_relative);
        aruco_sum += aruco_relative;
      }
    }
    std::printf("camera, %.1f m marker: %d rendered views from 1 to 5 m, all seen, range error mean %.2f %%, worst %.2f %% "
                "(cv::aruco's sub-pixel corners: %.2f %%, %.2f %%)\n",
                side, seen, 100 * sum / seen, 100 * worst, 100 * aruco_sum / seen, 100 * aruco_worst);
    EXPECT_LT(worst, aruco_worst);
    EXPECT_LT(sum, aruco_sum);
    // An image without markers gives none.
    EXPECT_TRUE(ranger.measure(test::render_markers({}, side, k)).empty());
  }
}

TEST(CameraSource, AnImageOfAnotherSizeThanCalibratedIsNotRangedAndSaysSo) {
  const auto dir = test::temp_dir("camera_size");
  write_intrinsics(dir / "cam.yaml", test::pinhole());  // 640 x 480
  const cv::Mat k_small = test::pinhole() * 0.5;
  {
    cv::VideoWriter video((dir / "small.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, cv::Size(320, 240), false);
    ASSERT_TRUE(video.isOpened());
    cv::Mat kk = k_small.clone();
    kk.at<double>(2, 2) = 1.0;
    for (int f = 0; f < 10; ++f) video.write(test::render_markers({{3, Vec3(0, 0, 2.0), 0, 0}}, 0.2, kk, 320, 240));
  }
  json doc = {{"type", "camera"}, {"dt", 0.1}, {"targets", {"card3"}}, {"agents_start", {{0, 3, 1}, {0, -3, 1}}},
              {"camera", {{"agents", {{{"video", "small.avi"}, {"intrinsics", "cam.yaml"}}, {{"video", "small.avi"}, {"intrinsics", "cam.yaml"}}}},
                          {"marker_size", 0.2}, {"marker_ids", {3}}}}};
  RigSource source(parse_rig(doc, "rig.json", dir));
  EXPECT_FALSE(source.frame().range_ok(0, 0));
  const json status = source.status()["cameras"];
  EXPECT_EQ(status.value("wrong_size", 0), 2) << status.dump();
  EXPECT_NE(status.value("warning", "").find("sends 320 x 240 images; its intrinsics are for 640 x 480"), std::string::npos)
      << status.dump();
  std::filesystem::remove_all(dir);
}

TEST(CameraSource, MarkersOfAnotherDictionaryAreNamedAfterASecond) {
  // A rig that names DICT_5X5_50 in front of DICT_4X4 markers finds squares and decodes none: after ten such images
  // (a second at 10 Hz) it looks for them among the other families and says what it found, and the loop goes on
  // with the ranges missing.
  const auto dir = test::temp_dir("camera_dictionary");
  const cv::Mat k = test::pinhole();
  write_intrinsics(dir / "cam.yaml", k);
  {
    cv::VideoWriter video((dir / "v.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, cv::Size(640, 480), false);
    ASSERT_TRUE(video.isOpened());
    for (int f = 0; f < 20; ++f)
      video.write(test::render_markers({{3, Vec3(0.1, 0, 2.0), 0.2, 0}}, 0.2, k, 640, 480, 0.8, 3.0, static_cast<unsigned>(f + 1)));
  }
  auto rig_with = [&](const std::string& dictionary) {
    return json{{"type", "camera"}, {"dt", 0.1}, {"targets", {"card3"}},
                {"camera", {{"agents", {{{"video", "v.avi"}, {"intrinsics", "cam.yaml"}}, {{"video", "v.avi"}, {"intrinsics", "cam.yaml"}}}},
                            {"dictionary", dictionary}, {"marker_size", 0.2}, {"marker_ids", {3}}}}};
  };
  RigSource wrong(parse_rig(rig_with("DICT_5X5_50"), "rig.json", dir));
  RigSource right(parse_rig(rig_with("DICT_4X4_50"), "rig.json", dir));
  for (int step = 0; step < 15; ++step) {
    EXPECT_FALSE(wrong.frame().range_ok(0, 0)) << step;
    EXPECT_TRUE(right.frame().range_ok(0, 0)) << step;
    const std::string warning = wrong.status()["cameras"].value("warning", "");
    if (step < 9) {  // the tenth image is the first looked at again
      EXPECT_EQ(warning, "") << step;
    } else {
      EXPECT_NE(warning.find("sees markers of DICT_4X4_1000 (id 3) and none of DICT_5X5_50, the rig's camera.dictionary"),
                std::string::npos) << step << ": " << warning;
      EXPECT_NE(warning.find("agent 2's camera"), std::string::npos) << warning;
    }
    EXPECT_FALSE(right.status()["cameras"].contains("warning")) << step;
    wrong.apply({Vec3::Zero(), Vec3::Zero()});
    right.apply({Vec3::Zero(), Vec3::Zero()});
  }
  std::filesystem::remove_all(dir);
}

TEST(CameraSource, VideoFilesGiveRangesPerStepAndMissingWhereAMarkerIsNotSeen) {
  const auto dir = test::temp_dir("camera_rig");
  const cv::Mat k = test::pinhole();
  write_intrinsics(dir / "cam.yaml", k);
  // Agent 1 sees targets 1 (id 3) and 2 (id 7) throughout; agent 2 sees target 1 for the first half second only,
  // and marker 9, which is nobody's.
  auto d1 = [](int f) { return 2.0 + 0.05 * f; };
  auto d2 = [](int f) { return 3.0 - 0.03 * f; };
  for (int agent = 0; agent < 2; ++agent) {
    cv::VideoWriter video((dir / ("agent" + std::to_string(agent + 1) + ".avi")).string(),
                          cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30.0, cv::Size(640, 480), false);
    ASSERT_TRUE(video.isOpened());
    for (int f = 0; f < 30; ++f) {
      std::vector<test::MarkerPlacement> markers;
      if (agent == 0) {
        markers = {{3, Vec3(-0.4, 0, d1(f)), 0.2, 0}, {7, Vec3(0.5, 0.1, d2(f)), -0.2, 0}};
      } else {
        markers = {{9, Vec3(0.6, 0, 2.5), 0, 0}};
        if (f < 15) markers.push_back({3, Vec3(-0.3, 0, d2(f)), 0, 0.2});
      }
      video.write(test::render_markers(markers, 0.2, k, 640, 480, 0.8, 3.0, static_cast<unsigned>(f + 1)));
    }
  }
  json doc = {{"type", "camera"},
              {"dt", 0.1},
              {"targets", {"card3", "card7"}},
              {"agents_start", {{0, 3, 1}, {0, -3, 1}}},
              {"camera", {{"agents", {{{"video", "agent1.avi"}, {"intrinsics", "cam.yaml"}},
                                      {{"video", "agent2.avi"}, {"intrinsics", "cam.yaml"}}}},
                          {"marker_size", 0.2},
                          {"marker_ids", {3, 7}}}}};
  RigSource source(parse_rig(doc, "camera rig", dir));
  ASSERT_EQ(source.length(), 10);  // 30 frames at 30 fps, one per 0.1 s step
  double worst = 0.0;
  for (int step = 0; step < 10; ++step) {
    const Frame& f = source.frame();
    const int image = 3 * step;  // the frame shown at t = 0.1 step
    ASSERT_TRUE(f.range_valid[0] && f.range_valid[1]) << "step " << step;
    worst = std::max(worst, std::fabs(f.ranges[0] - Vec3(-0.4, 0, d1(image)).norm()) / d1(image));
    worst = std::max(worst, std::fabs(f.ranges[1] - Vec3(0.5, 0.1, d2(image)).norm()) / d2(image));
    EXPECT_EQ(f.range_valid[2], image < 15) << "step " << step;
    EXPECT_EQ(f.range_valid[3], 0);  // agent 2 never sees card 7: missing, not zero
    EXPECT_TRUE(std::isnan(f.ranges[3]));
    EXPECT_EQ(source.status()["cameras"]["not_seen"],
              json({json::array(), image < 15 ? json({"card7"}) : json({"card3", "card7"})})) << "step " << step;
    // Agents dead-reckoned from the commands: x_i(k) = x_i(0) + sum of u_i.
    EXPECT_EIGEN_NEAR(f.agents[0], Vec3(0.01 * step, 3, 1), 1e-12);
    source.apply({Vec3(0.01, 0, 0), Vec3::Zero()});
  }
  const json status = source.status()["cameras"];
  std::printf("camera rig: %s, worst range error %.2f %%\n", status.dump().c_str(), 100 * worst);
  EXPECT_LT(worst, 0.02);
  EXPECT_EQ(status["frames"], 20);
  EXPECT_EQ(status["unknown_markers"], 10);  // marker 9 in each of agent 2's images
  EXPECT_EQ(status["sightings"], 25);
  // Past the end of the videos: no images, missing ranges, counted and shown.
  const Frame& after = source.frame();
  EXPECT_EQ(after.range_valid[0], 0);
  EXPECT_EQ(source.status()["cameras"]["frames_missing"], 2);
  EXPECT_NE(source.status()["cameras"].value("warning", "").find("delivered no image"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(CameraSource, AgentPositionsCanComeFromTheirOwnPoseStream) {
  const auto dir = test::temp_dir("camera_poses");
  const cv::Mat k = test::pinhole();
  write_intrinsics(dir / "cam.yaml", k);
  {
    cv::VideoWriter video((dir / "v.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, cv::Size(640, 480), false);
    for (int f = 0; f < 20; ++f) video.write(test::render_markers({{3, Vec3(0.2, 0, 2.5), 0.2, 0}}, 0.2, k));
  }
  const std::string data = test::source_dir() + "/scenarios/data/trajectories/";
  json doc = {{"type", "camera"},
              {"dt", 0.1},
              {"targets", {"card3"}},
              {"files", {{"agent1", {{"path", data + "V102_groundtruth_tum.txt"}}},
                         {"agent2", {{"path", data + "freiburg1_xyz-groundtruth.txt"}}}}},
              {"camera", {{"agents", {{{"video", "v.avi"}, {"intrinsics", "cam.yaml"}}, {{"video", "v.avi"}, {"intrinsics", "cam.yaml"}}}},
                          {"marker_size", 0.2},
                          {"marker_ids", {3}},
                          {"displacements", "pose_stream"}}}};
  RigSource source(parse_rig(doc, "rig", dir));
  const Trajectory v102 = load_tum(data + "V102_groundtruth_tum.txt");
  for (int step = 0; step < 10; ++step) {
    const Frame& f = source.frame();
    EXPECT_EIGEN_NEAR(f.agents[0], *v102.at(0.1 * step, 0.5), 1e-9);  // where the agent's own poses put it
    ASSERT_TRUE(f.range_valid[0]);
    EXPECT_NEAR(f.ranges[0], Vec3(0.2, 0, 2.5).norm(), 0.02 * 2.5);  // what its camera saw
    source.apply({Vec3(5, 5, 5), Vec3(5, 5, 5)});  // commands do not move pose-stream agents
  }
  json bad = doc;
  bad["files"]["card3"] = {{"path", data + "V102_groundtruth_tum.txt"}};
  try {
    RigSource s(parse_rig(bad, "rig", dir));
    ADD_FAILURE() << "a camera rig took a target's pose file";
  } catch (const RigError& e) {
    EXPECT_NE(std::string(e.what()).find("files.card3: a camera rig's pose files are the agents' own"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(CameraSource, EachCameraProblemIsNamed) {
  const auto dir = test::temp_dir("camera_bad");
  write_intrinsics(dir / "cam.yaml", test::pinhole());
  {
    cv::VideoWriter video((dir / "v.avi").string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30.0, cv::Size(64, 48), false);
    video.write(cv::Mat(48, 64, CV_8UC1, cv::Scalar(0)));
  }
  std::ofstream(dir / "broken.yaml") << "%YAML:1.0\ncamera_matrix: [1, 2\n";
  std::ofstream(dir / "nomatrix.yaml") << "%YAML:1.0\nfoo: 1\n";
  {
    cv::FileStorage fs((dir / "shape.yaml").string(), cv::FileStorage::WRITE);
    fs << "camera_matrix" << cv::Mat::eye(2, 3, CV_64F);
  }
  auto error_for = [&](const std::function<void(json&)>& mutate) {
    json doc = {{"type", "camera"},
                {"targets", {"t1"}},
                {"camera", {{"agents", {{{"video", "v.avi"}, {"intrinsics", "cam.yaml"}}, {{"video", "v.avi"}, {"intrinsics", "cam.yaml"}}}},
                            {"marker_ids", {1}}}}};
    mutate(doc);
    try {
      RigSource s(parse_rig(doc, "rig", dir));
      return std::string("started");
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
  };
  EXPECT_EQ(error_for([](json&) {}), "started");
  const std::vector<std::pair<std::function<void(json&)>, std::string>> cases = {
      {[](json& j) { j["camera"]["agents"][1]["intrinsics"] = "none.yaml"; }, "none.yaml: cannot read the intrinsics file"},
      {[](json& j) { j["camera"]["agents"][1]["intrinsics"] = "broken.yaml"; }, "broken.yaml: not a readable OpenCV YAML file"},
      {[](json& j) { j["camera"]["agents"][1]["intrinsics"] = "nomatrix.yaml"; }, "nomatrix.yaml: missing camera_matrix"},
      {[](json& j) { j["camera"]["agents"][1]["intrinsics"] = "shape.yaml"; }, "camera_matrix is 2 x 3, not 3 x 3"},
      {[](json& j) { j["camera"]["agents"][0]["video"] = "gone.avi"; }, "agent 1's camera ("},
      {[](json& j) { j["camera"]["agents"][0] = {{"device", 63}, {"intrinsics", "cam.yaml"}}; }, "device 63) cannot be opened"},
      {[](json& j) { j["camera"]["dictionary"] = "DICT_9X9"; }, "\"DICT_9X9\" is not an OpenCV ArUco dictionary"},
      {[](json& j) { j["camera"]["marker_ids"] = {60}; }, "60 is not in DICT_4X4_50"},
      {[](json& j) { j["camera"]["marker_ids"] = {1, 2}; }, "camera.marker_ids: expected 1..1 entries"},
      {[](json& j) { j["camera"]["agents"][0].erase("intrinsics"); }, "missing required key \"intrinsics\""},
  };
  for (const auto& [mutate, expected] : cases) {
    const std::string got = error_for(mutate);
    EXPECT_NE(got.find(expected), std::string::npos) << "expected: " << expected << "\ngot: " << got;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace encircle
