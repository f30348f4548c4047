// What a hostile client tries against `encircle serve` (docs/reliability.md, "Hostile clients"): each test is one
// finding, reproduced on loopback as a web page or a script would, failing before its fix.
#include "server/http_policy.h"
#include "sensors/rig_source.h"
#include "server/source_catalog.h"
#include "server_support.h"

#include <atomic>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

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
  ServerOptions o = options_with_logs(dir);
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

std::string get_with_host(const std::string& host) {
  return "GET / HTTP/1.1\r\nHost: " + host + "\r\nConnection: close\r\n\r\n";
}

TEST_F(HostileClient, ARebindingNameIsRefusedOnEveryRouteAndTheServersOwnNamesWork) {
  ServerOptions o = options();
  o.allowed_hosts = {"encircle.lan"};
  const auto port = start(o);
  const std::string p = ":" + std::to_string(port);
  // A page on evil.example whose name was rebound to 127.0.0.1 sends Host and Origin of its own name: once it got a
  // commanding WebSocket and could upload.
  EXPECT_EQ(raw_http(port, get_with_host("evil.example" + p)).status, 403);
  EXPECT_THROW(Client(port, "/ws", "http://evil.example" + p, true, "evil.example" + p), boost::system::system_error);
  const std::string upload = "POST /api/logs?name=x.jsonl HTTP/1.1\r\nHost: evil.example" + p +
                             "\r\nOrigin: http://evil.example" + p + "\r\nContent-Length: 5\r\n\r\nhello";
  const HttpResult refused = raw_http(port, upload);
  EXPECT_EQ(refused.status, 403);
  EXPECT_NE(refused.body.find("does not answer to the name \"evil.example" + p + "\""), std::string::npos) << refused.body;
  for (const std::string& bad : {std::string("evil.example"), "127.0.0.1.evil.example" + p, "localhost.evil" + p, "10.0.0.1" + p,
                                "[::2]" + p, std::string("127.0.0.1:99999"), std::string("a b"), std::string("::1")})
    EXPECT_EQ(raw_http(port, get_with_host(bad)).status, 403) << bad;
  EXPECT_EQ(raw_http(port, "GET / HTTP/1.1\r\nConnection: close\r\n\r\n").status, 400) << "no Host";
  for (const std::string& good : {"127.0.0.1" + p, "localhost" + p, "LOCALHOST" + p, "[::1]" + p, std::string("127.0.0.1"),
                                 "encircle.lan" + p})
    EXPECT_EQ(raw_http(port, get_with_host(good)).status, 200) << good;
  Client named(port, "/ws", "http://encircle.lan" + p, true, "encircle.lan" + p);
  EXPECT_EQ(named.read()["type"], "hello");
}

TEST(HttpPolicy, AServerListeningOnEveryAddressAnswersToAnyAddressButNoOtherName) {
  http_policy::Policy any;
  any.listen_host = "0.0.0.0";
  EXPECT_TRUE(http_policy::host_allowed(any, "192.168.1.20:8080"));
  EXPECT_TRUE(http_policy::host_allowed(any, "[fe80::1]:8080"));
  EXPECT_FALSE(http_policy::host_allowed(any, "printer.local:8080"));
  http_policy::Policy one;
  one.listen_host = "192.168.1.20";
  EXPECT_TRUE(http_policy::host_allowed(one, "192.168.1.20"));
  EXPECT_FALSE(http_policy::host_allowed(one, "192.168.1.21"));
  EXPECT_EQ(http_policy::host_name("[::0001]:80"), "::1");
  EXPECT_EQ(http_policy::host_name("Example.COM."), "example.com");
  EXPECT_EQ(http_policy::host_name("a:b:c"), "");
}

/// A rigs folder with a rig that listens on every address and one that stays on loopback.
fs::path network_rigs(const std::string& tag) {
  const auto dir = fs::temp_directory_path() / ("encircle_rigs_" + tag + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string body = R"(, "dt": 0.1, "agents": ["agent1", "agent2"], "targets": ["target1"],
      "center_estimate": [0, 0, 0.5]})";
  std::ofstream(dir / "lan.json") << R"({"type": "pose_stream", "listen": "0.0.0.0:0")" << body;
  std::ofstream(dir / "loop.json") << R"({"type": "pose_stream", "listen": "127.0.0.1:0")" << body;
  std::ofstream(dir / "tellos.json") << R"({"type": "pose_stream", "listen": "127.0.0.1:0", "commands":
      {"format": "tello", "tellos": ["192.168.10.11:8889", "127.0.0.1:8889"]})" << body;
  return dir;
}

