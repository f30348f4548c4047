// The Foxglove protocol on the server's port, from C++ (so that ThreadSanitizer sees its threads): the offer and
// its echo, serverInfo and advertise, subscribed topics with time frames, gains set as parameters and seen by a
// dashboard client, clients coming and going while topics are published. The official client's view is
// tests/e2e/foxglove.test.js.
#include "server_support.h"
#include "marker_render.h"
#include "server/foxglove_protocol.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <chrono>
#include <fstream>

#include <cstring>

#include <gtest/gtest.h>

namespace encircle {
namespace {

using namespace test::server;

std::uint32_t u32_at(const std::string& s, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= std::uint32_t(static_cast<unsigned char>(s[at + i])) << (8 * i);
  return v;
}
std::uint64_t u64_at(const std::string& s, std::size_t at) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= std::uint64_t(static_cast<unsigned char>(s[at + i])) << (8 * i);
  return v;
}

/// Reads until a text message satisfies `pred` (binary frames skipped); null after `limit` messages.
json read_text_until(Client& c, const std::function<bool(const json&)>& pred, int limit = 3000) {
  std::string data;
  bool text = false;
  for (int i = 0; i < limit && c.read_raw(data, text); ++i)
    if (text) {
      json m = json::parse(data, nullptr, false);
      if (pred(m)) return m;
    }
  return nullptr;
}

TEST(FoxgloveProtocol, PlaybackRequestsAreReadAndPlaybackStatesWritten) {
  namespace fp = foxglove_protocol;
  // pause at 2x after a seek to 10 s, id "r1": the layout of the SDK's spec (op 3).
  std::string request("\x03\x01", 2);
  const float two = 2.0f;
  std::uint32_t bits = 0;
  std::memcpy(&bits, &two, 4);
  for (int i = 0; i < 4; ++i) request += static_cast<char>(bits >> (8 * i));
  request += '\x01';
  for (int i = 0; i < 8; ++i) request += static_cast<char>(10'000'000'000ull >> (8 * i));
  request += std::string("\x02\x00\x00\x00r1", 6);
  const fp::ClientMessage m = fp::parse_binary(request);
  ASSERT_EQ(m.error, "");
  EXPECT_EQ(m.op, fp::ClientMessage::Op::playback);
  EXPECT_FALSE(m.playback.play);
  EXPECT_EQ(m.playback.speed, 2.0f);
  EXPECT_EQ(m.playback.seek_ns, 10'000'000'000ull);
  EXPECT_EQ(m.id, "r1");

  std::string no_seek = request;
  no_seek[6] = 0;
  EXPECT_FALSE(fp::parse_binary(no_seek).playback.seek_ns.has_value());
  EXPECT_NE(fp::parse_binary(request.substr(0, 18)).error.find("at least 19"), std::string::npos);
  EXPECT_NE(fp::parse_binary(request + "x").error.find("request id of 2 bytes"), std::string::npos);
  std::string bad_command = request;
  bad_command[1] = 7;
  EXPECT_NE(fp::parse_binary(bad_command).error.find("command 7"), std::string::npos);
  std::string zero_speed = request;
  for (int i = 2; i < 6; ++i) zero_speed[i] = 0;
  EXPECT_NE(fp::parse_binary(zero_speed).error.find("speed"), std::string::npos);
  EXPECT_NE(fp::parse_binary(std::string("\x01\x00", 2)).error.find("binary op 1"), std::string::npos);

  const std::string state = fp::playback_state(fp::PlaybackStatus::ended, 24'900'000'000ull, 1.5f, true, "r1");
  ASSERT_EQ(state.size(), 1u + 1 + 8 + 4 + 1 + 4 + 2);
  EXPECT_EQ(state[0], 5);
  EXPECT_EQ(state[1], 3);
  EXPECT_EQ(u64_at(state, 2), 24'900'000'000ull);
  float speed = 0;
  const std::uint32_t speed_bits = u32_at(state, 10);
  std::memcpy(&speed, &speed_bits, 4);
  EXPECT_EQ(speed, 1.5f);
  EXPECT_EQ(state[14], 1);
  EXPECT_EQ(u32_at(state, 15), 2u);
  EXPECT_EQ(state.substr(19), "r1");
}

TEST_F(ServerTest, AFoxgloveClientGetsTheChannelsAndEachStepOnItsSubscriptions) {
  const auto port = start(options());
  Client fox(port, "/", "", true, "", "foxglove.sdk.v1, foxglove.websocket.v1");
  EXPECT_EQ(fox.subprotocol(), "foxglove.websocket.v1");
  std::string data;
  bool text = false;
  ASSERT_TRUE(fox.read_raw(data, text));
  const json info = json::parse(data);
  EXPECT_EQ(info["op"], "serverInfo");
  EXPECT_EQ(info["capabilities"], json({"parameters", "parametersSubscribe", "time"}));
  ASSERT_TRUE(fox.read_raw(data, text));
  const json advertise = json::parse(data);
  ASSERT_EQ(advertise["op"], "advertise");
  ASSERT_EQ(advertise["channels"].size(), 7u);
  EXPECT_EQ(advertise["channels"][0]["topic"], "/state");
  EXPECT_EQ(advertise["channels"][5]["topic"], "/agent1/image");
  EXPECT_EQ(advertise["channels"][6]["schemaName"], "foxglove.CompressedImage");
  EXPECT_EQ(advertise["channels"][1]["schemaName"], "foxglove.SceneUpdate");

  fox.send({{"op", "subscribe"}, {"subscriptions", {{{"id", 7}, {"channelId", 1}}, {{"id", 8}, {"channelId", 2}}}}});
  std::int64_t first_k = -1, last_k = -1;
  int states = 0, scenes = 0, times = 0;
  std::uint64_t last_time = 0;
  for (int i = 0; i < 2000 && (states < 20 || scenes < 20); ++i) {
    ASSERT_TRUE(fox.read_raw(data, text)) << fox.error().message();
    if (text) continue;
    ASSERT_GE(data.size(), 9u);
    if (data[0] == '\x02') {
      ++times;
      last_time = u64_at(data, 1);
      continue;
    }
    ASSERT_EQ(data[0], '\x01');
    const std::uint32_t sub = u32_at(data, 1);
    const std::uint64_t time = u64_at(data, 5);
    EXPECT_EQ(time, last_time) << "a step's messages carry its time message's stamp";
    const json payload = json::parse(data.substr(13));
    if (sub == 7) {
      ++states;
      EXPECT_EQ(time, static_cast<std::uint64_t>(std::llround(payload["t"].get<double>() * 1e9)));
      if (first_k < 0) first_k = payload["k"];
      EXPECT_GE(payload["k"].get<std::int64_t>(), last_k) << "steps in order (a repeat starts again at 0)";
      last_k = payload["k"];
    } else {
      ASSERT_EQ(sub, 8u);
      ++scenes;
      EXPECT_EQ(payload["entities"].size(), 4u);
    }
  }
  EXPECT_GE(states, 20);
  EXPECT_GE(scenes, 20);
  EXPECT_GE(times, 20);
  EXPECT_GT(last_k, first_k);
}

TEST_F(ServerTest, ACameraScenariosImagesAreServedToTheDashboardWhileItAsks) {
  // The dashboard's Cameras panel: GET /api/camera/N.jpg, the newest image with the detections drawn.
  ServerOptions o = options();
  o.session.scenario = test::source_dir() + "/scenarios/paper-camera.json";
  o.session.speed = 1.0;
  const auto port = start(o);
  Client c(port);
  const json hello = c.read();
  EXPECT_EQ(hello["source"].value("cameras", false), true);
  EXPECT_EQ(http_get(port, "/api/camera/3.jpg").status, 404);
  EXPECT_EQ(http_get(port, "/api/camera/../1.jpg").status, 404);
  for (int agent = 1; agent <= 2; ++agent) {
    HttpResult r{};
    // Images are encoded only once someone asks: the first answers are 204 (none yet) until the next step shown.
    for (int i = 0; i < 100; ++i) {
      r = http_get(port, "/api/camera/" + std::to_string(agent) + ".jpg?n=" + std::to_string(i));
      if (r.status == 200) break;
      EXPECT_EQ(r.status, 204);
      EXPECT_TRUE(r.body.empty());
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_EQ(r.status, 200) << "agent " << agent;
    EXPECT_EQ(r.content_type, "image/jpeg");
    const cv::Mat image = cv::imdecode(std::vector<unsigned char>(r.body.begin(), r.body.end()), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty());
    EXPECT_EQ(image.cols, 640);
    EXPECT_EQ(image.rows, 480);
    // The markers found are outlined in green: some pixels are far from grey.
    int coloured = 0;
    for (int y = 0; y < image.rows; ++y)
      for (int x = 0; x < image.cols; ++x) {
        const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
        coloured += std::max({p[0], p[1], p[2]}) - std::min({p[0], p[1], p[2]}) > 60;
      }
    EXPECT_GT(coloured, 200) << "agent " << agent;
  }
  EXPECT_EQ(http_get(port, "/api/camera/1.jpg", http::verb::head).status, 200);
}

TEST_F(ServerTest, ACameraRigsImagesReachASubscribedFoxgloveClientAsJpegAFewASecond) {
  // A camera rig of two rendered videos (a marker at 2.5 m), 10 s at 10 frames a second.
  const auto dir = std::filesystem::temp_directory_path() / ("encircle_fox_camera_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const cv::Mat k = test::pinhole();
  {
    cv::FileStorage fs((dir / "cam.yaml").string(), cv::FileStorage::WRITE);
    fs << "image_width" << 640 << "image_height" << 480 << "camera_matrix" << k
       << "distortion_coefficients" << cv::Mat::zeros(1, 5, CV_64F);
  }
  for (const char* name : {"agent1.avi", "agent2.avi"}) {
    cv::VideoWriter video((dir / name).string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, cv::Size(640, 480), false);
    ASSERT_TRUE(video.isOpened());
    for (int f = 0; f < 100; ++f) video.write(test::render_markers({{3, Vec3(0.1, 0, 2.5), 0.2, 0}}, 0.2, k));
  }
  std::ofstream(dir / "camera.json") << json({{"type", "camera"}, {"dt", 0.1}, {"targets", {"card3"}},
                                              {"agents_start", {{0, 3, 1}, {0, -3, 1}}},
                                              {"camera", {{"agents", {{{"video", "agent1.avi"}, {"intrinsics", "cam.yaml"}},
                                                                      {{"video", "agent2.avi"}, {"intrinsics", "cam.yaml"}}}},
                                                          {"marker_size", 0.2}, {"marker_ids", {3}}}}}).dump();
  ServerOptions o = options();
  o.session.rig = dir / "camera.json";
  // Real time: the rig's 100 steps last 10 s. At options()' 10x they were over in a second on an idle machine,
  // before three images of each camera (at most 2 a second) had been sent, and a rig does not repeat.
  o.session.speed = 1.0;
  const auto port = start(o);
  Client fox(port, "/", "", true, "", "foxglove.websocket.v1");
  std::string data;
  bool text = false;
  ASSERT_TRUE(fox.read_raw(data, text));  // serverInfo
  ASSERT_TRUE(fox.read_raw(data, text));  // advertise
  fox.send({{"op", "subscribe"}, {"subscriptions", {{{"id", 1}, {"channelId", 6}}, {{"id", 2}, {"channelId", 7}}, {{"id", 3}, {"channelId", 1}}}}});
  int images[2] = {0, 0}, states = 0;
  std::uint64_t first_image_time = 0, last_image_time = 0;
  std::chrono::steady_clock::time_point first_image_at{};
  for (int i = 0; i < 5000 && (images[0] < 3 || images[1] < 3); ++i) {
    ASSERT_TRUE(fox.read_raw(data, text)) << fox.error().message();
    if (text || data[0] != '\x01') continue;
    const std::uint32_t sub = u32_at(data, 1);
    if (sub == 3) {
      ++states;
      continue;
    }
    ASSERT_TRUE(sub == 1 || sub == 2);
    const json image = json::parse(data.substr(13));
    EXPECT_EQ(image["format"], "jpeg");
    EXPECT_EQ(image["frame_id"], sub == 1 ? "agent1_camera" : "agent2_camera");
    ASSERT_TRUE(image["timestamp"].contains("sec") && image["timestamp"].contains("nsec"));
    // The data: base64 of a JPEG that decodes to the camera's 640 x 480 image.
    const std::string b64 = image["data"];
    std::vector<unsigned char> bytes;
    int bits = 0;
    std::uint32_t acc = 0;
    for (char c : b64) {
      const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
      if (c == '=') break;
      const char* at = std::strchr(digits, c);
      ASSERT_NE(at, nullptr) << "not base64: " << c;
      acc = acc << 6 | static_cast<std::uint32_t>(at - digits);
      bits += 6;
      if (bits >= 8) {
        bits -= 8;
        bytes.push_back(static_cast<unsigned char>(acc >> bits));
      }
    }
    const cv::Mat decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(decoded.empty());
    EXPECT_EQ(decoded.cols, 640);
    EXPECT_EQ(decoded.rows, 480);
    const std::uint64_t time = u64_at(data, 5);
    if (images[0] + images[1] == 0) {
      first_image_time = time;
      first_image_at = std::chrono::steady_clock::now();
    }
    last_image_time = time;
    ++images[sub - 1];
  }
  EXPECT_GE(images[0], 3);
  EXPECT_GE(images[1], 3);
  EXPECT_GT(states, 0);
  // At most 2 a second of each camera, however fast or slow the machine runs the loop.
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - first_image_at).count();
  EXPECT_LE(images[0], 2 * seconds + 2);
  EXPECT_LE(images[1], 2 * seconds + 2);
  EXPECT_GT(last_image_time, first_image_time);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, FoxgloveParametersAreTheGainsSetAsTheDashboardSetsThem) {
  const auto port = start(options());
  Client fox(port, "/ws", "", true, "", "foxglove.websocket.v1");
  Client dashboard(port);
  dashboard.read();
  fox.send({{"op", "setParameters"}, {"parameters", {{{"name", "beta"}, {"value", -0.7}}}}, {"id", "a"}});
  const json set = read_text_until(fox, [](const json& m) { return m.value("id", json()) == "a"; });
  ASSERT_TRUE(set.is_object());
  bool found = false;
  for (const auto& p : set["parameters"])
    if (p["name"] == "beta") {
      EXPECT_EQ(p["value"], -0.7);
      EXPECT_EQ(p["type"], "float64");
      found = true;
    }
  EXPECT_TRUE(found);
  const json state = dashboard.read_until([](const json& m) { return m["type"] == "state" && m["gains"]["beta"] == -0.7; });
  EXPECT_TRUE(state.is_object()) << "the dashboard sees the gain set from Foxglove";
  // Refused: a status at level 2 naming the gain, and the values in force.
  fox.send({{"op", "setParameters"}, {"parameters", {{{"name", "beta"}, {"value", 3}}}}, {"id", "b"}});
  const json status = read_text_until(fox, [](const json& m) { return m.value("op", "") == "status"; });
  ASSERT_TRUE(status.is_object());
  EXPECT_EQ(status["level"], 2);
  EXPECT_NE(status["message"].get<std::string>().find("beta"), std::string::npos);
}

TEST_F(ServerTest, FoxgloveClientsComingAndGoingWhileTopicsArePublished) {
  const auto port = start(options());
  Client watcher(port, "/", "", true, "", "foxglove.websocket.v1");
  watcher.send({{"op", "subscribe"}, {"subscriptions", {{{"id", 1}, {"channelId", 3}}}}});
  for (int round = 0; round < 20; ++round) {
    Client passing(port, "/", "", true, "", "foxglove.websocket.v1");
    passing.send({{"op", "subscribe"}, {"subscriptions", {{{"id", 1}, {"channelId", 2}}}}});
    std::string data;
    bool text = false;
    ASSERT_TRUE(passing.read_raw(data, text));
  }
  // The one that stayed is still served.
  std::string data;
  bool text = true;
  int binary = 0;
  for (int i = 0; i < 200 && binary < 10; ++i) {
    ASSERT_TRUE(watcher.read_raw(data, text));
    binary += !text;
  }
  EXPECT_GE(binary, 10);
}

}  // namespace
}  // namespace encircle
