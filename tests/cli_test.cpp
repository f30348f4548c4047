// The `encircle run` contract of DESIGN.md, exercised on the built program.
#include "test_support.h"

#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>

namespace encircle {
namespace {

using test::Result;
using test::run;
using test::shell;

std::string paper() { return test::source_dir() + "/scenarios/paper.json"; }

std::filesystem::path fresh(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() / ("encircle_cli_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove(p);
  return p;
}

TEST(Cli, RunWritesAHeaderAndOneFramePerStep) {
  const auto log = fresh("run.jsonl");
  const Result r = run("run --scenario " + paper() + " --out " + log.string() + " --summary");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto summary = nlohmann::json::parse(r.out);
  EXPECT_EQ(summary["steps"], 300);
  EXPECT_LT(summary["as_error_max"].get<double>(), 0.5);
  EXPECT_GE(summary["clearance_min_settled"].get<double>(), 0.8);
  for (const char* key : {"as_error_mean", "center_error_max", "clearance_min", "radius_changes", "steps_per_second"})
    EXPECT_TRUE(summary.contains(key)) << key;

  std::ifstream in(log);
  std::string line;
  std::getline(in, line);
  const auto header = nlohmann::json::parse(line);
  EXPECT_EQ(header["type"], "header");
  EXPECT_EQ(header["format"], "encircle-log");
  EXPECT_EQ(header["version"], 1);
  EXPECT_EQ(header["gains"]["beta"], -0.85);
  int frames = 0;
  while (std::getline(in, line)) {
    const auto f = nlohmann::json::parse(line);
    ASSERT_EQ(f["type"], "frame");
    EXPECT_EQ(f["k"], frames);
    EXPECT_EQ(f["agents"].size(), 2u);
    EXPECT_EQ(f["center_estimate"].size(), 3u);
    EXPECT_EQ(f["ranges"].size(), 2u);
    EXPECT_EQ(f["ranges"][0].size(), 3u);
    EXPECT_EQ(f["targets_true"].size(), 3u);
    for (const char* key : {"radius", "center_true", "upsilon", "commands", "as_error", "agent_errors", "center_error",
                            "displacement_error", "clearance", "gains_outside_proof", "flags"})
      EXPECT_TRUE(f.contains(key)) << key;
    ++frames;
  }
  EXPECT_EQ(frames, 300);
  std::filesystem::remove(log);
}

TEST(Cli, StepsSeedAndStdout) {
  const Result r = run("run --scenario " + paper() + " --steps 7 --seed 3 --out -");
  ASSERT_EQ(r.code, 0) << r.err;
  std::stringstream s(r.out);
  std::string line;
  int lines = 0;
  while (std::getline(s, line)) ++lines;
  EXPECT_EQ(lines, 8);
  EXPECT_EQ(nlohmann::json::parse(r.out.substr(0, r.out.find('\n')))["source"]["seed"], 3);
}

TEST(Cli, NeverOverwritesAnExistingLog) {
  const auto log = fresh("exists.jsonl");
  std::ofstream(log) << "precious\n";
  const Result r = run("run --scenario " + paper() + " --out " + log.string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("cannot create the log (File exists)"), std::string::npos) << r.err;
  std::ifstream in(log);
  std::string content;
  std::getline(in, content);
  EXPECT_EQ(content, "precious");
  std::filesystem::remove(log);
}

TEST(Cli, BadArgumentsAreNamed) {
  EXPECT_NE(run("run").err.find("give --scenario FILE or --rig FILE"), std::string::npos);
  EXPECT_NE(run("run --rig " + test::source_dir() + "/rigs/udp-poses.json").err.find("a live rig has no end of its own; give --steps N"),
            std::string::npos);
  EXPECT_NE(run("run --rig /nonexistent/rig.json").err.find("/nonexistent/rig.json: cannot read the rig file"), std::string::npos);
  EXPECT_NE(run("run --scenario a.json --rig b.json").err.find("one of them"), std::string::npos);
  EXPECT_EQ(run("stand-in").code, 2);
  EXPECT_NE(run("stand-in --scenario x.json --poses localhost:1 --commands 127.0.0.1:2").err.find("(IPv4)"), std::string::npos);
  const auto missing = run("stand-in --scenario /nonexistent.json --poses 127.0.0.1:1 --commands 127.0.0.1:2");
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.err.find("/nonexistent.json"), std::string::npos) << missing.err;
  EXPECT_NE(run("run --scenario " + paper() + " --steps x").err.find("--steps 'x' is not an integer"), std::string::npos);
  EXPECT_NE(run("run --scenario " + paper() + " --estimator nope").err.find("unknown estimator 'nope'"), std::string::npos);
  EXPECT_NE(run("run --scenario " + paper() + " --bogus").err.find("unknown option '--bogus'"), std::string::npos);
  EXPECT_NE(run("run --scenario /nope.json").err.find("/nope.json: cannot read the scenario file"), std::string::npos);
  EXPECT_EQ(run("frobnicate").code, 2);
  const Result help = run("run --help");
  EXPECT_EQ(help.code, 0);
  EXPECT_NE(help.out.find("paper   the paper's FWNN"), std::string::npos);
}

TEST(Cli, WriteErrorStopsTheRecordingNotTheRun) {
  // A file size limit makes writes fail with EFBIG, as a full disk fails them with ENOSPC.
  const auto log = fresh("limited.jsonl");
  const Result r = shell("ulimit -f 8; exec " + std::string(ENCIRCLE_BINARY) + " run --scenario " + paper() +
                         " --steps 5000 --summary --out " + log.string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("recording stopped"), std::string::npos) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["steps"], 5000);  // the run itself finished
  std::ifstream in(log);
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(nlohmann::json::parse(first)["type"], "header");  // what was written before the error is intact
  std::filesystem::remove(log);
}

}  // namespace
}  // namespace encircle
