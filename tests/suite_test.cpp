// `encircle suite` and `encircle plot` on the built program, and the suite's safety property.
#include "simulation_support.h"

#include <opencv2/imgcodecs.hpp>

#include <map>
#include <set>

namespace encircle {
namespace {

namespace fs = std::filesystem;
using test::Result;
using test::run;

std::vector<std::map<std::string, std::string>> read_csv(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  std::vector<std::string> columns;
  std::getline(in, line);
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ',');) columns.push_back(c);
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::map<std::string, std::string> row;
    std::size_t i = 0;
    for (std::string c; std::getline(ss, c, ','); ++i) row[i < columns.size() ? columns[i] : "extra"] = c;
    EXPECT_EQ(i, columns.size()) << line;
    rows.push_back(row);
  }
  return rows;
}

std::string read_text(const fs::path& file) {
  std::ifstream in(file);
  return {std::istreambuf_iterator<char>(in), {}};
}

/// A small suite directory: three scenarios of the real suite.
fs::path small_suite(const std::string& name) {
  const fs::path dir = test::temp_dir(name);
  for (const char* s : {"static", "drift", "sinusoid"})
    fs::copy_file(test::source_dir() + "/scenarios/suite/" + s + ".json", dir / (std::string(s) + ".json"));
  return dir;
}

TEST(Suite, SafetyHoldsOnEverySuiteScenarioAtOneSeedAndTheTableIsWellFormed) {
  const fs::path out = test::temp_dir("suite_full");
  // Two estimators here: the camera scenarios render every step, and a third estimator would add half again to the
  // longest test of the suite (the IMM's safety on the same scenarios: scenario_test and safety_test).
  const Result r = run("suite --scenarios " + test::source_dir() + "/scenarios/suite --seeds 1 --estimators paper,kalman --out " +
                       (out / "results.md").string());
  ASSERT_EQ(r.code, 0) << r.err;
  std::size_t scenarios = 0;
  for (const auto& e : fs::directory_iterator(test::source_dir() + "/scenarios/suite"))
    scenarios += e.path().extension() == ".json";
  const auto rows = read_csv(out / "results.csv");
  ASSERT_EQ(rows.size(), 4 * scenarios);
  std::set<std::string> estimators, controllers;
  for (const auto& row : rows) {
    estimators.insert(row.at("estimator"));
    controllers.insert(row.at("controller"));
    const std::string what = row.at("scenario") + " " + row.at("estimator") + " " + row.at("controller");
    // Issue 5: no step after settling closer than b to a target, for either estimator and either controller.
    EXPECT_EQ(row.at("steps_under_b"), "0") << what;
    EXPECT_GE(std::stod(row.at("clearance_min")), 0.8) << what;
    EXPECT_TRUE(std::isfinite(std::stod(row.at("agent_error_mean")))) << what;
    EXPECT_EQ(row.at("runs"), "1");
    const double as = std::stod(row.at("as_error_mean"));
    EXPECT_TRUE(std::isfinite(as) && as >= 0) << row.at("scenario");
    std::printf("%-26s %-7s %-12s mean AS %.4f m, mean |e_i| %.4f m, least clearance %.3f m\n",
                row.at("scenario").c_str(), row.at("estimator").c_str(), row.at("controller").c_str(), as,
                std::stod(row.at("agent_error_mean")), std::stod(row.at("clearance_min")));
  }
  EXPECT_EQ(estimators, (std::set<std::string>{"paper", "kalman"}));
  EXPECT_EQ(controllers, (std::set<std::string>{"paper", "feedforward"}));

  const std::string md = read_text(out / "results.md");
  std::size_t table_rows = 0;
  std::stringstream ss(md);
  for (std::string line; std::getline(ss, line);) {
    if (line.rfind("| ", 0) != 0) continue;
    // Every table line has the same number of cells as its header.
    // Cells: the main table 15, the estimators' comparison 6, the controllers' 7 (an escaped \\| is not a cell).
    std::size_t cells = 0;
    for (std::size_t i = 0; i < line.size(); ++i) cells += line[i] == '|' && (i == 0 || line[i - 1] != '\\');
    EXPECT_TRUE(cells == 16 || cells == 7 || cells == 8) << line;
    if (cells == 16 && line.find("scenario") == std::string::npos) ++table_rows;
  }
  EXPECT_EQ(table_rows, 4 * scenarios);
  for (const char* section : {"## kalman against paper", "## the feedforward controller against the paper's (18)", "## Safety", "## The paper's own figures", "## Scenarios",
                              "#SBATCH --array", "parallel -S", "encircle suite merge"})
    EXPECT_NE(md.find(section), std::string::npos) << section;
  for (const char* line : {"- paper estimator, paper controller: 0 steps", "- paper estimator, feedforward controller: 0 steps",
                           "- kalman estimator, paper controller: 0 steps", "- kalman estimator, feedforward controller: 0 steps"})
    EXPECT_NE(md.find(line), std::string::npos) << line;
  fs::remove_all(out);
}

