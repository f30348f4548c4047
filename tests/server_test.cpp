// The live server through a real client: Beast WebSocket and raw HTTP on loopback, port 0.
#include "server_support.h"
#include "udp_support.h"

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

namespace encircle {
namespace {

using namespace test::server;

TEST_F(ServerTest, HelloFirstThenStatesThatAdvance) {
  const auto port = start(options());
  Client c(port);
  const json hello = c.read();
  ASSERT_EQ(hello["type"], "hello");
  EXPECT_EQ(hello["protocol"], 1);
  EXPECT_EQ(hello["source"]["name"], "paper");
  EXPECT_EQ(hello["gains"]["beta"], -0.85);
  EXPECT_TRUE(hello["can_control"]);
  EXPECT_GE(hello["sources"].size(), 6u);
  bool found_beta_range = false;
  for (const auto& r : hello["gain_catalogue"]["proven_ranges"]) found_beta_range |= r["field"] == "beta";
  EXPECT_TRUE(found_beta_range);
  const json s1 = c.next_state();
  json s2;
  for (int i = 0; i < 5; ++i) s2 = c.next_state();
  ASSERT_TRUE(s1.is_object() && s2.is_object());
  EXPECT_GT(s2["k"].get<int>(), s1["k"].get<int>());
  for (const char* key : {"k", "agents", "center_estimate", "radius", "as_error", "gains", "targets_true", "run"})
    EXPECT_TRUE(s2.contains(key)) << key;
}

TEST_F(ServerTest, SetGainsTakesEffectAtTheAckedStepAndEveryClientSeesIt) {
  const auto port = start(options());
  Client a(port), b(port);
  a.read();
  b.read();
  // Past the start transient, so that r(k) tracks the requirement.
  a.read_until([](const json& m) { return m["type"] == "state" && m["k"].get<int>() >= 80; });
  a.send({{"type", "set_gains"}, {"id", 7}, {"gains", {{"b", 1.5}}}});
  const json ack = a.reply_to(7);
  ASSERT_EQ(ack["type"], "ack") << ack.dump();
  const int at = ack["applied_at_step"];
  EXPECT_EQ(ack["gains"]["b"], 1.5);
  // Client b gets the event, and from the acked step on every state carries b = 1.5 and a radius b above a
  // quantised level (a multiple of q = 0.1 m) that covers the requirement. How far the level sits above the
  // requirement is the rule's own business (its lead on growth, its hold against a requirement that dips), a few
  // quanta at most here; under the old b = 0.8 the margin would be below 1.2 m.
  const json ev = b.read_until([](const json& m) { return m["type"] == "event" && m["event"] == "gains"; });
  ASSERT_TRUE(ev.is_object());
  EXPECT_EQ(ev["k"], at);
  EXPECT_EQ(ev["changed"]["b"], 1.5);
  const json st = b.read_until([at](const json& m) { return m["type"] == "state" && m["k"].get<int>() >= at; });
  ASSERT_TRUE(st.is_object());
  EXPECT_EQ(st["gains"]["b"], 1.5);
  const double level = st["radius"].get<double>() - 1.5;
  EXPECT_NEAR(level / 0.1, std::round(level / 0.1), 1e-6) << "the level above b is a multiple of q: " << level;
  EXPECT_GE(level, st["radius_requirement"].get<double>() - 1e-9);
  EXPECT_LE(level, st["radius_requirement"].get<double>() + 0.4);
}

TEST_F(ServerTest, EachKindOfBadInputGetsItsErrorAndTheServerGoesOn) {
  const auto port = start(options());
  Client c(port);
  c.read();
  auto error_for = [&](const std::string& text) {
    c.send_text(text);
    return c.read_until([](const json& m) { return m["type"] == "error"; });
  };
  EXPECT_EQ(error_for("{not json")["reason"], "not valid JSON");
  EXPECT_EQ(error_for("[1,2]")["reason"], "a command must be a JSON object with a \"type\"");
  EXPECT_EQ(error_for(R"({"type": "control", "action": "pause"})")["reason"].get<std::string>().rfind("missing \"id\"", 0), 0u);
  json e = error_for(R"({"type": "fly", "id": 1})");
  EXPECT_EQ(e["id"], 1);
  EXPECT_NE(e["reason"].get<std::string>().find("unknown type \"fly\""), std::string::npos);
  e = error_for(R"({"type": "control", "id": 2, "action": "warp"})");
  EXPECT_NE(e["reason"].get<std::string>().find("unknown action \"warp\""), std::string::npos);
  e = error_for(R"({"type": "control", "id": 3, "action": "speed", "value": -4})");
  EXPECT_NE(e["reason"].get<std::string>().find("0.05 to 1000"), std::string::npos);
  e = error_for(R"({"type": "set_gains", "id": 4, "gains": {"rho": 1.5, "b": -1}})");
  EXPECT_NE(e["reason"].get<std::string>().find("rho = 1.5 is outside (0, 1)"), std::string::npos);
  EXPECT_NE(e["reason"].get<std::string>().find("b = -1 must be > 0"), std::string::npos);  // every problem at once
  e = error_for(R"({"type": "set_gains", "id": 5, "gains": {"beta": "fast"}})");
  EXPECT_NE(e["reason"].get<std::string>().find("gains.beta: expected a number"), std::string::npos);
  e = error_for(R"({"type": "set_gains", "id": 6, "gains": {"betta": -0.5}})");
  EXPECT_NE(e["reason"].get<std::string>().find("unknown gain"), std::string::npos);
  e = error_for(R"({"type": "select_source", "id": 8, "source": {"kind": "scenario", "name": "../../etc/passwd"}})");
  EXPECT_EQ(e["id"], 8);
  e = error_for(R"({"type": "select_source", "id": 9, "source": {"kind": "scenario", "name": "nope"}})");
  EXPECT_NE(e["reason"].get<std::string>().find("no scenario \"nope\""), std::string::npos);
  c.send_binary("\x01\x02");
  EXPECT_EQ(c.read_until([](const json& m) { return m["type"] == "error"; })["reason"],
            "binary frames are not accepted; send JSON text");
  // The gains in force are unchanged by all of that.
  EXPECT_EQ(c.next_state()["gains"]["beta"], -0.85);

  // An oversize frame closes that connection with 1009; another client is untouched.
  Client other(port);
  other.read();
  c.send_text(std::string(protocol::kMaxMessageBytes + 10, ' '));
  const json after = c.read_until([](const json&) { return false; }, 200);
  EXPECT_TRUE(after.is_null());
  EXPECT_EQ(c.error(), websocket::error::closed);
  EXPECT_EQ(c.close_reason().code, websocket::close_code::too_big);
  EXPECT_TRUE(other.next_state().is_object());
}

TEST_F(ServerTest, InvalidUtf8ClosesThatConnectionOnly) {
  const auto port = start(options());
  Client c(port), other(port);
  c.read();
  other.read();
  c.send_text("{\"type\": \"list\", \"id\": \"\xff\xfe\"}");
  c.read_until([](const json&) { return false; }, 200);
  EXPECT_EQ(c.close_reason().code, websocket::close_code::bad_payload);
  EXPECT_TRUE(other.next_state().is_object());
}

TEST_F(ServerTest, StaticFilesNoTraversalNoListing) {
  const auto port = start(options());
  const HttpResult index = http_get(port, "/");
  EXPECT_EQ(index.status, 200);
  EXPECT_EQ(index.content_type, "text/html; charset=utf-8");
  EXPECT_NE(index.body.find("<title>encircle</title>"), std::string::npos);
  EXPECT_EQ(http_get(port, "/app.js").content_type, "text/javascript; charset=utf-8");
  EXPECT_EQ(http_get(port, "/style.css").content_type, "text/css; charset=utf-8");
  EXPECT_EQ(http_get(port, "/vendor/uplot/uPlot.iife.min.js").status, 200);
  const HttpResult three = http_get(port, "/vendor/three/three.module.js");
  EXPECT_EQ(three.status, 200);
  EXPECT_EQ(three.content_type, "text/javascript; charset=utf-8");
  for (const char* bad : {"/vendor/three/../package.json", "/vendor/three/../src/Three.js", "/vendor/ws/wrapper.mjs"})
    EXPECT_EQ(http_get(port, bad).status, 404) << bad;
  for (const char* bad : {"/../CMakeLists.txt", "/../../etc/passwd", "/%2e%2e/CMakeLists.txt", "/vendor/uplot/../../../package.json",
                          "/vendor/", "/node_modules/ws/package.json", "/package.json", "/nope.html", "/.", "//etc/passwd"})
    EXPECT_EQ(http_get(port, bad).status, 404) << bad;
  EXPECT_EQ(http_get(port, "/", http::verb::post).status, 405);
  EXPECT_EQ(http_get(port, "/app.js", http::verb::head).status, 200);
}

TEST_F(ServerTest, TwentyClientsAllReceiveStates) {
  const auto port = start(options());
  std::vector<std::unique_ptr<Client>> clients;
  for (int i = 0; i < 20; ++i) clients.push_back(std::make_unique<Client>(port));
  for (auto& c : clients) {
    ASSERT_EQ(c->read()["type"], "hello");
    const json s1 = c->next_state(), s2 = c->next_state();
    ASSERT_TRUE(s1.is_object() && s2.is_object());
    EXPECT_GT(s2["k"].get<int>(), s1["k"].get<int>());
  }
  EXPECT_EQ(server_->client_count(), 20u);
}

TEST_F(ServerTest, AClientThatNeverReadsDoesNotStallOthersAndIsClosed) {
  // Big states (300 targets, ~20 kB each at 30 Hz) and small socket buffers fill the silent client's path fast.
  const auto dir = std::filesystem::temp_directory_path() / ("encircle_big_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  json targets = json::array();
  for (int j = 0; j < 300; ++j)
    targets.push_back({{"start", {1 + 0.01 * j, 0.003 * j, 0.5}}, {"motion", {{"type", "static"}}}});
  std::ofstream(dir / "big.json") << json{{"agents", {{0, 3, 0.5}, {0, 6, 0.5}}}, {"center_estimate", {0, 0, 0.5}},
                                          {"targets", targets}, {"steps", 100000}}.dump();
  ServerOptions o = options();
  o.session.scenarios_dir = dir;
  o.session.scenario = dir / "big.json";
  o.session.speed = 10.0;
  o.send_buffer_bytes = 16 * 1024;
  o.write_stall_limit = 1000ms;
  o.idle_timeout = std::chrono::seconds(3);
  const auto port = start(o);

  net::io_context ioc;
  websocket::stream<tcp::socket> silent(ioc);
  silent.next_layer().connect({net::ip::make_address("127.0.0.1"), port});
  silent.next_layer().set_option(net::socket_base::receive_buffer_size(4096));
  silent.handshake("127.0.0.1", "/ws");  // and then never reads again

  Client reader(port);
  reader.read();
  const auto t0 = std::chrono::steady_clock::now();
  int states = 0;
  while (std::chrono::steady_clock::now() - t0 < 4s)
    if (reader.next_state().is_object()) ++states;
  EXPECT_GE(states, 4 * 30 * 0.7) << "the reader's frame rate dropped";  // display rate 30 Hz; steps at 100 Hz
  EXPECT_EQ(server_->client_count(), 1u) << "the silent client was not closed";
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, WithATokenViewersWatchButDoNotCommand) {
  ServerOptions o = options();
  o.control_token = "s3cret";
  const auto port = start(o);
  Client viewer(port);
  const json hello = viewer.read();
  EXPECT_FALSE(hello["can_control"]);
  EXPECT_TRUE(hello["needs_token"]);
  viewer.send({{"type", "control"}, {"id", 1}, {"action", "pause"}});
  const json refused = viewer.reply_to(1);
  EXPECT_EQ(refused["type"], "error");
  EXPECT_NE(refused["reason"].get<std::string>().find("may watch but not command"), std::string::npos);
  viewer.send({{"type", "list"}, {"id", 2}});
  EXPECT_EQ(viewer.reply_to(2)["type"], "ack");  // listing is watching
  viewer.send({{"type", "auth"}, {"id", 3}, {"token", "guess"}});
  EXPECT_EQ(viewer.reply_to(3)["reason"], "wrong control token");
  viewer.send({{"type", "auth"}, {"id", 4}, {"token", "s3cret"}});
  EXPECT_EQ(viewer.reply_to(4)["type"], "ack");
  viewer.send({{"type", "control"}, {"id", 5}, {"action", "pause"}});
  EXPECT_EQ(viewer.reply_to(5)["type"], "ack");

  Client with_query(port, "/ws?token=s3cret");
  EXPECT_TRUE(with_query.read()["can_control"]);
}

TEST_F(ServerTest, ForeignOriginsAreRefusedUnlessAllowed) {
  ServerOptions o = options();
  o.allowed_origins = {"http://dashboard.test:9000"};
  const auto port = start(o);
  EXPECT_THROW(Client(port, "/ws", "http://evil.test"), beast::system_error);
  Client own(port, "/ws", "http://127.0.0.1:" + std::to_string(port));
  EXPECT_EQ(own.read()["type"], "hello");
  Client allowed(port, "/ws", "http://dashboard.test:9000");
  EXPECT_EQ(allowed.read()["type"], "hello");
}

TEST_F(ServerTest, PauseStepPlayResetSpeedAndSource) {
  const auto port = start(options());
  Client c(port);
  c.read();
  c.send({{"type", "control"}, {"id", 1}, {"action", "pause"}});
  const json paused = c.reply_to(1);
  ASSERT_EQ(paused["type"], "ack");
  const int k = paused["k"];
  std::this_thread::sleep_for(300ms);
  c.send({{"type", "control"}, {"id", 2}, {"action", "step"}});
  EXPECT_EQ(c.reply_to(2)["k"], k + 1);
  const json st = c.read_until([&](const json& m) { return m["type"] == "state" && m["k"] == k + 1; });
  EXPECT_FALSE(st["playing"]);
  c.send({{"type", "control"}, {"id", 3}, {"action", "speed"}, {"value", "max"}});
  EXPECT_EQ(c.reply_to(3)["speed"], 0.0);
  c.send({{"type", "control"}, {"id", 4}, {"action", "play"}});
  c.reply_to(4);
  // Advanced by more than 100 steps, or past the run's end into its repeat (a new run): with a late pause the
  // 300-step run has fewer than 100 steps left.
  const json run_then = st["run"];
  const json fast = c.read_until([&](const json& m) {
    return m["type"] == "state" && (m["k"].get<int>() > k + 100 || m["run"] != run_then);
  });
  EXPECT_TRUE(fast.is_object()) << "max speed did not advance";
  c.send({{"type", "control"}, {"id", 5}, {"action", "reset"}});
  EXPECT_EQ(c.reply_to(5)["k"], 0);  // a reset starts the run again and shows its step 0
  // Back to real time first: at max speed a repeating 600-step run is anywhere in its cycle by the first state.
  c.send({{"type", "control"}, {"id", 7}, {"action", "speed"}, {"value", 1}});
  EXPECT_EQ(c.reply_to(7)["speed"], 1.0);
  c.send({{"type", "select_source"}, {"id", 6}, {"source", {{"kind", "scenario"}, {"name", "paper-drift"}}}});
  const json ack = c.reply_to(6);
  ASSERT_EQ(ack["type"], "ack");
  const int new_run = ack["run"];
  const json first = c.read_until([&](const json& m) { return m["type"] == "state" && m["run"] == new_run; });
  ASSERT_TRUE(first.is_object());
  EXPECT_LT(first["k"].get<int>(), 100);
  EXPECT_EQ(first["gains"]["b"], 0.8);
}

TEST_F(ServerTest, AtFullSpeedARepeatingRunShowsItsLastStepBeforeTheNext) {
  // The paper's 300 steps take well under a display tick at full speed: each run ends between two states.
  ServerOptions o = options();
  o.session.speed = 0;
  const auto port = start(o);
  Client c(port);
  c.read();
  std::set<std::int64_t> runs;
  int last_steps = 0;
  for (int n = 0; n < 20; ++n) {
    const json s = c.next_state();
    ASSERT_TRUE(s.is_object());
    runs.insert(s["run"].get<std::int64_t>());
    last_steps += s["k"] == 299;
  }
  EXPECT_GE(runs.size(), 5u) << "the run repeats";
  EXPECT_GE(last_steps, 5) << "states show where each run ended, not only the next run's step 0";
}

TEST_F(ServerTest, CommandFloodsAreRateLimited) {
  const auto port = start(options());
  Client c(port);
  c.read();
  for (int i = 0; i < 400; ++i) c.send({{"type", "list"}, {"id", i}});
  int acks = 0, limited = 0;
  for (int i = 0; i < 4000 && acks + limited < 400; ++i) {
    const json m = c.read();
    if (m.is_null()) break;
    if (m["type"] == "ack") ++acks;
    if (m["type"] == "error" && m["reason"].get<std::string>().rfind("rate limit", 0) == 0) ++limited;
  }
  EXPECT_GT(limited, 0);
  EXPECT_GE(acks, 100 / 5);  // the burst: 100 units, and a list costs 5 (protocol::command_cost)
  EXPECT_LE(acks, 60);       // ... plus what the budget refilled meanwhile
  EXPECT_EQ(acks + limited, 400) << acks << " acks, " << limited << " limited";  // every command answered one way or the other
}

TEST_F(ServerTest, RecordsEveryRunWithItsEvents) {
  const auto dir = std::filesystem::temp_directory_path() / ("encircle_rec_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  ServerOptions o = options();
  o.session.record_dir = dir;
  const auto port = start(o);
  {
    Client c(port);
    c.read();
    c.send({{"type", "set_gains"}, {"id", 1}, {"gains", {{"beta", -0.7}}}});
    c.reply_to(1);
    c.next_state();
  }
  server_->stop();
  std::vector<std::filesystem::path> logs;
  for (const auto& e : std::filesystem::directory_iterator(dir)) logs.push_back(e.path());
  ASSERT_EQ(logs.size(), 1u);
  std::ifstream in(logs[0]);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(json::parse(line)["type"], "header");
  int frames = 0, gain_events = 0;
  while (std::getline(in, line)) {
    const json j = json::parse(line);
    frames += j["type"] == "frame";
    gain_events += j["type"] == "event" && j["event"] == "gains";
  }
  EXPECT_GT(frames, 1);
  EXPECT_EQ(gain_events, 1);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, ReplaysALogWithSeekSpeedAndLoop) {
  const auto dir = make_logs("replay");
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  Client c(port);
  const json hello = c.read();
  bool listed = false;
  for (const auto& src : hello["sources"]) listed |= src["kind"] == "log" && src["name"] == "good.jsonl";
  EXPECT_TRUE(listed);
  c.send({{"type", "select_source"}, {"id", 1}, {"source", {{"kind", "log"}, {"name", "good.jsonl"}}}});
  const json ack = c.reply_to(1);
  ASSERT_EQ(ack["type"], "ack") << ack.dump();
  EXPECT_EQ(ack["source"]["mode"], "replay");
  EXPECT_EQ(ack["source"]["frames"], 400);
  c.send({{"type", "control"}, {"id", 2}, {"action", "pause"}});
  c.reply_to(2);
  c.send({{"type", "control"}, {"id", 3}, {"action", "seek"}, {"value", 250}});
  const json seek = c.reply_to(3);
  ASSERT_EQ(seek["type"], "ack") << seek.dump();
  EXPECT_EQ(seek["k"], 250);
  const json st = c.read_until([](const json& m) { return m["type"] == "state" && m["k"] == 250; });
  ASSERT_TRUE(st.is_object());
  EXPECT_EQ(st["replay"]["mode"], "replay");
  EXPECT_EQ(st["replay"]["position"], 250);
  EXPECT_EQ(st["replay"]["frames"], 400);
  // The state shows exactly what was recorded at step 250.
  LogReader reader(dir / "good.jsonl");
  log_format::Record rec;
  reader.read(250, rec);
  EXPECT_EQ(st["center_estimate"][0].get<double>(), rec.result.center_estimate.x());
  EXPECT_EQ(st["radius"].get<double>(), rec.result.radius);
  c.send({{"type", "control"}, {"id", 4}, {"action", "seek"}, {"time", 10.0}});
  EXPECT_EQ(c.reply_to(4)["k"], 100);  // dt = 0.1 s
  c.send({{"type", "set_gains"}, {"id", 5}, {"gains", {{"beta", -0.7}}}});
  EXPECT_NE(c.reply_to(5)["reason"].get<std::string>().find("a replay shows the gains that were recorded"), std::string::npos);
  c.send({{"type", "control"}, {"id", 6}, {"action", "speed"}, {"value", 50}});
  EXPECT_EQ(c.reply_to(6)["type"], "error");
  c.send({{"type", "control"}, {"id", 7}, {"action", "speed"}, {"value", 20}});
  EXPECT_EQ(c.reply_to(7)["type"], "ack");
  c.send({{"type", "control"}, {"id", 8}, {"action", "loop"}, {"value", true}});
  EXPECT_EQ(c.reply_to(8)["play"]["loop"], true);
  c.send({{"type", "control"}, {"id", 9}, {"action", "seek"}, {"value", 390}});
  c.reply_to(9);
  c.send({{"type", "control"}, {"id", 10}, {"action", "play"}});
  c.reply_to(10);
  // At 20x (200 frames a second) the replay passes the end and wraps to the start.
  const json wrapped = c.read_until([](const json& m) { return m["type"] == "state" && m["k"].get<int>() < 100; });
  ASSERT_TRUE(wrapped.is_object());
  EXPECT_TRUE(wrapped["playing"]);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, StartsReplayingWithServeLog) {
  const auto dir = make_logs("start");
  ServerOptions o = options();
  o.session.log = dir / "good.jsonl";
  o.session.logs_dir = dir;
  const auto port = start(o);
  Client c(port);
  const json hello = c.read();
  EXPECT_EQ(hello["source"]["kind"], "log");
  EXPECT_EQ(hello["source"]["mode"], "replay");
  EXPECT_EQ(c.next_state()["replay"]["frames"], 400);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, RecordedInputRecomputesWithTheGainsSetNow) {
  const auto dir = make_logs("input");
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  Client c(port);
  c.read();
  const json ack = select_log(c, 1, "good.jsonl", "recorded_input");
  ASSERT_EQ(ack["type"], "ack") << ack.dump();
  // It starts paused at step 0, so that gains can be set before it runs.
  const json first = c.read_until([&](const json& m) { return m["type"] == "state" && m["run"] == ack["run"]; });
  EXPECT_EQ(first["playing"], false);
  EXPECT_EQ(first["k"], 0);
  c.send({{"type", "control"}, {"id", 9}, {"action", "play"}});
  ASSERT_EQ(c.reply_to(9)["type"], "ack");
  // Same gains as recorded: the recomputation matches the recording exactly.
  const json same = c.read_until([](const json& m) { return m["type"] == "state" && m["k"].get<int>() >= 20; });
  ASSERT_TRUE(same.contains("recorded")) << same.dump();
  EXPECT_EQ(same["recorded"]["estimate_difference"], 0.0);
  EXPECT_EQ(same["replay"]["mode"], "recorded_input");
  c.send({{"type", "set_gains"}, {"id", 2}, {"gains", {{"forgetting", 0.4}, {"b", 1.3}}}});
  const int at = c.reply_to(2)["applied_at_step"];
  const json differs = c.read_until([at](const json& m) {
    return m["type"] == "state" && m["k"].get<int>() > at + 10 && m["recorded"]["estimate_difference"].get<double>() > 0;
  });
  ASSERT_TRUE(differs.is_object());
  EXPECT_GT(differs["radius"].get<double>(), differs["recorded"]["radius"].get<double>());
  c.send({{"type", "control"}, {"id", 3}, {"action", "seek"}, {"value", 5}});
  EXPECT_NE(c.reply_to(3)["reason"].get<std::string>().find("can only reset"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, RecordButtonStartsAndStopsARecordingInTheLogsFolder) {
  const auto dir = make_logs("record");
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  Client c(port);
  c.read();
  c.send({{"type", "control"}, {"id", 1}, {"action", "record"}, {"value", true}});
  ASSERT_EQ(c.reply_to(1)["type"], "ack");
  const json started = c.read_until([](const json& m) { return m["type"] == "event" && m["event"] == "recording"; });
  ASSERT_EQ(started["state"], "started");
  const std::string file = started["file"];
  c.read_until([](const json& m) { return m["type"] == "state" && !m["recording"].is_null() && m["recording"]["lines"].get<int>() > 20; });
  c.send({{"type", "control"}, {"id", 2}, {"action", "record"}, {"value", false}});
  ASSERT_EQ(c.reply_to(2)["type"], "ack");
  const LogReader log(dir / file);
  EXPECT_GT(log.frame_count(), 10u);
  EXPECT_TRUE(log.warning().empty());
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, ABadLogIsRefusedWithItsFileAndLine) {
  const auto dir = make_logs("bad");
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  Client c(port);
  c.read();
  c.send({{"type", "select_source"}, {"id", 1}, {"source", {{"kind", "log"}, {"name", "notalog.jsonl"}}}});
  const json e = c.reply_to(1);
  EXPECT_EQ(e["type"], "error");
  EXPECT_NE(e["reason"].get<std::string>().find("notalog.jsonl:1: not an encircle log"), std::string::npos) << e.dump();
  c.send({{"type", "select_source"}, {"id", 2}, {"source", {{"kind", "log"}, {"name", "good.jsonl"}, {"mode", "rewind"}}}});
  EXPECT_EQ(c.reply_to(2)["type"], "error");
  EXPECT_EQ(c.next_state()["replay"], nullptr);  // the live run goes on
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, ARecordingThatCannotBeWrittenIsReportedAndTheLoopGoesOn) {
  ServerOptions o = options();
  o.session.record_dir = "/proc/encircle-cannot-create-this";  // fails even for root
  const auto port = start(o);
  Client c(port);
  const json hello = c.read();
  bool reported = false;
  for (const auto& e : hello["events"]) reported |= e["event"] == "recording" && e["state"] == "failed";
  EXPECT_TRUE(reported) << hello["events"].dump();
  c.send({{"type", "control"}, {"id", 1}, {"action", "record"}, {"value", true}});
  const json refused = c.reply_to(1);
  EXPECT_EQ(refused["type"], "error");
  EXPECT_EQ(refused["reason"].get<std::string>().rfind("cannot record: ", 0), 0u) << refused.dump();
  EXPECT_NE(refused["reason"].get<std::string>().find("the recording folder"), std::string::npos) << refused.dump();
  const int k1 = c.next_state()["k"];
  const json later = c.read_until([k1](const json& m) { return m["type"] == "state" && m["k"].get<int>() > k1 + 5; });
  EXPECT_TRUE(later.is_object()) << "the loop stopped";
}

TEST_F(ServerTest, UploadsALogWithLimitsAndNeverOverwrites) {
  const auto dir = make_logs("upload");
  std::string good;
  {
    std::ifstream in(dir / "good.jsonl");
    good.assign(std::istreambuf_iterator<char>(in), {});
  }
  ServerOptions o = options_with_logs(dir);
  o.upload_limit_bytes = good.size() + 1000;
  const auto port = start(o);
  const HttpResult ok = http_post(port, "/api/logs?name=flight2.jsonl", good);
  EXPECT_EQ(ok.status, 201) << ok.body;
  EXPECT_EQ(json::parse(ok.body)["frames"], 400);
  EXPECT_TRUE(std::filesystem::exists(dir / "flight2.jsonl"));
  EXPECT_EQ(http_post(port, "/api/logs?name=flight2.jsonl", good).status, 409);
  const HttpResult bad = http_post(port, "/api/logs?name=junk.jsonl", "not a log at all\n");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(json::parse(bad.body)["error"], "junk.jsonl:1: not an encircle log (the first line is not a JSON header)");
  EXPECT_FALSE(std::filesystem::exists(dir / "junk.jsonl"));
  EXPECT_EQ(http_post(port, "/api/logs?name=../escape.jsonl", good).status, 400);
  EXPECT_EQ(http_post(port, "/api/logs?name=big.jsonl", good + std::string(2000, ' ')).status, 413);
  Client c(port);
  c.read();
  c.send({{"type", "list"}, {"id", 1}});
  bool listed = false;
  const json listing = c.reply_to(1);
  for (const auto& src : listing["sources"]) listed |= src["name"] == "flight2.jsonl";
  EXPECT_TRUE(listed) << listing.dump();
  int leftovers = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) leftovers += e.path().filename().string()[0] == '.';
  EXPECT_EQ(leftovers, 0) << "temporary upload files were left behind";
  std::filesystem::remove_all(dir);
}


// ---- abuse (issue 6): the server answers or closes each with a reason; the others keep their frame rate ----

std::size_t open_descriptors() {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/self/fd")) ++n;
  return n;
}
long resident_kib() {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}
/// States one client receives in `span`.
int states_within(Client& c, std::chrono::milliseconds span) {
  int n = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - t0 < span)
    if (c.next_state().is_object()) ++n;
  return n;
}
bool wait_for_clients(Server& s, std::size_t n) {
  for (int i = 0; i < 500 && s.client_count() != n; ++i) std::this_thread::sleep_for(10ms);
  return s.client_count() == n;
}

TEST_F(ServerTest, AThousandConnectDisconnectCyclesLeakNoDescriptorsOrMemory) {
  const auto port = start(options());
  auto cycle = [&] {
    Client c(port);
    EXPECT_EQ(c.read()["type"], "hello");
  };
  for (int i = 0; i < 50; ++i) cycle();  // warm up: allocator pools, the first states
  ASSERT_TRUE(wait_for_clients(*server_, 0));
  const std::size_t fds = open_descriptors();
  const long rss = resident_kib();
  for (int i = 0; i < 1000; ++i) cycle();
  ASSERT_TRUE(wait_for_clients(*server_, 0));
  const std::size_t fds_after = open_descriptors();
  const long rss_after = resident_kib();
  std::printf("1000 cycles: descriptors %zu -> %zu, resident %ld -> %ld KiB\n", fds, fds_after, rss, rss_after);
  EXPECT_LE(fds_after, fds + 2);
  // Back near the baseline: no per-connection leak (1000 x 20 KiB would show). ASan's leak check covers the
  // sanitizer builds, whose quarantine holds freed memory.
  if (!test::kSanitized) {
    EXPECT_LT(rss_after - rss, 20 * 1024);
  }
}

TEST_F(ServerTest, TwoHundredClientsEachKeepTheFrameRate) {
  const auto port = start(options());
  constexpr int kClients = 200;
  std::vector<std::unique_ptr<Client>> clients;
  for (int i = 0; i < kClients; ++i) {
    clients.push_back(std::make_unique<Client>(port));
    ASSERT_EQ(clients.back()->read()["type"], "hello") << i;
  }
  std::vector<int> counts(kClients, 0);
  std::vector<std::thread> readers;
  for (int i = 0; i < kClients; ++i)
    readers.emplace_back([&, i] { counts[i] = states_within(*clients[i], 3s); });
  for (auto& t : readers) t.join();
  const int worst = *std::min_element(counts.begin(), counts.end());
  std::printf("200 clients, 3 s: worst %d states (%.1f Hz), best %d\n", worst, worst / 3.0,
              *std::max_element(counts.begin(), counts.end()));
  EXPECT_GE(worst, test::kSanitized ? 1 : 3 * 30 * 0.6);  // 30 Hz display rate, with room for a loaded machine
}

TEST_F(ServerTest, TenThousandCommandsASecondAreAnsweredOrClosedAndOthersKeepTheirRate) {
  const auto port = start(options());
  Client watcher(port);
  watcher.read();
  std::atomic<bool> done{false};
  int sent = 0;
  std::thread flooder([&] {
    Client f(port, "/ws", "", true);
    f.read();
    const auto t0 = std::chrono::steady_clock::now();
    for (; sent < 10000 && f.error() == beast::error_code{}; ++sent) f.send_text(json{{"type", "list"}, {"id", sent}}.dump());
    // 10^4 in well under a second on loopback; the server rate-limits, and closes a client whose answers pile up.
    std::printf("flooder sent %d commands in %.2f s\n", sent,
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    done = true;
  });
  const int states = states_within(watcher, 3s);
  flooder.join();
  EXPECT_TRUE(done);
  std::printf("watcher during the flood: %d states in 3 s\n", states);
  EXPECT_GE(states, test::kSanitized ? 1 : 3 * 30 * 0.6);
  Client after(port);  // and the server still serves
  EXPECT_EQ(after.read()["type"], "hello");
}

TEST_F(ServerTest, SlowlorisHalfRequestsAreClosedAndDoNotBlockOthers) {
  ServerOptions o = options();
  o.request_timeout = 1000ms;
  const auto port = start(o);
  net::io_context ioc;
  std::vector<tcp::socket> stalled;
  for (int i = 0; i < 100; ++i) {
    stalled.emplace_back(ioc);
    stalled.back().connect({net::ip::make_address("127.0.0.1"), port});
    const std::string half = "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websoc";  // and never the rest
    net::write(stalled.back(), net::buffer(half));
  }
  Client c(port);  // a real client connects and is served meanwhile
  EXPECT_EQ(c.read()["type"], "hello");
  EXPECT_GE(states_within(c, 1500ms), test::kSanitized ? 1 : 30);
  // After the request timeout the server has closed every half request: reads end (EOF or reset).
  int closed = 0;
  for (auto& s : stalled) {
    set_timeouts(s, 3s);
    char byte;
    beast::error_code ec;
    s.read_some(net::buffer(&byte, 1), ec);
    closed += ec == net::error::eof || ec == net::error::connection_reset;
  }
  EXPECT_EQ(closed, 100);
}

TEST_F(ServerTest, StalledRequestsBeyondTheLimitAreRefusedAndWatchersKeepTheirStates) {
  ServerOptions o = options();
  o.request_timeout = 1500ms;
  o.max_http_connections = 20;
  const auto port = start(o);
  Client watcher(port);  // connected before the flood: a WebSocket no longer counts as an HTTP connection
  EXPECT_EQ(watcher.read()["type"], "hello");
  net::io_context ioc;
  auto half_request = [&] {
    tcp::socket s(ioc);
    s.connect({net::ip::make_address("127.0.0.1"), port});
    net::write(s, net::buffer(std::string("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: te")));
    set_timeouts(s, 3s);
    return s;
  };
  auto closed_by_server = [](tcp::socket& s) {
    char byte;
    beast::error_code ec;
    s.read_some(net::buffer(&byte, 1), ec);
    return ec == net::error::eof || ec == net::error::connection_reset;
  };
  std::vector<tcp::socket> stalled;
  for (int i = 0; i < 20; ++i) stalled.push_back(half_request());
  std::this_thread::sleep_for(200ms);  // the server has accepted all twenty
  // The limit is reached: a new connection is closed at once, well before the request timeout.
  const auto t0 = std::chrono::steady_clock::now();
  tcp::socket extra = half_request();
  EXPECT_TRUE(closed_by_server(extra));
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1000ms);
  EXPECT_GE(states_within(watcher, 500ms), test::kSanitized ? 1 : 8);
  // After the timeout the stalled ones are closed, and new connections are served again.
  int closed = 0;
  for (auto& s : stalled) closed += closed_by_server(s);
  EXPECT_EQ(closed, 20);
  std::this_thread::sleep_for(100ms);
  EXPECT_EQ(http_get(port, "/").status, 200);
  Client late(port);
  EXPECT_EQ(late.read()["type"], "hello");
}

TEST(Recording, AKilledServerLeavesALogThatReadsUpToItsLastFlush) {
  // kill -9 in the middle of a recording: what was flushed (every 200 ms) reads back; a cut last line is reported.
  const auto dir = test::temp_dir("kill9");
  const std::string cmd = std::string(ENCIRCLE_BINARY) + " serve --port 0 --speed 0 --web " + test::source_dir() +
                          "/web --scenario " + test::source_dir() + "/bench/paper-long.json --record " +
                          dir.string() + " >/dev/null & pid=$!; " +
                          // Killed once 300 kB are on disk (about 135 frames), not after a fixed time: a slow
                          // (sanitizer, loaded) machine had recorded 92 frames in 2 s.
                          "for i in $(seq 300); do sleep 0.1; f=$(ls " + dir.string() + "/* 2>/dev/null | head -n 1); "
                          "[ -n \"$f\" ] && [ $(stat -c %s \"$f\") -gt 300000 ] && break; done; kill -9 $pid; wait $pid";
  const auto r = test::shell(cmd);
  EXPECT_NE(r.code, 0);  // it was killed
  std::vector<std::filesystem::path> logs;
  for (const auto& e : std::filesystem::directory_iterator(dir)) logs.push_back(e.path());
  ASSERT_EQ(logs.size(), 1u) << r.err;
  LogReader reader(logs[0]);
  EXPECT_GT(reader.frame_count(), 100u);
  EXPECT_NO_THROW(reader.validate_all());
  std::printf("server killed with 300 kB on disk: %zu frames read back%s%s\n", reader.frame_count(),
              reader.warning().empty() ? "" : "; ", reader.warning().c_str());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

/// Sends pose datagrams to a loopback port.
TEST_F(ServerTest, ALiveUdpRigRunsFromTheDashboardAndASilentTargetGoesMissingNotFrozen) {
  const auto rigs = test::temp_dir("live_rigs");
  std::ofstream(rigs / "live.json") << json{{"type", "pose_stream"},
                                            {"description", "test"},
                                            {"dt", 0.05},
                                            {"targets", {"target1"}},
                                            {"listen", "127.0.0.1:0"},
                                            {"silence_timeout", 0.3},
                                            {"center_estimate", {0, 0, 0.5}}}.dump();
  std::ofstream(rigs / "broken.json") << R"({"type": "pose_stream", "targets": []})";
  ServerOptions o = options();
  o.session.rigs_dir = rigs;
  o.session.speed = 1.0;
  const auto port = start(o);
  Client c(port);
  const json hello = c.read();
  bool listed = false, broken_named = false;
  for (const json& s : hello["sources"]) {
    listed = listed || (s["kind"] == "rig" && s["name"] == "live" && s["type"] == "pose_stream");
    broken_named = broken_named || (s["name"] == "broken" && s.value("error", "").find("targets") != std::string::npos);
  }
  EXPECT_TRUE(listed) << hello["sources"].dump();
  EXPECT_TRUE(broken_named);
  c.send({{"type", "select_source"}, {"id", 1}, {"source", {{"kind", "rig"}, {"name", "live"}}}});
  const json ack = c.reply_to(1);
  ASSERT_EQ(ack["type"], "ack") << ack.dump();
  const int udp = ack["source"]["listen_port"];
  ASSERT_GT(udp, 0);
  // A rig whose file is bad is refused with its reason, and the live run goes on.
  c.send({{"type", "select_source"}, {"id", 2}, {"source", {{"kind", "rig"}, {"name", "broken"}}}});
  EXPECT_EQ(c.reply_to(2)["type"], "error");

  // Nobody sends yet: after several silence timeouts there is still no step, and nothing is invented.
  const auto quiet_until = std::chrono::steady_clock::now() + 1s;
  int waiting_states = 0;
  while (std::chrono::steady_clock::now() < quiet_until) {
    const json m = c.next_state();
    if (m.is_null()) break;
    if (m["run"] != ack["run"]) continue;
    ++waiting_states;
    EXPECT_TRUE(m["k"].is_null()) << m.dump();
    EXPECT_FALSE(m.contains("agents"));
    EXPECT_EQ(m["source_status"]["started"], false);
    EXPECT_EQ(m["source_status"]["poses"]["silent"], json({"agent1", "agent2", "target1"}));
  }
  EXPECT_GT(waiting_states, 5);  // the counts are published while it waits
  c.send({{"type", "control"}, {"id", 3}, {"action", "step"}});
  EXPECT_NE(c.reply_to(3).value("reason", "").find("waiting for a pose from every body"), std::string::npos);

  // An external mocap at 100 Hz: both agents still, a target walking; after 1 s the target goes silent.
  test::LoopbackUdp mocap;
  auto pose = [&](const char* body, double t, const Vec3& p) {
    mocap.send_to(static_cast<unsigned short>(udp), json{{"body", body}, {"t", t}, {"p", {p.x(), p.y(), p.z()}}}.dump());
  };
  std::atomic<bool> stop{false};
  std::thread sender([&] {
    for (int n = 0; n < 250 && !stop; ++n) {
      const double t = 100.0 + 0.01 * n;
      pose("agent1", t, Vec3(0, 3, 0.5));
      pose("agent2", t, Vec3(0, -3, 0.5));
      if (n < 100) pose("target1", t, Vec3(0.2 * (t - 100.0), 0, 0.5));
      std::this_thread::sleep_for(10ms);
    }
  });
  int measured = 0, unmeasured_late = 0, latest_k = -1;
  json last;
  const auto until = std::chrono::steady_clock::now() + 2.6s;
  while (std::chrono::steady_clock::now() < until) {
    const json m = c.next_state();
    if (m.is_null()) break;
    if (m["run"] != ack["run"] || m["k"].is_null()) continue;
    last = m;
    latest_k = m["k"];
    const bool used = std::find(m["flags"].begin(), m["flags"].end(), "measurement_used") != m["flags"].end();
    measured += used;
    if (m["k"].get<int>() > 30 && !used) ++unmeasured_late;  // after 1.5 s of sender time the target is gone
  }
  stop = true;
  sender.join();
  ASSERT_TRUE(last.is_object());
  std::printf("live rig: last step %d, %d states with every range, %d later ones with target 1 missing; %s\n",
              latest_k, measured, unmeasured_late, last["source_status"]["poses"].dump().c_str());
  EXPECT_GT(measured, 3);
  EXPECT_GT(latest_k, 30);       // the loop kept stepping through the silence
  EXPECT_GT(unmeasured_late, 0); // ... on missing ranges, not frozen ones
  EXPECT_GT(last["source_status"]["poses"]["used"].get<int>(), 400);
  EXPECT_EQ(last["source_status"]["poses"]["silent"], json({"target1"}));  // named, for the person at the rig
  std::filesystem::remove_all(rigs);
}

}  // namespace
}  // namespace encircle
