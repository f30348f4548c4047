// Range noise measured on real UWB sensors, and the simulator drawing from it.
#include "json/json_read.h"
#include "sensors/range_noise.h"
#include "simulation_support.h"

#include <algorithm>
#include <filesystem>
#include <fstream>

namespace encircle {
namespace {

std::string uwb(const std::string& c) { return test::source_dir() + "/tests/data/uwb/" + c + "_Trajectory_A_Case_1"; }

TEST(UwbNoise, ResidualsOfTheRealRecordings) {
  // Measured range minus the distance from the interpolated RTK reference to the anchor. The dataset's own
  // figures (shared/data/SOURCES.md): 5-95 % about -0.3 to +0.4 m.
  const RangeNoiseProfile los = uwb_residuals(uwb("LOS"));
  EXPECT_EQ(los.samples, 8397u);
  EXPECT_NEAR(los.quantile(0.5), 0.024, 0.001);
  EXPECT_NEAR(los.quantile(0.05), -0.355, 0.002);
  EXPECT_NEAR(los.quantile(0.95), 0.314, 0.002);
  EXPECT_NEAR(los.dropout, 0.098, 0.005);
  const RangeNoiseProfile nlos = uwb_residuals(uwb("NLOS"));
  EXPECT_GT(nlos.quantile(0.5), los.quantile(0.5)) << "non-line-of-sight ranges read long";
}

TEST(UwbNoise, TheShippedProfileIsTheImportOfTheShippedData) {
  const RangeNoiseProfile shipped = load_profile(test::source_dir() + "/scenarios/noise/uwb-los.json");
  const RangeNoiseProfile fresh = uwb_residuals(uwb("LOS"));
  ASSERT_EQ(shipped.quantiles.size(), fresh.quantiles.size());
  for (std::size_t i = 0; i < fresh.quantiles.size(); ++i) EXPECT_NEAR(shipped.quantiles[i], fresh.quantiles[i], 1e-12);
}

TEST(UwbNoise, SimulatedRangesCarryTheMeasuredDistribution) {
  const Scenario s = load_scenario(test::source_dir() + "/scenarios/paper-uwb-noise.json");
  ASSERT_TRUE(s.noise.range_residuals);
  std::vector<double> residuals;
  std::size_t missing = 0, total = 0;
  test::run_closed_loop(s, 3000, [&](const Frame& f, const StepResult&) {
    for (int i = 0; i < 2; ++i)
      for (std::size_t j = 0; j < f.target_count(); ++j) {
        ++total;
        if (!f.range_ok(i, j)) { ++missing; continue; }
        residuals.push_back(f.range(i, j) - (f.agents_true[i] - f.targets_true[j]).norm());
      }
  });
  std::sort(residuals.begin(), residuals.end());
  auto q = [&](double p) { return residuals[static_cast<std::size_t>(p * (residuals.size() - 1))]; };
  const RangeNoiseProfile& p = *s.noise.range_residuals;
  for (double prob : {0.05, 0.25, 0.5, 0.75, 0.95}) EXPECT_NEAR(q(prob), p.quantile(prob), 0.02) << "p = " << prob;
  EXPECT_NEAR(double(missing) / double(total), 0.098, 0.01);
  std::printf("simulated UWB residuals: median %+.3f (measured %+.3f), 5-95 %% %+.3f..%+.3f (measured %+.3f..%+.3f)\n",
              q(0.5), p.quantile(0.5), q(0.05), q(0.95), p.quantile(0.05), p.quantile(0.95));
}

TEST(UwbNoise, BadProfilesAndFoldersAreNamed) {
  const auto dir = std::filesystem::temp_directory_path() / ("encircle_noise_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "down.json") << R"({"format": "encircle-range-noise", "version": 1, "quantiles": [0.1, 0.0]})";
  try {
    load_profile(dir / "down.json");
    FAIL();
  } catch (const json_read::Error& e) {
    EXPECT_NE(std::string(e.what()).find("quantiles[1]: quantiles must not decrease"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "s.json") << R"({"agents": [[0,3,0.5],[0,6,0.5]], "center_estimate": [0,0,0.5],
    "targets": [{"start": [1,0,0.5]}], "noise": {"range_residuals": "nope.json"}})";
  try {
    load_scenario(dir / "s.json");
    FAIL();
  } catch (const json_read::Error& e) {
    EXPECT_NE(std::string(e.what()).find("noise.range_residuals"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("nope.json"), std::string::npos) << e.what();
  }
  std::filesystem::create_directories(dir / "empty");
  EXPECT_THROW(uwb_residuals(dir / "empty"), std::runtime_error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace encircle
