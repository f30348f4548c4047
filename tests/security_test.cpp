// What a hostile client tries against `encircle serve` (docs/reliability.md, "Hostile clients"): each test is one
// finding, reproduced on loopback as a web page or a script would, failing before its fix.
#include "server_support.h"

#include <filesystem>
#include <fstream>

namespace encircle {
namespace {

using namespace test::server;
namespace fs = std::filesystem;

using HostileClient = ServerTest;

/// A log of `run` with its header's `dt` replaced by `dt` (JSON text), in `dir`.
fs::path log_with_dt(const fs::path& dir, const std::string& name, const std::string& dt) {
  std::ifstream in(dir / "good.jsonl");
  std::string header, line, rest;
  std::getline(in, header);
  while (std::getline(in, line)) rest += line + "\n";
  json h = json::parse(header);
  h["dt"] = json::parse(dt);
  std::ofstream(dir / name) << h.dump() << "\n" << rest;
  return dir / name;
}

TEST_F(HostileClient, CommandsOfTheWrongShapeAreAnsweredAndTheServerGoesOn) {
  const auto port = start(options());
  Client c(port);
  c.read();
  // Each of these once threw out of the session thread (a key of the wrong type) and ended the process.
  const json sources[] = {{{"kind", 5}}, {{"kind", "log"}, {"name", "x.jsonl"}, {"mode", 7}},
                          {{"kind", "scenario"}, {"name", 5}}, {{"kind", nullptr}}, {{"kind", {1, 2}}}};
  int id = 1;
  for (const json& source : sources) {
    c.send({{"type", "select_source"}, {"id", id}, {"source", source}});
    const json e = c.reply_to(id);
    EXPECT_EQ(e["type"], "error") << source.dump() << " " << e.dump();
    ++id;
  }
  const int k = c.next_state()["k"];
  EXPECT_TRUE(c.read_until([k](const json& m) { return m["type"] == "state" && m["k"].get<int>() > k + 3; }).is_object());
}

TEST_F(HostileClient, ALogWithAStepIntervalOfFiveEMinus324IsRefusedNotReplayed) {
  const auto dir = make_logs("dt");
  log_with_dt(dir, "tiny-dt.jsonl", "5e-324");
  ServerOptions o = options();
  o.session.logs_dir = dir;
  const auto port = start(o);
  Client c(port);
  c.read();
  // Once accepted: replaying it with loop on and play computed a frame index from inf and ended the server.
  c.send({{"type", "select_source"}, {"id", 1}, {"source", {{"kind", "log"}, {"name", "tiny-dt.jsonl"}}}});
  const json e = c.reply_to(1);
  ASSERT_EQ(e["type"], "error") << e.dump();
  EXPECT_NE(e["reason"].get<std::string>().find("tiny-dt.jsonl:1: header.dt: 4.94066e-324 s per step is outside"),
            std::string::npos) << e.dump();
  // The same file as an upload gets the same reason.
  std::ifstream in(dir / "tiny-dt.jsonl");
  const std::string body((std::istreambuf_iterator<char>(in)), {});
  const HttpResult up = http_post(port, "/api/logs?name=again.jsonl", body);
  EXPECT_EQ(up.status, 400) << up.body;
  EXPECT_NE(up.body.find("again.jsonl:1: header.dt"), std::string::npos) << up.body;
  // A good log replays with loop on at 20x, and the server is still there.
  c.send({{"type", "select_source"}, {"id", 2}, {"source", {{"kind", "log"}, {"name", "good.jsonl"}}}});
  ASSERT_EQ(c.reply_to(2)["type"], "ack");
  c.send({{"type", "control"}, {"id", 3}, {"action", "loop"}, {"value", true}});
  c.send({{"type", "control"}, {"id", 4}, {"action", "speed"}, {"value", 20}});
  c.send({{"type", "control"}, {"id", 5}, {"action", "seek"}, {"time", 1e300}});
  EXPECT_EQ(c.reply_to(5)["type"], "ack");
  c.send({{"type", "control"}, {"id", 6}, {"action", "play"}});
  EXPECT_EQ(c.reply_to(6)["type"], "ack");
  EXPECT_TRUE(c.next_state().is_object());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace encircle