TEST_F(HostileClient, ARigThatReachesOtherMachinesStartsOnlyOnTheOperatorsWord) {
  const auto dir = network_rigs("net");
  ServerOptions o = options();
  o.session.rigs_dir = dir;
  const auto port = start(o);
  Client c(port);
  const json hello = c.read();
  std::map<std::string, json> rigs;
  for (const auto& s : hello["sources"])
    if (s["kind"] == "rig") rigs[s["name"]] = s;
  ASSERT_EQ(rigs.size(), 3u) << hello["sources"].dump();
  EXPECT_FALSE(rigs["lan"]["may_start"]) << rigs["lan"].dump();
  EXPECT_EQ(rigs["lan"]["network"], json({"listens on 0.0.0.0:0"}));
  EXPECT_FALSE(rigs["tellos"]["may_start"]);
  EXPECT_EQ(rigs["tellos"]["network"], json({"sends commands to 192.168.10.11:8889"}));
  EXPECT_TRUE(rigs["loop"]["may_start"]);
  // Once any client that could command picked the Tello rig, and the server sent "command" to 192.168.10.11.
  for (const char* name : {"lan", "tellos"}) {
    c.send({{"type", "select_source"}, {"id", 1}, {"source", {{"kind", "rig"}, {"name", name}}}});
    const json e = c.reply_to(1);
    ASSERT_EQ(e["type"], "error") << name;
    EXPECT_NE(e["reason"].get<std::string>().find("starts only when the operator allows it (serve --rig FILE, or "
                                                  "--allow-network-rigs)"), std::string::npos) << e.dump();
  }
  c.send({{"type", "select_source"}, {"id", 2}, {"source", {{"kind", "rig"}, {"name", "loop"}}}});
  EXPECT_EQ(c.reply_to(2)["type"], "ack");
  server_->stop();
  server_.reset();
  // The operator's word: the rig named on the command line, or every rig with --allow-network-rigs.
  o.session.rig = dir / "lan.json";
  const auto named = start(o);
  Client d(named);
  const json h2 = d.read();
  EXPECT_EQ(h2["source"]["name"], "lan");
  server_->stop();
  server_.reset();
  o.session.rig.clear();
  o.session.allow_network_rigs = true;
  const auto allowed = start(o);
  Client e(allowed);
  e.read();
  e.send({{"type", "select_source"}, {"id", 3}, {"source", {{"kind", "rig"}, {"name", "lan"}}}});
  EXPECT_EQ(e.reply_to(3)["type"], "ack");
  fs::remove_all(dir);
}

TEST(ShippedRigs, NoneInTheDefaultFolderReachesBeyondThisMachine) {
  for (const auto& entry : fs::directory_iterator(test::source_dir() + "/rigs")) {
    if (entry.path().extension() != ".json") continue;
    EXPECT_TRUE(network_reach(load_rig(entry.path())).empty()) << entry.path();
  }
  EXPECT_FALSE(network_reach(load_rig(test::source_dir() + "/docs/examples/tello-pair.json")).empty());
}

std::string upload_head(const std::string& target, std::uint64_t length, bool expect_continue) {
  return "POST " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: " + std::to_string(length) + "\r\n" +
         (expect_continue ? "Expect: 100-continue\r\n" : "") + "\r\n";
}

