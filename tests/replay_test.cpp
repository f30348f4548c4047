// Logs: written, read back bit for bit, indexed, replayed, and used again as recorded range input.
#include "json/json_read.h"
#include "replay/log_reader.h"
#include "replay/log_writer.h"
#include "replay/player_clock.h"
#include "replay/recorded_source.h"
#include "replay/recorder.h"
#include "replay/run_log.h"
#include "simulation_support.h"

#include <csignal>
#include <cstring>
#include <sys/resource.h>
#include <sys/wait.h>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

namespace encircle {
namespace {

namespace fs = std::filesystem;

fs::path temp_path(const std::string& name) {
  const auto p = fs::temp_directory_path() / ("encircle_replay_" + std::to_string(::getpid()) + "_" + name);
  fs::remove(p);
  return p;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
#define EXPECT_BITS(a, b) EXPECT_TRUE(same_bits(a, b)) << #a << " = " << (a) << " vs " << (b)
void expect_bits(const Vec3& a, const Vec3& b) {
  for (int i = 0; i < 3; ++i) EXPECT_BITS(a[i], b[i]);
}

Scenario noisy_paper() {
  Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  s.noise.range_sigma = 0.02;
  s.noise.dropout = 0.1;  // missing ranges become nulls in the log
  s.noise.displacement_sigma = 0.001;
  return s;
}

struct Written { std::vector<Frame> frames; std::vector<StepResult> results; };

/// Runs `s` for `steps` and writes the log to `path`, keeping what was written.
Written write_log(const Scenario& s, std::int64_t steps, const fs::path& path) {
  LogWriter w;
  EXPECT_TRUE(w.open(path)) << w.error();
  EXPECT_TRUE(w.write(log_format::header(log_format::simulation_header(s, s.noise.seed, "test"))));
  Written out;
  test::run_closed_loop(s, steps, [&](const Frame& f, const StepResult& r) {
    EXPECT_TRUE(w.write(log_format::frame(f, r, {})));
    out.frames.push_back(f);
    out.results.push_back(r);
  });
  w.close();
  EXPECT_TRUE(w.error().empty()) << w.error();
  return out;
}

void expect_same(const Frame& a, const Frame& b, const StepResult& ra, const StepResult& rb) {
  EXPECT_EQ(a.k, b.k);
  EXPECT_BITS(a.t, b.t);
  for (int i = 0; i < 2; ++i) {
    expect_bits(a.agents[i], b.agents[i]);
    expect_bits(a.displacements[i], b.displacements[i]);
    expect_bits(a.agents_true[i], b.agents_true[i]);
    expect_bits(ra.commands[i], rb.commands[i]);
    expect_bits(ra.agent_errors[i], rb.agent_errors[i]);
  }
  ASSERT_EQ(a.ranges.size(), b.ranges.size());
  for (std::size_t i = 0; i < a.ranges.size(); ++i) {
    EXPECT_EQ(a.range_valid[i] != 0, b.range_valid[i] != 0);
    if (a.range_valid[i]) {
      EXPECT_BITS(a.ranges[i], b.ranges[i]);
    }
  }
  EXPECT_EQ(a.has_truth, b.has_truth);
  ASSERT_EQ(a.targets_true.size(), b.targets_true.size());
  for (std::size_t j = 0; j < a.targets_true.size(); ++j) expect_bits(a.targets_true[j], b.targets_true[j]);
  expect_bits(a.center_true, b.center_true);
  expect_bits(a.center_displacement_true, b.center_displacement_true);
  expect_bits(ra.center_estimate, rb.center_estimate);
  expect_bits(ra.displacement_prediction, rb.displacement_prediction);
  EXPECT_TRUE(same_bits(ra.psi, rb.psi) || (std::isnan(ra.psi) && std::isnan(rb.psi)));
  EXPECT_TRUE(same_bits(ra.displacement_output, rb.displacement_output) ||
              (std::isnan(ra.displacement_output) && std::isnan(rb.displacement_output)));
  EXPECT_BITS(ra.radius, rb.radius);
  EXPECT_BITS(ra.radius_requirement, rb.radius_requirement);
  expect_bits(ra.upsilon, rb.upsilon);
  EXPECT_EQ(ra.errors_from_truth, rb.errors_from_truth);
  expect_bits(ra.as_error, rb.as_error);
  expect_bits(ra.center_error, rb.center_error);
  expect_bits(ra.displacement_error, rb.displacement_error);
  EXPECT_BITS(ra.clearance, rb.clearance);
  EXPECT_EQ(ra.flags, rb.flags);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_BITS(ra.covariance(i, j), rb.covariance(i, j));
}

TEST(Log, RoundTripIsBitForBit) {
  const auto path = temp_path("roundtrip.jsonl");
  const Written w = write_log(noisy_paper(), 300, path);
  const LogReader reader(path);
  ASSERT_EQ(reader.frame_count(), 300u);
  EXPECT_TRUE(reader.warning().empty());
  EXPECT_EQ(reader.header().gains, noisy_paper().gains);
  EXPECT_EQ(reader.header().setup.target_weights, noisy_paper().target_weights());
  log_format::Record rec;
  int missing = 0;
  for (std::size_t i = 0; i < reader.frame_count(); ++i) {
    reader.read(i, rec);
    SCOPED_TRACE("frame " + std::to_string(i));
    expect_same(w.frames[i], rec.frame, w.results[i], rec.result);
    for (auto v : rec.frame.range_valid) missing += v == 0;
  }
  EXPECT_GT(missing, 0) << "the test should include missing ranges";
  fs::remove(path);
}

TEST(McapLog, AnMcapLogReadsBitForBitAsTheJsonLinesOneAndSeeksThroughItsChunks) {
  // The same run written both ways by RunLog, with a gains event part way.
  const Scenario s = noisy_paper();
  const auto jsonl = temp_path("both.jsonl"), mcap = temp_path("both.mcap");
  RunLog a, b;
  const auto header = log_format::simulation_header(s, s.noise.seed, "test");
  ASSERT_TRUE(a.open(jsonl, header)) << a.error();
  ASSERT_TRUE(b.open(mcap, header)) << b.error();
  Written w;
  Gains changed = s.gains;
  changed.rho = 0.03;
  test::run_closed_loop(s, 2000, [&](const Frame& f, const StepResult& r) {
    ASSERT_TRUE(a.frame(f, r, {}) && b.frame(f, r, {}));
    if (f.k == 700) {
      const nlohmann::json body = {{"gains", gains_to_json(changed)}};
      ASSERT_TRUE(a.event(f.k, "gains", body) && b.event(f.k, "gains", body));
    }
    w.frames.push_back(f);
    w.results.push_back(r);
  });
  EXPECT_EQ(b.lines(), 2002u);
  a.close();
  b.close();
  ASSERT_EQ(b.error(), "");
  const LogReader from_jsonl(jsonl), from_mcap(mcap);
  EXPECT_TRUE(from_mcap.is_mcap());
  EXPECT_FALSE(from_jsonl.is_mcap());
  EXPECT_EQ(from_mcap.warning(), "");
  ASSERT_EQ(from_mcap.frame_count(), 2000u);
  EXPECT_EQ(from_mcap.header_json(), from_jsonl.header_json());
  EXPECT_EQ(from_mcap.header().gains, s.gains);
  EXPECT_EQ(from_mcap.gains_at(699), s.gains);
  EXPECT_EQ(from_mcap.gains_at(700), changed);
  ASSERT_EQ(from_mcap.events().size(), 1u);
  EXPECT_EQ(from_mcap.read_event(0), from_jsonl.read_event(0));
  // Out of order, as seeks are: each frame bit for bit, and as the JSON-lines log has it.
  std::mt19937 rng(3);
  std::vector<std::size_t> picks = {1999, 0, 1000, 1001, 999};
  for (int i = 0; i < 40; ++i) picks.push_back(rng() % 2000);
  log_format::Record rec;
  for (std::size_t i : picks) {
    SCOPED_TRACE("frame " + std::to_string(i));
    std::string line_a, line_b;
    from_mcap.read(i, rec, &line_b);
    expect_same(w.frames[i], rec.frame, w.results[i], rec.result);
    from_jsonl.read(i, rec, &line_a);
    EXPECT_EQ(line_a, line_b);
  }
  // About the log's size for all it carries besides (the Foxglove channels; zstd): 0.99x in the plain build, 1.01x
  // under ASan, where the records' write times spread and compress less. Not a multiple of it.
  const double ratio = static_cast<double>(fs::file_size(mcap)) / static_cast<double>(fs::file_size(jsonl));
  std::printf("MCAP %ju bytes, JSON lines %ju bytes: %.3fx\n", (std::uintmax_t)fs::file_size(mcap),
              (std::uintmax_t)fs::file_size(jsonl), ratio);
  EXPECT_LT(ratio, 1.1);
  fs::remove(jsonl);
  fs::remove(mcap);
}

TEST(McapLog, ARecordingCutOffReadsEveryFlushAndADeletedOneStops) {
  const fs::path dir = temp_path("mcap-recordings");
  Recorder::Options o;
  o.dir = dir;
  Recorder rec(o);
  const Scenario s = noisy_paper();
  ASSERT_EQ(rec.start("paper.json", log_format::simulation_header(s, 1, "test"), RunLog::Format::mcap), "");
  EXPECT_TRUE(rec.file_name().ends_with(".mcap")) << rec.file_name();
  const fs::path file = dir / rec.file_name();
  int written = 0;
  test::run_closed_loop(s, 120, [&](const Frame& f, const StepResult& r) {
    ASSERT_TRUE(rec.frame(f, r, {}));
    ++written;
    if (written == 100) {
      ASSERT_TRUE(rec.check());  // the 200 ms flush: every frame so far is in a whole chunk
    }
  });
  // Read while it is still being written (as a crash would leave it): every flushed frame (the 100 of the check,
  // and those of any 200 ms flush since on a slow machine), and a warning.
  const fs::path copy = temp_path("cut.mcap");
  fs::copy_file(file, copy);
  {
    const LogReader cut(copy);
    EXPECT_GE(cut.frame_count(), 100u);
    EXPECT_LE(cut.frame_count(), 120u);
    EXPECT_NE(cut.warning().find("cut off"), std::string::npos) << cut.warning();
  }
  rec.close();
  {
    const LogReader whole(file);
    EXPECT_EQ(whole.frame_count(), 120u);
    EXPECT_EQ(whole.warning(), "");
  }
  // A recording whose file is deleted stops with that reason.
  ASSERT_EQ(rec.start("paper.json", log_format::simulation_header(s, 1, "test"), RunLog::Format::mcap), "");
  fs::remove(dir / rec.file_name());
  bool stopped = false;
  test::run_closed_loop(s, 3, [&](const Frame& f, const StepResult& r) { stopped = !rec.frame(f, r, {}) || !rec.check(); });
  EXPECT_TRUE(stopped);
  EXPECT_NE(rec.reason().find("deleted"), std::string::npos) << rec.reason();
  fs::remove(copy);
  fs::remove_all(dir);
}

TEST(Log, IndexAndSeekAtFirstLastAndRandomSteps) {
  const auto path = temp_path("seek.jsonl");
  const Written w = write_log(noisy_paper(), 500, path);
  const LogReader reader(path);
  std::mt19937 rng(7);
  std::vector<std::size_t> picks = {0, 499, 1, 498};
  for (int i = 0; i < 50; ++i) picks.push_back(rng() % 500);
  log_format::Record rec;
  for (std::size_t i : picks) {
    reader.read(i, rec);
    EXPECT_EQ(rec.frame.k, static_cast<std::int64_t>(i));
    expect_bits(rec.result.center_estimate, w.results[i].center_estimate);
  }
  EXPECT_EQ(reader.index_of_step(250), 250u);
  EXPECT_EQ(reader.index_of_step(-5), 0u);
  EXPECT_EQ(reader.index_of_step(10'000), 500u);
  EXPECT_THROW(reader.read(500, rec), std::out_of_range);
  fs::remove(path);
}

TEST(Log, RecordedInputReproducesTheRecordingExactlyWithTheSameGains) {
  const auto path = temp_path("recorded.jsonl");
  write_log(noisy_paper(), 300, path);
  auto reader = std::make_shared<const LogReader>(path);
  auto rerun = [&](const Gains& g, const std::function<void(const StepResult&, const StepResult&)>& each) {
    RecordedSource source(reader);
    ClosedLoop closed(g, reader->header().setup);
    for (std::int64_t k = 0; k < source.length(); ++k)
      closed.step(source, [&](const Frame&, const StepResult& r) { each(r, source.recorded().result); });
  };
  int compared = 0;
  rerun(reader->header().gains, [&](const StepResult& now, const StepResult& then) {
    expect_bits(now.center_estimate, then.center_estimate);
    EXPECT_BITS(now.radius, then.radius);
    expect_bits(now.commands[0], then.commands[0]);
    ++compared;
  });
  EXPECT_EQ(compared, 300);
  Gains other = reader->header().gains;
  other.forgetting = 0.3;
  other.b = 1.2;
  double largest_difference = 0.0, radius_difference = 0.0;
  rerun(other, [&](const StepResult& now, const StepResult& then) {
    largest_difference = std::max(largest_difference, (now.center_estimate - then.center_estimate).norm());
    // After the start transient, where the estimates (and with them the radius lead) differ most.
    if (now.k >= 100) radius_difference = std::max(radius_difference, std::abs(now.radius - then.radius));
  });
  EXPECT_GT(largest_difference, 1e-4);
  // b is 0.4 larger; the radius lead (docs/decisions.md) widens the gap further on this noisy run.
  EXPECT_GT(radius_difference, 0.3);
  std::printf("recorded input with forgetting 0.3, b 1.2: centre estimates differ by up to %.4f m, radius from step 100 on by %.2f m\n",
              largest_difference, radius_difference);
  fs::remove(path);
}

TEST(Log, GainEventsGiveTheGainsInForceAtEachStep) {
  const auto path = temp_path("events.jsonl");
  write_log(noisy_paper(), 20, path);
  {
    std::ofstream out(path, std::ios::app);
    out << R"({"type":"event","k":20,"event":"gains","gains":{"beta":-0.7}})" << "\n";
  }
  const LogReader reader(path);
  ASSERT_EQ(reader.events().size(), 1u);
  EXPECT_EQ(reader.gains_at(19).beta, -0.85);
  EXPECT_EQ(reader.gains_at(20).beta, -0.7);
  fs::remove(path);
}

std::string log_error(const std::string& content, const std::string& name) {
  const auto path = temp_path(name);
  { std::ofstream(path, std::ios::binary) << content; }
  try {
    LogReader r(path);
    r.validate_all();
  } catch (const LogError& e) {
    fs::remove(path);
    return std::string(e.what()).substr(path.string().size());
  }
  fs::remove(path);
  return "(no error)";
}

TEST(Log, EachBadInputGetsAMessageNamingTheFileAndLine) {
  const auto good = temp_path("good.jsonl");
  write_log(noisy_paper(), 5, good);
  std::vector<std::string> lines;
  {
    std::ifstream in(good);
    for (std::string l; std::getline(in, l);) lines.push_back(l);
  }
  fs::remove(good);
  auto join = [](const std::vector<std::string>& ls) {
    std::string s;
    for (const auto& l : ls) s += l + "\n";
    return s;
  };
  EXPECT_EQ(log_error("", "empty"), ": empty file, not an encircle log");
  EXPECT_EQ(log_error("hello world\n", "text"), ":1: not an encircle log (the first line is not a JSON header)");
  EXPECT_EQ(log_error("{\"type\": \"frame\"}\n", "nohead").rfind(":1: not an encircle log", 0), 0u);
  std::string newer = lines[0];
  newer.replace(newer.find("\"version\":1"), 11, "\"version\":9");
  EXPECT_EQ(log_error(newer + "\n" + lines[1] + "\n", "newer"),
            ":1: header.version: log format version 9 is newer than this program reads (1); use a newer encircle");
  EXPECT_EQ(log_error(lines[0] + "\n", "noframes"), ": the log has a header but no frames");
  auto middle = lines;
  middle[3] = middle[3].substr(0, 100);
  EXPECT_EQ(log_error(join(middle), "malformed"), ":4: malformed line (a frame that does not end with '}')");
  auto garbage = lines;
  garbage[2] = "{\"hello\": 1}";
  EXPECT_EQ(log_error(join(garbage), "unknown"), ":3: unknown line type \"\" (expected frame or event)");
  auto wrong_m = lines;
  const auto at = wrong_m[2].find("\"ranges\":[[");
  wrong_m[2].replace(at, 11, "\"ranges\":[[1.0,");
  EXPECT_EQ(log_error(join(wrong_m), "targets"),
            ":3: frame.ranges[0]: expected 3 ranges (the header's target count), got 4");
  auto order = lines;
  std::swap(order[2], order[3]);
  EXPECT_EQ(log_error(join(order), "order"), ":4: step 1 after step 2: frames must be in increasing order");
  auto binary = lines[0] + "\n" + std::string("\x00\x01\x02\xff garbage", 13) + "\n";
  EXPECT_EQ(log_error(binary, "binary"), ":2: malformed line (not a JSON object)");
}

TEST(Log, ATruncatedLastLineIsReportedAndTheRestReplays) {
  const auto path = temp_path("truncated.jsonl");
  write_log(noisy_paper(), 50, path);
  fs::resize_file(path, fs::file_size(path) - 300);  // cut inside the last frame, as a crash would
  const LogReader reader(path);
  EXPECT_EQ(reader.frame_count(), 49u);
  EXPECT_NE(reader.warning().find(":51: the last line is truncated (the recording was cut off)"), std::string::npos)
      << reader.warning();
  log_format::Record rec;
  reader.read(48, rec);
  EXPECT_EQ(rec.frame.k, 48);
  fs::remove(path);
}

TEST(Log, ReadingARecordingInProgressDoesNotDisturbIt) {
  const auto path = temp_path("live.jsonl");
  const Scenario s = noisy_paper();
  LogWriter w;
  ASSERT_TRUE(w.open(path));
  log_format::Header h;
  h.gains = s.gains;
  h.targets = 3;
  h.setup = {s.center_estimate, s.target_weights()};
  ASSERT_TRUE(w.write(log_format::header(h)));
  int written = 0;
  test::run_closed_loop(s, 200, [&](const Frame& f, const StepResult& r) {
    EXPECT_TRUE(w.write(log_format::frame(f, r, {})));
    if (++written == 100) {
      EXPECT_TRUE(w.flush());
      const LogReader mid(path);  // a replay opened while the recording goes on
      EXPECT_EQ(mid.frame_count(), 100u);
    }
  });
  w.close();
  EXPECT_EQ(LogReader(path).frame_count(), 200u);
  fs::remove(path);
}

TEST(PlayerClock, PlaysAtSpeedPausesSeeksStepsAndLoops) {
  PlayerClock c(100, 0.1);  // 100 frames of 0.1 s
  EXPECT_EQ(c.advance(1.0), 0u) << "paused by default";
  c.play();
  EXPECT_EQ(c.advance(1.0), 10u);  // 1 s at 1x = 10 frames
  c.set_speed(2.0);
  EXPECT_EQ(c.advance(0.5), 20u);  // 0.5 s at 2x
  c.set_speed(0.1);
  EXPECT_EQ(c.advance(1.0), 21u);  // 1 s at 0.1x = 1 frame
  c.set_speed(50.0);
  EXPECT_EQ(c.speed(), 20.0) << "speed clamps to 20x";
  c.pause();
  EXPECT_EQ(c.advance(10.0), 21u);
  c.seek(70);
  EXPECT_EQ(c.position(), 70u);
  c.step();
  EXPECT_EQ(c.position(), 71u);
  EXPECT_FALSE(c.playing());
  c.seek(1000);
  EXPECT_EQ(c.position(), 99u) << "seek clamps to the last frame";
  c.step();
  EXPECT_EQ(c.position(), 99u);
  c.set_speed(1.0);
  c.seek(95);
  c.play();
  EXPECT_EQ(c.advance(2.0), 99u);
  EXPECT_FALSE(c.playing()) << "stops at the end without loop";
  c.play();
  EXPECT_EQ(c.position(), 0u) << "play at the end starts again";
  c.set_loop(true);
  c.seek(95);
  EXPECT_EQ(c.advance(1.0), 5u) << "wraps when looping: 95 + 10 - 100";
  EXPECT_TRUE(c.playing());
}

TEST(PlayerClock, AnyDtSpeedOrWallTimeKeepsThePositionOnAFrame) {
  // A log header once declared dt = 5e-324: wall * speed / dt was inf, fmod(inf, n) NaN, and the cast to an index
  // reached frames_.at() with a garbage number. Logs are refused outside the physical range now; the clock
  // still takes whatever it is given.
  const double hostile[] = {5e-324, 0.0, -1.0, 1e308, std::numeric_limits<double>::infinity(),
                            -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN()};
  for (const double dt : hostile) {
    for (const bool loop : {false, true}) {
      PlayerClock c(100, dt);
      c.set_loop(loop);
      c.play();
      for (const double speed : hostile) {
        c.set_speed(speed);
        EXPECT_TRUE(std::isfinite(c.speed()) && c.speed() >= PlayerClock::kMinSpeed) << speed;
        for (const double wall : hostile) {
          EXPECT_LT(c.advance(wall), 100u) << "dt " << dt << " speed " << speed << " wall " << wall;
          c.play();
        }
        EXPECT_LT(c.advance(0.03), 100u);
      }
      c.seek(std::numeric_limits<std::size_t>::max());
      EXPECT_EQ(c.position(), 99u);
      c.step();
      EXPECT_LT(c.position(), 100u);
    }
  }
  PlayerClock empty(0, 0.1);
  empty.play();
  EXPECT_EQ(empty.advance(1.0), 0u);
  empty.step();
  EXPECT_EQ(empty.position(), 0u);
  // More than the whole log at once, looping, moves exactly one lap: back to the frame it was on.
  PlayerClock lap(100, 0.1);
  lap.set_loop(true);
  lap.seek(10);
  lap.play();
  lap.set_speed(20.0);
  EXPECT_EQ(lap.advance(1000.0), 10u);
}

TEST(LogReader, RefusesAStepIntervalOutsideThePhysicalRange) {
  const auto path = temp_path("dt.jsonl");
  write_log(load_scenario(test::source_dir() + "/scenarios/paper.json"), 5, path);
  std::ifstream in(path);
  std::string header, rest, line;
  std::getline(in, header);
  while (std::getline(in, line)) rest += line + "\n";
  {
    // Found by fuzz_clock: a header whose "program" (or "type") was not a string threw nlohmann's type_error, which
    // nothing caught: a log listed or uploaded could end the server.
    nlohmann::json h = nlohmann::json::parse(header);
    h["program"] = nlohmann::json::object();
    std::ofstream(path, std::ios::trunc) << h.dump() << "\n" << rest;
    EXPECT_THROW(LogReader{path}, LogError);
    h["program"] = "encircle";
    h["type"] = nlohmann::json::array();
    std::ofstream(path, std::ios::trunc) << h.dump() << "\n" << rest;
    EXPECT_THROW(LogReader{path}, LogError);
  }
  for (const char* dt : {"5e-324", "0.0001", "1e9", "-0.1", "0"}) {
    nlohmann::json h = nlohmann::json::parse(header);
    h["dt"] = nlohmann::json::parse(dt);
    std::ofstream(path, std::ios::trunc) << h.dump() << "\n" << rest;
    try {
      LogReader r(path);
      ADD_FAILURE() << "dt " << dt << " was accepted";
    } catch (const LogError& e) {
      EXPECT_NE(std::string(e.what()).find(":1: header.dt: "), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("s per step is outside [0.001, 3600] s"), std::string::npos) << e.what();
    }
  }
  fs::remove(path);
}

TEST(LogReader, LinesEventsAndHeadersHaveLimitsDecidedBeforeTheyAreHeld) {
  const auto path = temp_path("limits.jsonl");
  write_log(load_scenario(test::source_dir() + "/scenarios/paper.json"), 5, path);
  std::ifstream in(path);
  const std::string good((std::istreambuf_iterator<char>(in)), {});
  auto refusal = [&](const std::string& content) -> std::string {
    std::ofstream(path, std::ios::trunc | std::ios::binary) << content;
    try {
      LogReader r(path);
      return "";
    } catch (const LogError& e) {
      return e.what();
    }
  };
  // 10^6 tiny events once held 509 MB: now at most 10^5 events, each indexed, not kept as JSON.
  std::string events;
  for (int i = 0; i <= static_cast<int>(LogReader::kMaxEvents); ++i) events += R"({"type":"event","k":1,"event":"x"})" "\n";
  const std::string many = refusal(good + events);
  EXPECT_NE(many.find(":100007: more than 100000 events"), std::string::npos) << many;
  // A 50 MB line of a 25 M element array once peaked at 1.46 GB: a line is at most 1 MiB, refused as it is read.
  std::string wide = R"({"type":"event","k":1,"event":"x","a":[)";
  while (wide.size() < (2u << 20)) wide += "0,";
  wide += "0]}\n";
  const std::string too_wide = refusal(good + wide);
  EXPECT_NE(too_wide.find(":7: line of "), std::string::npos) << too_wide;
  EXPECT_NE(too_wide.find("lines are at most 1 MiB"), std::string::npos) << too_wide;
  EXPECT_EQ(refusal(good), "");
  fs::remove(path);
}

TEST(LogReader, ReadsCrlfLineEndsLikeLf) {
  const auto path = temp_path("crlf.jsonl");
  write_log(noisy_paper(), 30, path);
  const LogReader lf(path);
  std::ifstream in(path);
  std::string line, crlf;
  while (std::getline(in, line)) crlf += line + "\r\n";
  const auto crlf_path = temp_path("crlf2.jsonl");
  std::ofstream(crlf_path, std::ios::binary) << crlf;
  const LogReader reader(crlf_path);  // once: "malformed line (a frame that does not end with '}')"
  ASSERT_EQ(reader.frame_count(), lf.frame_count());
  log_format::Record a, b;
  for (std::size_t i = 0; i < reader.frame_count(); ++i) {
    lf.read(i, a);
    reader.read(i, b);
    expect_same(a.frame, b.frame, a.result, b.result);
  }
  fs::remove(path);
  fs::remove(crlf_path);
}

TEST(LogReader, GainsEventsAreReadOnceInStepOrder) {
  const auto path = temp_path("gains-order.jsonl");
  write_log(noisy_paper(), 40, path);
  {
    std::ofstream out(path, std::ios::app);
    out << R"({"type":"event","k":30,"event":"gains","gains":{"b":1.5}})" << "\n"
        << R"({"type":"event","k":10,"event":"gains","gains":{"beta":-0.7}})" << "\n"  // out of order
        << R"({"type":"event","k":20,"event":"gains","gains":{"beta":"fast"}})" << "\n"  // unreadable: ignored
        << R"({"type":"event","k":35,"event":"gains","gains":{"rho":0.05}})" << "\n";
  }
  const LogReader reader(path);
  EXPECT_EQ(reader.events().size(), 4u);
  EXPECT_EQ(reader.read_event(1)["gains"]["beta"], -0.7);
  EXPECT_EQ(reader.gains_at(9).beta, -0.85);
  EXPECT_EQ(reader.gains_at(10).beta, -0.7);
  EXPECT_EQ(reader.gains_at(29).b, 0.8);
  EXPECT_EQ(reader.gains_at(30).b, 1.5);
  EXPECT_EQ(reader.gains_at(40).rho, 0.05);
  EXPECT_EQ(reader.gains_at(40).b, 1.5);
  fs::remove(path);
}

TEST(LogWriter, AWriteThatFailsStopsTheRecordingWithTheReason) {
  // A full disk, as the kernel says it to a process over its file size limit (EFBIG): in a child, so the limit
  // and the ignored SIGXFSZ stay there.
  const auto path = temp_path("full.jsonl");
  const pid_t child = ::fork();
  if (child == 0) {
    ::signal(SIGXFSZ, SIG_IGN);
    rlimit limit{64 * 1024, 64 * 1024};
    ::setrlimit(RLIMIT_FSIZE, &limit);
    LogWriter w;
    if (!w.open(path)) ::_exit(2);
    const nlohmann::ordered_json line = {{"type", "event"}, {"k", 0}, {"event", std::string(1000, 'x')}};
    bool failed = false;
    for (int i = 0; i < 1000 && !failed; ++i) failed = !w.write(line) || !w.flush();
    const bool named = w.error().find("recording stopped after") != std::string::npos;
    ::_exit(failed && !w.is_open() && named && !w.write(line) ? 0 : 1);
  }
  int status = 0;
  ::waitpid(child, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  fs::remove(path);
}

}  // namespace
}  // namespace encircle

namespace encircle {
namespace {

TEST(Log, ARangesAgeAndItsSpreadReadBackAndABadSpreadIsNamed) {
  // A live camera's frame says its ranges' age is good to a step either way (docs/log-format.md): the replayed
  // loop must pair them as the recorded one did.
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper.json");
  Simulator sim(s);
  Frame f = sim.frame();
  f.range_age = 2;
  f.range_age_spread = 1;
  nlohmann::json line = log_format::frame(f, StepResult{}, {});
  log_format::Record back;
  log_format::parse_frame(line, f.target_count(), back);
  EXPECT_EQ(back.frame.range_age, 2);
  EXPECT_EQ(back.frame.range_age_spread, 1);
  for (const nlohmann::json bad : {nlohmann::json(-1), nlohmann::json(16), nlohmann::json("1"), nlohmann::json(1.5)}) {
    line["range_age_spread"] = bad;
    try {
      log_format::parse_frame(line, f.target_count(), back);
      ADD_FAILURE() << "range_age_spread " << bad.dump() << " was read";
    } catch (const json_read::Error& e) {
      EXPECT_NE(std::string(e.what()).find("range_age_spread"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace encircle
