// Every step reaches every client (the states' "steps"), and the whole run on demand ("history"): live, replay and
// recorded input, with the errors bad arguments get (docs/protocol.md, "history").
#include "replay/mcap_log.h"
#include "server_support.h"

#include <gtest/gtest.h>

#include <array>
#include <set>

namespace encircle {
namespace {

using namespace test::server;

/// Reads a history answer whole: every part of `id`, in order, until done; the k and one series concatenated.
struct History {
  std::vector<std::int64_t> k;
  std::vector<json> as_error, radius, center_error, estimate_difference, agent1;
  std::vector<std::uint32_t> flags;
  int parts = 0, binary_parts = 0;
  std::int64_t run = -1;
  json error;
};

History read_history(Client& c, int id) {
  History h;
  for (;;) {
    const json m = c.reply_to(id);
    if (m["type"] == "error") {
      h.error = m;
      return h;
    }
    EXPECT_EQ(m["type"], "history") << m.dump().substr(0, 300);
    if (m["type"] != "history") return h;
    ++h.parts;
    h.binary_parts += c.last_was_binary();
    h.run = m["run"];
    const json& s = m["series"];
    EXPECT_EQ(m["k"].size(), s["as_error_norm"].size());
    for (const auto& k : m["k"]) h.k.push_back(k.get<std::int64_t>());
    for (const auto& v : s["as_error_norm"]) h.as_error.push_back(v);
    for (const auto& v : s["radius"]) h.radius.push_back(v);
    for (const auto& v : s["center_error_norm"]) h.center_error.push_back(v);
    for (const auto& v : s["estimate_difference"]) h.estimate_difference.push_back(v);
    for (const auto& v : s["agent_error_norms"][0]) h.agent1.push_back(v);
    for (const auto& v : s["flags"]) h.flags.push_back(v.get<std::uint32_t>());
    if (m["done"] == true) return h;
  }
}

void expect_consecutive(const std::vector<std::int64_t>& k, std::int64_t first, std::int64_t last) {
  ASSERT_FALSE(k.empty());
  EXPECT_EQ(k.front(), first);
  EXPECT_EQ(k.back(), last);
  ASSERT_EQ(k.size(), static_cast<std::size_t>(last - first + 1));
  for (std::size_t i = 1; i < k.size(); ++i) ASSERT_EQ(k[i], k[i - 1] + 1) << "at " << i;
}

TEST(StepHistory, StaysBoundedKeepsTheRecentPastWholeAndThinsTheOlder) {
  StepHistory h(1000);
  for (std::int64_t k = 0; k < 10'000; ++k) {
    StepRow r;
    r.k = k;
    h.add(r);
    ASSERT_LE(h.size(), 1000u);
  }
  EXPECT_TRUE(h.thinned());
  EXPECT_EQ(h[h.size() - 1].k, 9999);
  for (std::size_t i = 1; i < h.size(); ++i) ASSERT_LT(h[i - 1].k, h[i].k);  // in order, no repeats
  // The newest quarter of the capacity is every step.
  const std::size_t from = h.lower_bound(9999 - 249);
  EXPECT_EQ(h.size() - from, 250u);
  EXPECT_EQ(h[0].k, 0) << "the start of the run stays in the outline";
  // A step that does not go forward is ignored.
  StepRow old;
  old.k = 5;
  h.add(old);
  EXPECT_EQ(h[h.size() - 1].k, 9999);
}

TEST(StepHistory, RowsSayNoneWhereThereIsNoValue) {
  Frame f;
  f.has_truth = false;
  StepResult r;
  r.k = 3;
  r.clearance = std::numeric_limits<double>::infinity();
  r.radius = 2.0;
  const StepRow row = step_row(f, r);
  EXPECT_TRUE(std::isnan(row.clearance));
  EXPECT_TRUE(std::isnan(row.center_error_norm));
  EXPECT_TRUE(std::isnan(row.estimate_difference));
  EXPECT_FLOAT_EQ(row.radius, 2.0f);
}

TEST_F(ServerTest, AtTenTimesEveryStepReachesTheClientInTheStatesSteps) {
  const auto port = start(options());
  Client c(port);
  c.read();  // hello
  std::set<std::int64_t> seen;
  std::int64_t run = -1, newest = 0;
  for (int n = 0; n < 60; ++n) {  // about 2 s: some 200 steps at 10x
    const json s = c.next_state();
    if (run < 0) run = s["run"];
    if (s["run"] != run) break;  // a repeat: another run
    ASSERT_TRUE(s.contains("steps")) << s.dump().substr(0, 200);
    const json& st = s["steps"];
    ASSERT_EQ(st["k"].size(), st["as_error_norm"].size());
    ASSERT_EQ(st["k"].size(), st["agent_error_norms"][1].size());
    ASSERT_FALSE(st["k"].empty());
    EXPECT_EQ(st["k"].back(), s["k"]) << "the newest row is the state's own step";
    ASSERT_EQ(s["commands"].size(), 2u);
    ASSERT_EQ(s["ranges"].size(), 2u);
    ASSERT_EQ(s["ranges"][0].size(), s["targets_true"].size());  // the paper's three targets
    for (const auto& row : s["ranges"])
      for (const auto& l : row) ASSERT_TRUE(l.is_number() && l.get<double>() > 0) << s["ranges"].dump();
    EXPECT_NEAR(st["as_error_norm"].back().get<double>(), s["as_error_norm"].get<double>(), 1e-5);
    EXPECT_NEAR(st["radius"].back().get<double>(), s["radius"].get<double>(), 1e-5);
    for (const auto& k : st["k"]) seen.insert(k.get<std::int64_t>());
    seen.insert(s["k"].get<std::int64_t>());
    newest = s["k"];
  }
  ASSERT_GT(newest, 100);
  EXPECT_EQ(*seen.begin(), 0);
  EXPECT_EQ(seen.size(), static_cast<std::size_t>(newest + 1)) << "a step between two states was never sent";
}

/// Runs `scenario` at full speed to step `until`, pauses, and checks the state's run totals of sensor faults
/// against the steps the history flags (bit 8 range_frozen, 9 range_jump, 17 range_off_track); returns the totals.
std::array<std::int64_t, 3> fault_totals(unsigned short port, std::int64_t until) {
  Client c(port);
  c.read();
  json s;
  do s = c.next_state(); while (s.is_object() && s["k"].get<std::int64_t>() < until);
  EXPECT_TRUE(s.is_object()) << "no state reached step " << until;
  c.send({{"type", "control"}, {"id", 1}, {"action", "pause"}});
  c.reply_to(1);
  c.send({{"type", "control"}, {"id", 3}, {"action", "step"}});  // a state is sent for the step taken
  const std::int64_t k = c.reply_to(3)["k"];
  const json at = c.read_until([&](const json& m) { return m["type"] == "state" && m["k"] == k; });
  EXPECT_TRUE(at.is_object());
  c.send({{"type", "history"}, {"id", 2}, {"from", 0}});
  const History h = read_history(c, 2);
  EXPECT_TRUE(h.error.is_null()) << h.error.dump();
  expect_consecutive(h.k, 0, k);
  std::array<std::int64_t, 3> flagged{};
  for (const std::uint32_t bits : h.flags)
    for (int i = 0; i < 3; ++i) flagged[i] += (bits >> std::array<int, 3>{8, 9, 17}[i]) & 1u;
  const json& faults = at["sensor_faults"];
  EXPECT_EQ(faults["range_frozen_steps"], flagged[0]);
  EXPECT_EQ(faults["range_jump_steps"], flagged[1]);
  EXPECT_EQ(faults["range_off_track_steps"], flagged[2]);
  return flagged;
}

TEST_F(ServerTest, TheStatesSensorFaultsCountTheStepsTheHistoryFlags) {
  // scenarios/faults.json: agent 1's range to target 2 frozen for steps 150-189, target 3 jumping 1.5 m at 300.
  ServerOptions o = options();
  o.session.scenario = test::source_dir() + "/scenarios/faults.json";
  const auto totals = fault_totals(start(o), 320);
  EXPECT_GE(totals[0], 25);
  EXPECT_LE(totals[0], 40);
  EXPECT_GE(totals[1], 1);
  EXPECT_EQ(totals[2], 0) << "no ranges from images: none off its track";
}

TEST_F(ServerTest, TheStatesSensorFaultsCountRangesFromImagesOffTheirTracks) {
  // Markers of 0.12 m, seldom found beyond 3 m: some ranges from them fall far from their target's track.
  ServerOptions o = options();
  o.session.scenario = test::source_dir() + "/scenarios/suite/camera-small-markers.json";
  const auto totals = fault_totals(start(o), 250);
  EXPECT_GE(totals[2], 1);
}

TEST_F(ServerTest, HistoryOfALiveRunGivesEveryStepFromZero) {
  const auto port = start(options());
  Client c(port);
  c.read();
  json s;
  do s = c.next_state(); while (s["k"].get<int>() < 150);
  const json watched = s;
  Client late(port);  // a page that joins at k >= 150
  late.read();
  late.send({{"type", "history"}, {"id", 7}, {"from", 0}});
  const History h = read_history(late, 7);
  ASSERT_TRUE(h.error.is_null()) << h.error.dump();
  EXPECT_EQ(h.run, watched["run"]);
  ASSERT_GE(h.k.size(), 151u);
  expect_consecutive(h.k, 0, h.k.back());
  ASSERT_EQ(h.as_error.size(), h.k.size());
  ASSERT_EQ(h.agent1.size(), h.k.size());
  // The simulator knows the truth, so the centre error is a number at every step (the plot that drew nothing).
  for (const auto& v : h.center_error) ASSERT_TRUE(v.is_number());
  for (const auto& v : h.estimate_difference) ASSERT_TRUE(v.is_null());
  const std::size_t at = static_cast<std::size_t>(watched["k"].get<int>());
  EXPECT_NEAR(h.as_error[at].get<double>(), watched["as_error_norm"].get<double>(), 1e-5 * (1 + watched["as_error_norm"].get<double>()));
  EXPECT_NEAR(h.radius[at].get<double>(), watched["radius"].get<double>(), 1e-5 * watched["radius"].get<double>());

  // A window, and only some series.
  late.send({{"type", "history"}, {"id", 8}, {"from", 10}, {"to", 19}, {"fields", {"radius"}}});
  const json part = late.reply_to(8);
  ASSERT_EQ(part["type"], "history") << part.dump();
  EXPECT_EQ(part["done"], true);
  EXPECT_EQ(part["k"], json({10, 11, 12, 13, 14, 15, 16, 17, 18, 19}));
  EXPECT_EQ(part["series"].size(), 1u);
  EXPECT_EQ(part["series"]["radius"].size(), 10u);
}

TEST_F(ServerTest, HistoryOfAReplayIsTheWholeLogInParts) {
  const auto dir = make_logs("history");
  ServerOptions o = options_with_logs(dir);
  o.session.log = dir / "good.jsonl";
  const auto port = start(o);
  Client c(port);
  c.read();
  c.send({{"type", "history"}, {"id", 1}, {"from", 0}});
  const History h = read_history(c, 1);
  ASSERT_TRUE(h.error.is_null()) << h.error.dump();
  expect_consecutive(h.k, 0, 399);
  LogReader log(dir / "good.jsonl");
  log_format::Record rec;
  log.read(250, rec);
  EXPECT_NEAR(h.as_error[250].get<double>(), rec.result.as_error.norm(), 1e-5 * (1 + rec.result.as_error.norm()));
  EXPECT_NEAR(h.radius[250].get<double>(), rec.result.radius, 1e-5 * rec.result.radius);
  // After a seek, the history still holds the whole log.
  c.send({{"type", "control"}, {"id", 2}, {"action", "seek"}, {"value", 300}});
  ASSERT_EQ(c.reply_to(2)["type"], "ack");
  c.send({{"type", "history"}, {"id", 3}, {"from", 0}, {"to", 399}});
  const History again = read_history(c, 3);
  expect_consecutive(again.k, 0, 399);
  EXPECT_EQ(again.binary_parts, 0);
  // Compressed: the same answer, every part a binary message.
  c.send({{"type", "history"}, {"id", 4}, {"from", 0}, {"compression", "deflate"}});
  const History compressed = read_history(c, 4);
  EXPECT_EQ(compressed.binary_parts, compressed.parts);
  EXPECT_GE(compressed.parts, 1);
  EXPECT_EQ(compressed.k, h.k);
  EXPECT_EQ(compressed.as_error, h.as_error);
  EXPECT_EQ(compressed.radius, h.radius);
  EXPECT_EQ(compressed.agent1, h.agent1);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, HistoryOfRecordedInputHoldsTheDifferenceFromTheRecording) {
  const auto dir = make_logs("history_input");
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  Client c(port);
  c.read();
  ASSERT_EQ(select_log(c, 1, "good.jsonl", "recorded_input")["type"], "ack");
  c.send({{"type", "control"}, {"id", 2}, {"action", "play"}});
  json s;
  do s = c.next_state(); while (s["k"].is_null() || s["k"].get<int>() < 60);
  c.send({{"type", "history"}, {"id", 3}, {"from", 0}});
  const History h = read_history(c, 3);
  ASSERT_TRUE(h.error.is_null()) << h.error.dump();
  ASSERT_GE(h.k.size(), 61u);
  expect_consecutive(h.k, 0, h.k.back());
  // The same gains on the same measurements: the recomputation agrees with the recording.
  for (const auto& v : h.estimate_difference) {
    ASSERT_TRUE(v.is_number());
    EXPECT_LT(v.get<double>(), 1e-6);
  }
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, BadHistoryArgumentsGetErrorsThatSayWhatIsWrong) {
  const auto port = start(options());
  Client c(port);
  c.read();
  auto reason = [&](json cmd, int id) {
    cmd["type"] = "history";
    cmd["id"] = id;
    c.send(cmd);
    const json e = c.reply_to(id);
    EXPECT_EQ(e["type"], "error") << e.dump();
    return e.value("reason", std::string());
  };
  EXPECT_NE(reason(json::object(), 1).find("history needs \"from\""), std::string::npos);
  EXPECT_NE(reason({{"from", -1}}, 2).find("\"from\""), std::string::npos);
  EXPECT_NE(reason({{"from", 1.5}}, 3).find("\"from\""), std::string::npos);
  EXPECT_NE(reason({{"from", 10}, {"to", 5}}, 4).find("\"to\""), std::string::npos);
  EXPECT_NE(reason({{"from", 0}, {"fields", {"radius", "bogus"}}}, 5).find("unknown series \"bogus\""), std::string::npos);
  EXPECT_NE(reason({{"from", 0}, {"fields", json::array()}}, 6).find("fields"), std::string::npos);
  EXPECT_NE(reason({{"from", 0}, {"extra", 1}}, 7).find("extra"), std::string::npos);
  EXPECT_NE(reason({{"from", 0}, {"compression", "gzip"}}, 9).find("\"compression\" is \"deflate\""), std::string::npos);
  EXPECT_NE(reason({{"from", 0}, {"compression", true}}, 10).find("compression"), std::string::npos);
  // Beyond the run: an empty answer, done.
  c.send({{"type", "history"}, {"id", 8}, {"from", 1000000}});
  const json empty = c.reply_to(8);
  EXPECT_EQ(empty["type"], "history");
  EXPECT_EQ(empty["done"], true);
  EXPECT_TRUE(empty["k"].empty());
  // The server goes on.
  EXPECT_TRUE(c.next_state().is_object());
}

TEST_F(ServerTest, AWatcherWithoutTheTokenMayAskHistory) {
  ServerOptions o = options();
  o.control_token = "secret";
  const auto port = start(o);
  Client c(port);
  c.read();
  c.next_state();
  c.send({{"type", "history"}, {"id", 1}, {"from", 0}, {"to", 0}});
  const json m = c.reply_to(1);
  EXPECT_EQ(m["type"], "history") << m.dump();
  EXPECT_EQ(m["k"], json({0}));
}

TEST_F(ServerTest, ALogOfTheLogsFolderDownloadsWholeAndNothingElseDoes) {
  const auto dir = make_logs("download");
  std::filesystem::create_symlink("/etc/hostname", dir / "outside.jsonl");
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  const HttpResult got = http_get(port, "/api/logs/good.jsonl");
  ASSERT_EQ(got.status, 200) << got.body;
  EXPECT_EQ(got.content_type, "application/x-ndjson");
  std::ifstream in(dir / "good.jsonl", std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(got.body, bytes);
  for (const char* bad : {"/api/logs/notalog.txt", "/api/logs/..%2Fgood.jsonl", "/api/logs/%2Fetc%2Fpasswd",
                          "/api/logs/outside.jsonl", "/api/logs/missing.jsonl", "/api/logs/", "/api/logs/a/b.jsonl"})
    EXPECT_EQ(http_get(port, bad).status, 404) << bad;
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, AnMcapLogUploadsReplaysWholeAndDownloadsAsTheJsonLinesOneDoes) {
  const auto dir = make_logs("mcap");
  const auto exported = std::filesystem::temp_directory_path() / ("encircle_history_" + std::to_string(::getpid()) + ".mcap");
  std::filesystem::remove(exported);
  export_log(LogReader(dir / "good.jsonl"), exported, mcap::Compression::zstd);
  std::ifstream in(exported, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ServerOptions o = options_with_logs(dir);
  const auto port = start(o);
  // A damaged copy is refused with the offset of what is wrong, and not kept.
  std::string damaged = bytes;
  damaged[damaged.find("zstd") + 40] ^= 0x33;
  const HttpResult refused = http_post(port, "/api/logs?name=damaged.mcap", damaged);
  EXPECT_EQ(refused.status, 400) << refused.body;
  EXPECT_NE(refused.body.find("offset"), std::string::npos) << refused.body;
  EXPECT_FALSE(std::filesystem::exists(dir / "damaged.mcap"));
  const HttpResult up = http_post(port, "/api/logs?name=flight.mcap", bytes);
  ASSERT_EQ(up.status, 201) << up.body;
  EXPECT_NE(up.body.find("\"frames\":400"), std::string::npos) << up.body;
  Client c(port);
  c.read();
  ASSERT_EQ(select_log(c, 1, "flight.mcap", "replay")["type"], "ack");
  c.send({{"type", "history"}, {"id", 2}, {"from", 0}});
  const History h = read_history(c, 2);
  ASSERT_TRUE(h.error.is_null()) << h.error.dump();
  expect_consecutive(h.k, 0, 399);
  log_format::Record rec;
  LogReader(dir / "good.jsonl").read(250, rec);
  EXPECT_NEAR(h.radius[250].get<double>(), rec.result.radius, 1e-5 * rec.result.radius);
  const HttpResult got = http_get(port, "/api/logs/flight.mcap");
  ASSERT_EQ(got.status, 200);
  EXPECT_EQ(got.content_type, "application/x-mcap");
  EXPECT_EQ(got.body, bytes);
  std::filesystem::remove(exported);
  std::filesystem::remove_all(dir);
}

TEST_F(ServerTest, ALogDownloadNeedsTheTokenWhenTheServerHasOne) {
  const auto dir = make_logs("download_token");
  ServerOptions o = options_with_logs(dir);
  o.control_token = "secret";
  const auto port = start(o);
  EXPECT_EQ(http_get(port, "/api/logs/good.jsonl").status, 403);
  EXPECT_EQ(http_get(port, "/api/logs/good.jsonl?token=wrong").status, 403);
  EXPECT_EQ(http_get(port, "/api/logs/good.jsonl?token=secret").status, 200);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace encircle