TEST_F(HostileClient, AnUploadIsDecidedFromItsHeadBeforeItsBodyIsRead) {
  const auto dir = make_logs("head");
  ServerOptions o = options_with_logs(dir);
  o.control_token = "secret";
  const auto port = start(o);
  // Only the head is sent: once the server read 63 MB per upload before it looked at the token.
  const auto t0 = std::chrono::steady_clock::now();
  const HttpResult no_token = raw_http(port, upload_head("/api/logs?name=a.jsonl", 63u << 20, false));
  EXPECT_EQ(no_token.status, 403) << no_token.body;
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s) << "answered from the head, not after a body";
  EXPECT_EQ(raw_http(port, upload_head("/api/logs?name=..%2Fx.jsonl&token=secret", 10, true)).status, 400);
  EXPECT_EQ(raw_http(port, upload_head("/api/logs?name=good.jsonl&token=secret", 10, true)).status, 409);
  EXPECT_EQ(raw_http(port, upload_head("/api/logs?name=big.jsonl&token=secret", 65u << 20, true)).status, 413);
  EXPECT_EQ(raw_http(port, "POST /api/logs?name=c.jsonl&token=secret HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                           "Transfer-Encoding: chunked\r\n\r\n").status, 411);

  // An accepted one: "100 Continue" once everything is decided, then the body streams into a dot file of the
  // logs folder (never into memory), and the log appears under its name.
  std::ifstream in(dir / "good.jsonl");
  const std::string body((std::istreambuf_iterator<char>(in)), {});
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect({net::ip::make_address("127.0.0.1"), port});
  set_timeouts(s, 5s);
  net::write(s, net::buffer(upload_head("/api/logs?name=new.jsonl&token=secret", body.size(), true)));
  EXPECT_EQ(read_raw_response(s).status, 100);
  net::write(s, net::buffer(body.data(), body.size() / 2));
  bool streaming = false;
  for (int i = 0; i < 200 && !streaming; ++i) {
    for (const auto& e : fs::directory_iterator(dir))
      streaming |= e.path().filename().string().rfind(".new.jsonl.upload-", 0) == 0 && fs::file_size(e.path()) > 0;
    if (!streaming) std::this_thread::sleep_for(10ms);
  }
  EXPECT_TRUE(streaming) << "half the body is on disk while the rest is on its way";
  net::write(s, net::buffer(body.data() + body.size() / 2, body.size() - body.size() / 2));
  const HttpResult stored = read_raw_response(s);
  EXPECT_EQ(stored.status, 201) << stored.body;
  EXPECT_TRUE(fs::exists(dir / "new.jsonl"));
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_EQ(e.path().filename().string().find(".upload-"), std::string::npos);
  fs::remove_all(dir);
}

TEST_F(HostileClient, MalformedRequestsGetA400AndDotPathsAndPackageFilesAreNotServed) {
  const auto port = start(options());
  const std::string host = "Host: 127.0.0.1\r\n";
  for (const std::string& bad : std::vector<std::string>{"POST / HTTP/1.1\r\n" + host + "Content-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\nhello",
                                "POST / HTTP/1.1\r\n" + host + "Content-Length: 5\r\nContent-Length: 6\r\n\r\nhello!",
                                "GET / HTTP/1.1\n" + host.substr(0, host.size() - 2) + "\n\n",
                                "GET / HTTP/1.1\r\n" + host + std::string("X-Nul: a\0b\r\n\r\n", 13),
                                std::string("G\x01T / HTTP/1.1\r\n") + host + "\r\n"}) {
    const HttpResult r = raw_http(port, bad);
    EXPECT_EQ(r.status, 400) << bad;
    EXPECT_NE(r.body.find("bad request: "), std::string::npos) << r.body;
  }
  for (const char* path : {"/./package.json", "/./node_modules/ws/package.json", "/./node_modules/uplot/package.json",
                           "/vendor/uplot/./uPlot.iife.min.js", "/.gitignore", "/vendor/uplot/../../package-lock.json",
                           "/package-lock.json", "/node_modules/playwright-core/package.json", "/app.js/."})
    EXPECT_EQ(http_get(port, path).status, 404) << path;
  EXPECT_EQ(http_get(port, "//app.js").status, 200);
  EXPECT_EQ(http_get(port, "/vendor/uplot/uPlot.min.css").status, 200);
}

TEST_F(HostileClient, CloseCodesThatRfc6455ForbidsAreNotEchoed) {
  const auto port = start(options());
  for (const std::uint16_t code : {std::uint16_t(5000), std::uint16_t(65535), std::uint16_t(1005), std::uint16_t(999)}) {
    Client c(port);
    c.read();
    c.close_with(code);
    EXPECT_NE(c.close_reason().code, code) << code;
  }
  Client good(port);
  good.read();
  good.close_with(4000);  // private use: a valid code, echoed
  EXPECT_EQ(good.close_reason().code, 4000);
}

TEST_F(HostileClient, APercentEncodedTokenInTheUrlIsDecoded) {
  ServerOptions o = options();
  o.control_token = "t/k n+&";
  const auto port = start(o);
  Client encoded(port, "/ws?token=t%2Fk%20n%2B%26");
  EXPECT_TRUE(encoded.read()["can_control"]);
  Client wrong(port, "/ws?token=t/k%20n");
  EXPECT_FALSE(wrong.read()["can_control"]);
  Client bad_escape(port, "/ws?token=%zz");
  EXPECT_FALSE(bad_escape.read()["can_control"]);
}

TEST_F(HostileClient, WatchersFloodingListCannotStarveAnotherClientsStates) {
  const auto dir = fs::temp_directory_path() / ("encircle_catalogue_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::copy_file(test::source_dir() + "/scenarios/paper.json", dir / "paper.json");
  ServerOptions o = options();
  o.session.scenarios_dir = dir;
  o.control_token = "secret";  // watchers may list without it
  const auto port = start(o);
  {
    // A list costs 5 of a client's 100-unit burst: 20 at once, the rest refused, where once all 30 re-parsed every
    // scenario and rig on the loop's thread.
    Client w(port);
    w.read();
    for (int i = 0; i < 30; ++i) w.send({{"type", "list"}, {"id", i}});
    int acks = 0, limited = 0;
    while (acks + limited < 30) {
      const json m = w.read_until([](const json& m) { return m["type"] == "ack" || m["type"] == "error"; });
      ASSERT_TRUE(m.is_object());
      (m["type"] == "ack" ? acks : limited) += 1;
    }
    EXPECT_GE(acks, 20);
    EXPECT_LE(acks, 25);
    EXPECT_GE(limited, 5);
  }
  Client normal(port);
  normal.read();
  std::atomic<bool> stop{false};
  std::vector<std::thread> watchers;
  for (int t = 0; t < 20; ++t)
    watchers.emplace_back([&] {
      Client w(port, "/ws", "", true);
      w.read();
      for (int i = 0; !stop.load(); ++i) {
        w.send({{"type", "list"}, {"id", i}});
        w.read();
      }
    });
  const int k0 = normal.next_state()["k"];
  const auto t0 = std::chrono::steady_clock::now();
  int states = 0, k1 = k0;
  while (std::chrono::steady_clock::now() - t0 < 1500ms) {
    const json st = normal.next_state();
    ASSERT_TRUE(st.is_object()) << "the normal client stopped getting states";
    k1 = st["k"];
    ++states;
  }
  stop = true;
  for (auto& w : watchers) w.join();
  if (!test::kSanitized) {
    EXPECT_GE(states, 25) << "states in 1.5 s during the flood (30 a second undisturbed)";
    EXPECT_GE(k1 - k0, 75) << "steps in 1.5 s at 10x (150 undisturbed)";
  }
  // The catalogue is read again when a file changes: a new scenario is listed without a restart.
  fs::copy_file(test::source_dir() + "/scenarios/paper-drift.json", dir / "drift.json");
  std::this_thread::sleep_for(SourceCatalog::kFreshFor + 50ms);
  normal.send({{"type", "list"}, {"id", 99}});
  const json listed = normal.reply_to(99);
  ASSERT_EQ(listed["type"], "ack") << listed.dump();
  bool found = false;
  for (const auto& e : listed["sources"]) found |= e["name"] == "drift";
  EXPECT_TRUE(found) << listed.dump();
  fs::remove_all(dir);
}

TEST_F(HostileClient, TheLogsFolderHasAQuotaAndNewRecordingsARate) {
  const auto dir = make_logs("quota");  // good.jsonl and notalog.jsonl
  ServerOptions o = options_with_logs(dir);
  o.session.log_quota.max_files = 2;
  const auto port = start(o);
  Client c(port);
  c.read();
  c.send({{"type", "control"}, {"id", 1}, {"action", "record"}, {"value", true}});
  const json refused = c.reply_to(1);
  ASSERT_EQ(refused["type"], "error") << refused.dump();
  EXPECT_EQ(refused["reason"], "cannot record: the logs folder holds 2 logs, its limit (serve --logs-max-files); delete some");
  const HttpResult up = raw_http(port, upload_head("/api/logs?name=more.jsonl", 1000, true));
  EXPECT_EQ(up.status, 507) << up.body;
  EXPECT_NE(up.body.find("the logs folder holds 2 logs"), std::string::npos) << up.body;
  server_->stop();
  server_.reset();

  // Byte quota: a recording stops when the folder reaches it, with the reason, and the loop goes on.
  o.session.log_quota = {};
  o.session.log_quota.max_bytes = fs::file_size(dir / "good.jsonl") + 200'000;
  o.session.speed = 0;  // as fast as possible: the quota is reached within a second
  o.session.repeat = false;
  o.session.scenario = test::source_dir() + "/bench/paper-long.json";
  const auto p2 = start(o);
  Client d(p2);
  d.read();
  d.send({{"type", "control"}, {"id", 2}, {"action", "record"}, {"value", true}});
  EXPECT_EQ(d.reply_to(2)["type"], "ack");
  const json stopped = d.read_until([](const json& m) { return m["type"] == "event" && m["event"] == "recording" && m["state"] == "stopped"; }, 20000);
  ASSERT_TRUE(stopped.is_object());
  EXPECT_NE(stopped["reason"].get<std::string>().find("the logs folder reached its"), std::string::npos) << stopped.dump();
  // A state serialised before the stop may still be on its way (events go first): the next few say null.
  EXPECT_TRUE(d.read_until([](const json& m) { return m["type"] == "state" && m["recording"].is_null(); }, 50).is_object());
  std::uintmax_t total = 0;
  for (const auto& e : fs::directory_iterator(dir)) total += fs::file_size(e.path());
  EXPECT_LE(total, o.session.log_quota.max_bytes + 64 * 1024) << "within the quota, give or take one flush";
  fs::remove_all(dir);
}

TEST_F(HostileClient, RecordAndRepeatAtFullSpeedWritesNewFilesAtTheirRateOnly) {
  const auto dir = fs::temp_directory_path() / ("encircle_rate_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ServerOptions o = options();
  o.session.record_dir = dir;
  o.session.speed = 0;  // --record --repeat --speed 0 once wrote 131 files a second
  o.session.recordings_per_minute = 3;
  const auto port = start(o);
  Client c(port);
  c.read();
  std::this_thread::sleep_for(1500ms);
  server_->stop();
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir)) files += e.path().extension() == ".jsonl";
  EXPECT_GE(files, 1u);
  EXPECT_LE(files, 3u);
  fs::remove_all(dir);
}

TEST_F(HostileClient, ARecordingWhoseFolderIsRemovedStopsWithTheReasonAndTheLoopGoesOn) {
  const auto dir = fs::temp_directory_path() / ("encircle_gone_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ServerOptions o = options();
  o.session.record_dir = dir;
  const auto port = start(o);
  Client c(port);
  c.read();
  const json st = c.read_until([](const json& m) { return m["type"] == "state" && !m["recording"].is_null(); });
  ASSERT_TRUE(st.is_object());
  fs::remove_all(dir);  // once: the server wrote on into the deleted file and recording.lines kept growing
  const json stopped = c.read_until([](const json& m) { return m["type"] == "event" && m["event"] == "recording" && m["state"] == "stopped"; });
  ASSERT_TRUE(stopped.is_object());
  EXPECT_NE(stopped["reason"].get<std::string>().find("the file was deleted (or its folder removed) while recording"),
            std::string::npos) << stopped.dump();
  const json after = c.read_until([](const json& m) { return m["type"] == "state" && m["recording"].is_null(); }, 50);
  ASSERT_TRUE(after.is_object()) << "state.recording stays set";
  const int k = after["k"];
  EXPECT_TRUE(c.read_until([k](const json& m) { return m["type"] == "state" && m["k"].get<int>() > k + 5; }).is_object());
}

TEST_F(HostileClient, MessagesNameFilesByTheirFolderNeverByTheServersPaths) {
  const auto logs = make_logs("paths");
  const auto outside = fs::temp_directory_path() / ("encircle_outside_" + std::to_string(::getpid()) + ".jsonl");
  fs::copy_file(logs / "good.jsonl", outside, fs::copy_options::overwrite_existing);
  fs::create_symlink(outside, logs / "link.jsonl");
  const auto scenarios = fs::temp_directory_path() / ("encircle_scn_" + std::to_string(::getpid()));
  fs::remove_all(scenarios);
  fs::create_directories(scenarios);
  fs::copy_file(test::source_dir() + "/scenarios/paper.json", scenarios / "paper.json");
  std::ofstream(scenarios / "broken.json") << R"({"steps": 10, "agents": [[0, 3, 0.5]]})";
  ServerOptions o = options();
  o.session.logs_dir = logs;
  o.session.scenarios_dir = scenarios;
  o.session.scenario = scenarios / "paper.json";
  const auto port = start(o);
  Client c(port);
  const std::string hello = c.read().dump();
  EXPECT_EQ(hello.find(scenarios.string()), std::string::npos) << hello;
  EXPECT_EQ(hello.find(logs.string()), std::string::npos) << hello;
  auto reason = [&](int id, const json& source) {
    c.send({{"type", "select_source"}, {"id", id}, {"source", source}});
    const json e = c.reply_to(id);
    EXPECT_EQ(e["type"], "error") << e.dump();
    return e.value("reason", "");
  };
  EXPECT_EQ(reason(1, {{"kind", "scenario"}, {"name", "nope"}}), "no scenario \"nope\" in the scenarios folder");
  const std::string broken = reason(2, {{"kind", "scenario"}, {"name", "broken"}});
  EXPECT_EQ(broken.rfind("broken.json: agents: ", 0), 0u) << broken;
  EXPECT_EQ(reason(3, {{"kind", "log"}, {"name", "notalog.jsonl"}}).rfind("notalog.jsonl:1: not an encircle log", 0), 0u);
  // A link in the logs folder to a log elsewhere is listed with the reason and never replayed (it once was).
  EXPECT_EQ(reason(4, {{"kind", "log"}, {"name", "link.jsonl"}}),
            "link.jsonl is a link to a file outside the logs folder; it is not served");
  c.send({{"type", "list"}, {"id", 5}});
  const json list = c.reply_to(5);
  bool flagged = false;
  for (const auto& e : list["sources"])
    flagged |= e["name"] == "link.jsonl" && e.value("error", "") == "a link to a file outside the logs folder";
  EXPECT_TRUE(flagged) << list.dump();
  fs::remove_all(logs);
  fs::remove_all(scenarios);
  fs::remove(outside);
}

TEST_F(HostileClient, AFloodOfBadRequestsWritesAFewLinesASecondToStderr) {
  const auto port = start(options());
  // stderr into a file for the length of the flood (the test's own output goes to stdout).
  const auto file = fs::temp_directory_path() / ("encircle_stderr_" + std::to_string(::getpid()));
  std::fflush(stderr);
  const int saved = ::dup(2);
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  ::dup2(fd, 2);
  ::close(fd);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 1000; ++i) {
    net::io_context ioc;
    tcp::socket s(ioc);
    s.connect({net::ip::make_address("127.0.0.1"), port});
    net::write(s, net::buffer(std::string("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Half: ")));
    s.shutdown(tcp::socket::shutdown_send);  // a request cut off mid-header: "http read: partial message"
    char b;
    boost::system::error_code ec;
    s.read_some(net::buffer(&b, 1), ec);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::this_thread::sleep_for(100ms);
  std::fflush(stderr);
  ::dup2(saved, 2);
  ::close(saved);
  std::ifstream in(file);
  int lines = 0;
  for (std::string line; std::getline(in, line);) lines += line.find("http read") != std::string::npos;
  fs::remove(file);
  EXPECT_GE(lines, 1);
  EXPECT_LE(lines, 10 * (static_cast<int>(seconds) + 2)) << lines << " lines in " << seconds << " s";
}

}  // namespace
}  // namespace encircle
