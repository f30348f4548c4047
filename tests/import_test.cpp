// Recorded trajectories (TUM) turned into ranges: the importer's ranges against an independent interpolation.
#include "replay/log_reader.h"
#include "sensors/tum.h"
#include "test_support.h"

#include <filesystem>
#include <fstream>

namespace encircle {
namespace {

namespace fs = std::filesystem;

std::string data(const std::string& name) { return test::source_dir() + "/tests/data/trajectories/" + name; }

fs::path temp_path(const std::string& name) {
  const auto p = fs::temp_directory_path() / ("encircle_import_" + std::to_string(::getpid()) + "_" + name);
  fs::remove(p);
  return p;
}

int run(const std::string& args, std::string* err = nullptr) {
  const auto err_file = temp_path("stderr");
  const int rc = std::system((std::string(ENCIRCLE_BINARY) + " " + args + " 2>" + err_file.string()).c_str());
  if (err) {
    std::ifstream in(err_file);
    err->assign(std::istreambuf_iterator<char>(in), {});
  }
  fs::remove(err_file);
  return WEXITSTATUS(rc);
}

/// An independent reading of a TUM file: relative times and positions, by plain string parsing.
struct Raw { std::vector<long double> t; std::vector<Vec3> p; };
Raw raw(const std::string& file) {
  Raw r;
  std::ifstream in(file);
  long double t0 = -1;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    long double t;
    double x, y, z;
    s >> t >> x >> y >> z;
    if (t0 < 0) t0 = t;
    r.t.push_back(t - t0);
    r.p.emplace_back(x, y, z);
  }
  return r;
}
Vec3 interpolate(const Raw& r, double t) {
  std::size_t j = 1;
  while (j + 1 < r.t.size() && r.t[j] < t) ++j;
  const double u = static_cast<double>((t - r.t[j - 1]) / (r.t[j] - r.t[j - 1]));
  return r.p[j - 1] + u * (r.p[j] - r.p[j - 1]);
}

TEST(ImportTum, RangesAreTheDistancesBetweenInterpolatedPosesAcrossRates) {
  // 100 Hz and 200 Hz recordings resampled onto the paper's 7 Hz flight rate.
  const auto log_path = temp_path("tum.jsonl");
  const std::string fr1 = data("freiburg1_xyz-groundtruth.txt"), v102 = data("V102_groundtruth_tum.txt");
  std::string err;
  ASSERT_EQ(run("import tum --agent1 " + fr1 + "@0,-2,0 --agent2 " + v102 + "@1,-4,0 --target " + fr1 +
                    "@2,0,0 --target " + v102 + "@1,1,0 --out " + log_path.string(), &err), 0) << err;
  const LogReader log(log_path);
  EXPECT_EQ(log.header().dt, 1.0 / 7.0);
  EXPECT_EQ(log.frame_count(), 211u);  // the shorter file is 30.09 s: floor(30.09 * 7) + 1 steps
  const Raw a = raw(fr1), b = raw(v102);
  const Vec3 off[4] = {Vec3(0, -2, 0), Vec3(1, -4, 0), Vec3(2, 0, 0), Vec3(1, 1, 0)};
  log_format::Record rec;
  double worst = 0.0;
  for (std::size_t n = 0; n < log.frame_count(); ++n) {
    log.read(n, rec);
    const double t = static_cast<double>(rec.frame.k) / 7.0;
    const Vec3 x1 = interpolate(a, t) + off[0], x2 = interpolate(b, t) + off[1];
    const Vec3 s1 = interpolate(a, t) + off[2], s2 = interpolate(b, t) + off[3];
    const double expected[4] = {(x1 - s1).norm(), (x1 - s2).norm(), (x2 - s1).norm(), (x2 - s2).norm()};
    for (int i = 0; i < 4; ++i) {
      ASSERT_TRUE(rec.frame.range_valid[i]);
      worst = std::max(worst, std::abs(rec.frame.ranges[i] - expected[i]));
    }
    EXPECT_EIGEN_NEAR(rec.frame.agents[0], x1, 1e-9);
    if (n > 0) {
      EXPECT_EIGEN_NEAR(rec.frame.displacements[1], Vec3(x2 - (interpolate(b, (rec.frame.k - 1) / 7.0) + off[1])), 1e-9);
    }
  }
  EXPECT_LT(worst, 1e-9);
  std::printf("imported %zu steps; worst range difference from an independent interpolation: %.2e m\n",
              log.frame_count(), worst);
  fs::remove(log_path);
}

TEST(ImportTum, NeverExtrapolatesAndMarksGapsMissing) {
  const auto dir = temp_path("gaps");
  fs::create_directories(dir);
  {
    std::ofstream agent(dir / "agent.txt"), target(dir / "target.txt");
    target << "# t x y z qx qy qz qw\n";
    for (int i = 0; i <= 40; ++i) {  // poses every 0.25 s for 10 s; the target has a 3 s hole from 4 to 7 s
      const double t = 0.25 * i;
      agent << t << " " << 0.1 * t << " 0 0 0 0 0 1\n";
      if (t <= 4.0 || t >= 7.0) target << t << " 2 " << t << " 0 0 0 0 1\n";
    }
    target << "10 2 10 0 0 0 0 1\n";  // a duplicate of the last pose
  }
  const auto out = dir / "log.jsonl";
  std::string err;
  ASSERT_EQ(run("import tum --agent1 " + (dir / "agent.txt").string() + " --agent2 " + (dir / "agent.txt").string() +
                    "@0,1,0 --target " + (dir / "target.txt").string() + " --dt 0.5 --max-gap 1 --out " + out.string(), &err), 0) << err;
  EXPECT_NE(err.find("1 duplicate"), std::string::npos) << err;
  const LogReader log(out);
  EXPECT_EQ(log.frame_count(), 21u);  // 0..10 s at 0.5 s: nothing past the end
  log_format::Record rec;
  for (std::size_t n = 0; n < log.frame_count(); ++n) {
    log.read(n, rec);
    const double t = rec.frame.t;
    const bool in_gap = t > 4.0 && t < 7.0;
    EXPECT_EQ(rec.frame.range_valid[0] == 0, in_gap) << "t = " << t;
  }
  fs::remove_all(dir);
}

TEST(ImportTum, BadFilesAreNamedWithTheirLine) {
  const auto dir = temp_path("bad");
  fs::create_directories(dir);
  std::ofstream(dir / "short.txt") << "0 0 0 0 0 0 0 1\n1 0 0\n";
  std::ofstream(dir / "one.txt") << "0 0 0 0 0 0 0 1\n";
  std::ofstream(dir / "nan.txt") << "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n";
  EXPECT_THROW(load_tum(dir / "short.txt"), TrajectoryError);
  try {
    load_tum(dir / "short.txt");
  } catch (const TrajectoryError& e) {
    EXPECT_NE(std::string(e.what()).find("short.txt:2: expected 8 finite numbers"), std::string::npos) << e.what();
  }
  try {
    load_tum(dir / "one.txt");
  } catch (const TrajectoryError& e) {
    EXPECT_NE(std::string(e.what()).find("fewer than 2 poses"), std::string::npos);
  }
  EXPECT_THROW(load_tum(dir / "nan.txt"), TrajectoryError);
  EXPECT_THROW(load_tum(dir / "missing.txt"), TrajectoryError);
  std::string err;
  EXPECT_EQ(run("import tum --agent1 " + (dir / "short.txt").string() + " --agent2 x --target y --out " +
                    (dir / "o.jsonl").string(), &err), 1);
  EXPECT_NE(err.find("short.txt:2:"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir / "o.jsonl"));
  EXPECT_EQ(run("import tum --agent1 a", &err), 2);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace encircle
