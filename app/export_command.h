#pragma once
#include <string>
#include <vector>

namespace encircle {

/// `encircle export LOG --csv OUT.csv`: one row per step (columns in docs/log-format.md).
int export_command(const std::vector<std::string>& args);

}  // namespace encircle
