#pragma once
// The suite's report: every scenario x estimator over its seeds as a markdown table and a CSV, each estimator
// against the paper's, safety, and the prose around them from docs/results-template.md (compiled in).
#include "app/suite_parts.h"

#include <filesystem>
#include <string>
#include <vector>

namespace encircle::suite {

struct Tables {
  std::string markdown, csv;
};

/// The report of `rows`; `how_made` is the command that made it.
Tables make_tables(const SuiteSpec& spec, const std::vector<RunRow>& rows, const std::string& how_made);
/// Writes the report to `out` (markdown) and the CSV beside it; false, said on stderr, when it cannot.
[[nodiscard]] bool write_tables(const std::filesystem::path& out, const SuiteSpec& spec, const std::vector<RunRow>& rows,
                  const std::string& how_made);

}  // namespace encircle::suite
