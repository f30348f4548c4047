#pragma once
#include <string>
#include <vector>

namespace encircle {

/// `encircle run --scenario FILE [--out LOG] [--steps N] [--seed S] [--estimator NAME] [--controller NAME] [--settle K] [--summary]`.
/// Returns the process exit code; messages go to stderr.
int run_command(const std::vector<std::string>& args);
void print_run_help(std::FILE* to);

}  // namespace encircle