TEST(Suite, ShardsMergeIntoTheTableOfTheWholeRun) {
  const fs::path dir = small_suite("suite_shards");
  const Result whole = run("suite --scenarios " + dir.string() + " --seeds 3 --threads 2 --out " + (dir / "whole.md").string());
  ASSERT_EQ(whole.code, 0) << whole.err;
  std::string parts;
  for (int i = 1; i <= 4; ++i) {
    const std::string part = (dir / ("part-" + std::to_string(i) + ".csv")).string();
    const Result r = run("suite --scenarios " + dir.string() + " --seeds 3 --shard " + std::to_string(i) + "/4 --out " + part);
    ASSERT_EQ(r.code, 0) << r.err;
    parts += " " + part;
  }
  const Result merged = run("suite merge" + parts + " --out " + (dir / "merged.md").string());
  ASSERT_EQ(merged.code, 0) << merged.err;
  const auto a = read_csv(dir / "whole.csv"), b = read_csv(dir / "merged.csv");
  ASSERT_EQ(a.size(), 18u);  // 3 scenarios x 3 estimators (the default: paper, kalman, imm) x 2 controllers
  EXPECT_NE(read_text(dir / "whole.md").find("## imm against paper"), std::string::npos);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    for (const auto& [column, value] : a[i])
      if (column != "ns_per_step_median") {
        EXPECT_EQ(b[i].at(column), value) << column << " of row " << i;  // timings differ run to run; nothing else
      }

  // Refused: a missing shard, a shard twice, a part of another suite, a damaged part. Each names the problem.
  auto merge_of = [&](const std::string& files) { return run("suite merge " + files + " --out " + (dir / "x.md").string()); };
  const std::string p1 = (dir / "part-1.csv").string(), p2 = (dir / "part-2.csv").string(),
                    p3 = (dir / "part-3.csv").string(), p4 = (dir / "part-4.csv").string();
  Result r = merge_of(p1 + " " + p2 + " " + p3);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("shard 4 of 4 missing"), std::string::npos) << r.err;
  r = merge_of(p1 + " " + p1 + " " + p2 + " " + p3 + " " + p4);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("shard 1/4 is given twice"), std::string::npos) << r.err;
  const std::string other = (dir / "other.csv").string();
  ASSERT_EQ(run("suite --scenarios " + dir.string() + " --seeds 2 --shard 4/4 --out " + other).code, 0);
  r = merge_of(p1 + " " + p2 + " " + p3 + " " + other);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("belongs to a different suite"), std::string::npos) << r.err;
  {
    std::ofstream damaged(dir / "part-2.csv", std::ios::app);
    damaged << "drift,kalman,paper,9,10,600,1,not-a-number,0,0,0,0,0,0,0,0,0,0,0\n";
  }
  r = merge_of(p1 + " " + p2 + " " + p3 + " " + p4);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("part-2.csv:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("'not-a-number' is not a finite number"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "x.md"));  // nothing written on refusal
  fs::remove_all(dir);
}

