#pragma once
// The suite's part files (encircle suite --shard I/N): one CSV row per run, and the fingerprint that says which
// suite a part belongs to, so that `encircle suite merge` joins only parts of one suite, each shard once.
#include "core/gains.h"

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace encircle::suite {

constexpr int kMaxSeeds = 100'000;
constexpr std::uintmax_t kMaxPartBytes = 256u << 20;

/// One run's figures: one CSV row of a part file.
struct RunRow {
  std::string scenario;
  std::string estimator;
  std::string controller = "paper";
  int seed_index = 0;
  std::uint64_t seed = 0;
  std::int64_t steps = 0;
  bool moving = false;  ///< the true centre moved more than 1 cm from its start during the run
  double as_error_mean = 0, as_error_max = 0, center_error_mean = 0;
  double agent_error_mean = 0;            ///< mean (|e_1| + |e_2|) / 2 after settling: the agents from their points
  std::int64_t converged_from_step = -1;  ///< first step from which |e| < 0.5 held to the end; -1: never
  double clearance_min = 0;               ///< after settling
  std::int64_t steps_under_b = 0;         ///< after settling
  int radius_changes = 0;
  double ns_per_step = 0;                 ///< one closed-loop step, the simulated world included
  double missing_share = 0;               ///< of the ranges, the whole run (a camera's unseen targets, dropouts)
  double range_error_median = 0;          ///< relative error of the measured ranges, the whole run
  double range_error_p95 = 0;
};

/// What a suite is: the same fingerprint in every part means the parts can be joined.
struct SuiteSpec {
  int seeds = 20;
  std::int64_t settle = 50;
  std::vector<EstimatorKind> estimators{EstimatorKind::paper, EstimatorKind::kalman, EstimatorKind::imm};
  std::vector<ControllerKind> controllers{ControllerKind::paper, ControllerKind::feedforward};
  struct Entry {
    std::string name, description, hash;
  };
  std::vector<Entry> scenarios;

  std::size_t run_count() const { return scenarios.size() * estimators.size() * controllers.size() * seeds; }
  std::string fingerprint() const;
};

/// A comma-separated list of choice names (`paper,kalman`) into `out`, in order; `each_once` drops repeats. False
/// with the first name that is not a choice of E in `unknown`.
template <class E>
bool parse_choice_list(const std::string& csv, std::vector<E>& out, std::string& unknown, bool each_once) {
  out.clear();
  std::stringstream names(csv);
  for (std::string name; std::getline(names, name, ',');) {
    E k;
    if (!parse_choice(name, k)) {
      unknown = name;
      return false;
    }
    if (!each_once || std::find(out.begin(), out.end(), k) == out.end()) out.push_back(k);
  }
  return true;
}

/// FNV-1a of `bytes` as 16 hex digits: a scenario document's hash in the fingerprint.
std::string fnv1a(const std::string& bytes);

/// A part file's text: its shard, the fingerprint, the scenarios' descriptions, the column line and the rows.
std::string part_text(const SuiteSpec& spec, int shard, int shards, const std::vector<RunRow>& rows);

/// Reads `files` as the parts of one suite and joins them: every part of the same suite, every shard once, every
/// run once. False with the problem (naming the file and line) in `error`.
[[nodiscard]] bool join_parts(const std::vector<std::string>& files, SuiteSpec& spec, std::vector<RunRow>& rows, std::string& error);

/// Writes `text` to `path` through a temporary file renamed over it; false with the problem in `error`.
[[nodiscard]] bool write_file_atomically(const std::filesystem::path& path, const std::string& text, std::string& error);

}  // namespace encircle::suite
