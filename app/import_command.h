#pragma once
#include <string>
#include <vector>

namespace encircle {

/// `encircle import tum ...`: recorded trajectories (TUM) turned into a log of ranges (docs/sources.md).
int import_command(const std::vector<std::string>& args);

}  // namespace encircle