TEST(Suite, BadArgumentsAreNamed) {
  const fs::path dir = small_suite("suite_args");
  const std::string out = " --out " + (dir / "r.md").string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"suite --seeds 0" + out, "--seeds '0' is not an integer"},
      {"suite --shard 3/2" + out, "--shard '3/2' is not I/N"},
      {"suite --estimators paper,magic" + out, "unknown estimator 'magic'"},
      {"suite --controllers paper,magic" + out, "unknown controller 'magic'"},
      {"suite --scenarios /nonexistent/dir" + out, "cannot list /nonexistent/dir"},
      {"suite --scenarios " + dir.string(), "--out FILE is required"},
      {"suite --bogus 1" + out, "unknown option '--bogus'"},
  };
  for (const auto& [args, expected] : cases) {
    const Result r = run(args);
    EXPECT_EQ(r.code, args.find("nonexistent") != std::string::npos ? 1 : 2) << args;
    EXPECT_NE(r.err.find(expected), std::string::npos) << args << "\n" << r.err;
  }
  {
    std::ofstream bad(dir / "broken.json");
    bad << "{\"steps\": 10, \"agents\": [[0, 3, 0.5]]}";
  }
  const Result r = run("suite --scenarios " + dir.string() + out);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("broken.json"), std::string::npos) << r.err;
  EXPECT_NE(run("run --help").out.find("kalman"), std::string::npos);  // every estimator beside --estimator
  fs::remove_all(dir);
}

TEST(Plot, DrawsThePapersFiguresFromALog) {
  const fs::path dir = test::temp_dir("plot");
  const std::string log = (dir / "paper.jsonl").string();
  ASSERT_EQ(run("run --scenario " + test::source_dir() + "/scenarios/paper.json --out " + log).code, 0);
  const Result r = run("plot " + log + " --out " + (dir / "fig").string() + " --size 640x480");
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* name : {"trajectories_k110.png", "trajectories_k240.png", "as_error.png", "radius.png", "clearance.png"}) {
    const cv::Mat img = cv::imread((dir / "fig" / name).string());
    ASSERT_FALSE(img.empty()) << name;
    EXPECT_EQ(img.cols, 640) << name;
    EXPECT_EQ(img.rows, 480) << name;
    // Drawn, not blank: a good share of the pixels is not the white background.
    int inked = 0;
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x) inked += img.at<cv::Vec3b>(y, x) != cv::Vec3b(255, 255, 255);
    EXPECT_GT(inked, img.total() / 50) << name;
    EXPECT_NE(r.out.find(name), std::string::npos);
  }
  // The two snapshots differ: the agents moved on between k = 110 and k = 240.
  const cv::Mat a = cv::imread((dir / "fig/trajectories_k110.png").string()),
                b = cv::imread((dir / "fig/trajectories_k240.png").string());
  EXPECT_GT(cv::norm(a, b, cv::NORM_L1), 0.0);

  // A step past the end is drawn at the last step, with a note.
  Result late = run("plot " + log + " --out " + (dir / "late").string() + " --steps 5000");
  EXPECT_EQ(late.code, 0) << late.err;
  EXPECT_NE(late.err.find("the log ends at step 299"), std::string::npos) << late.err;
  // Bad input: a log that is not one, a bad size, a bad step list.
  {
    std::ofstream bad(dir / "bad.jsonl");
    bad << "{\"type\": \"nonsense\"}\n";
  }
  Result bad = run("plot " + (dir / "bad.jsonl").string() + " --out " + (dir / "x").string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("bad.jsonl"), std::string::npos) << bad.err;
  EXPECT_EQ(run("plot " + log + " --out " + (dir / "x").string() + " --size 10x10").code, 2);
  bad = run("plot " + log + " --out " + (dir / "x").string() + " --steps 1,x");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("'x' is not a step"), std::string::npos) << bad.err;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace encircle
