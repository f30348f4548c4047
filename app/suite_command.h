#pragma once
#include <cstdio>
#include <string>
#include <vector>

namespace encircle {

/// `encircle suite [--scenarios DIR] [--seeds N] [--estimators LIST] [--controllers LIST] [--threads N] [--settle K]
///                 [--shard I/N] --out FILE` and `encircle suite merge PART... --out FILE.md`.
/// Runs every scenario of a directory for every estimator, controller and seed and writes the comparison table
/// (docs/results.md is its output). Returns the process exit code; messages go to stderr.
int suite_command(const std::vector<std::string>& args);
void print_suite_help(std::FILE* to);

}  // namespace encircle
